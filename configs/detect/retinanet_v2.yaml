# detect train config: RetinaNet v2 (torchvision's retinanet_resnet50_fpn_v2: P6/P7 from C5, GroupNorm
# heads, GIoU box loss; the same heads on other FPN backbones). Boxes only; best.pt by bbox AP.
#
#   detect train --train data/annotations_train.json --val data/annotations_val.json \
#                --out runs/retinanet_v2 --config configs/detect/retinanet_v2.yaml
#
# Flags override this file: --model --backbone --weights --epochs --batch-size --lr --image-size
# --device --workers, and --set KEY=VALUE for any key below (e.g. --set optim.schedule=cosine).
# Unknown keys are errors. The resolved config is saved as RUN/config.yaml.

model:
  name: retinanet_v2
  backbone: resnet50              # resnet18 | resnet34 | resnet50 | resnet101 | mobilenet_v3_large
  # DEFAULT: torchvision's COCO weights on resnet50 (ImageNet backbone weights on the others),
  # downloaded once into ~/.cache/torch/hub/checkpoints; offline, copy the file there or use
  # PATH (a state dict or a detect checkpoint to fine-tune) or none (from scratch).
  weights: DEFAULT
  image_size: 512                 # longer image side the model works at (pixels)
  trainable_backbone_layers: null # null: 3 stages on pretrained weights, all from scratch
  score_threshold: 0.05           # kept low so that COCOeval sees the whole PR curve
  detections_per_image: 100
  # (proposals_train, proposals_test and roi_samples_per_image are Mask R-CNN settings)

data:
  batch_size: 4                   # per process; under torchrun the global batch is N times this
  workers: 2                      # DataLoader processes decoding images
  augment:
    hflip_prob: 0.5
    vflip_prob: 0.0               # trunks stand upright
    scale_range: [0.75, 1.25]     # scale jitter, then a random crop back to the fitted size (aspect kept); [1, 1] off
    photometric_prob: 0.5         # each of brightness/contrast/saturation/hue is applied with this probability
    brightness: [0.875, 1.125]
    contrast: [0.5, 1.5]
    saturation: [0.5, 1.5]
    hue: [-0.05, 0.05]
    blur_prob: 0.0                # Gaussian blur of the whole image (soft, out-of-focus photos)
    blur_sigma: [0.1, 1.5]        # its sigma range in pixels

optim:
  name: sgd                       # sgd | adamw
  lr: 0.0025                      # torchvision's reference recipe: 0.01 for 16 images a step, scaled to 4
  momentum: 0.9
  weight_decay: 0.0001            # not applied to biases and norm layers
  warmup_iters: 500               # linear warm-up from warmup_factor * lr
  warmup_factor: 0.001
  schedule: multistep             # multistep | cosine | constant (stepped every iteration)
  milestones: [8, 11]             # epochs after which lr is multiplied by gamma (a "1x" schedule)
  gamma: 0.1
  grad_clip_norm: 10.0            # null: no clipping
  amp: true                       # mixed precision on CUDA; ignored on CPU

train:
  epochs: 12
  device: auto                    # auto | cpu | cuda | cuda:N
  seed: 0
  early_stopping_patience: null   # stop after this many epochs without a better validation AP
  min_delta: 0.0
