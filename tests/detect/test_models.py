"""The model registry: names, torchvision compatibility of the resnet50 builds, spec checks, anchors."""

import pytest
import torch
import torchvision
from torchvision.ops import FrozenBatchNorm2d

from detect.checkpoint import spec_of
from detect.models import BACKBONES, MODELS, ModelSpec, build_model, get_backbone, get_family
from synthloc.config import to_dict

TORCHVISION_BUILDERS = {
    "maskrcnn": torchvision.models.detection.maskrcnn_resnet50_fpn,
    "maskrcnn_v2": torchvision.models.detection.maskrcnn_resnet50_fpn_v2,
    "retinanet": torchvision.models.detection.retinanet_resnet50_fpn,
    "retinanet_v2": torchvision.models.detection.retinanet_resnet50_fpn_v2,
}


def test_registries_hold_the_issue_names():
    assert list(MODELS) == ["maskrcnn", "maskrcnn_v2", "retinanet", "retinanet_v2"]
    assert list(BACKBONES) == ["resnet18", "resnet34", "resnet50", "resnet101", "mobilenet_v3_large",
                               "efficientnet_lite0", "efficientnet_lite1", "efficientnet_lite2"]


def test_unknown_names_list_the_valid_ones():
    with pytest.raises(ValueError, match=r"unknown model 'yolo'.*maskrcnn, maskrcnn_v2, retinanet, retinanet_v2"):
        get_family("yolo")
    with pytest.raises(ValueError, match=r"unknown backbone 'vgg16'.*resnet18.*mobilenet_v3_large"):
        get_backbone("vgg16")


@pytest.mark.parametrize("name", list(MODELS))
def test_resnet50_builds_are_torchvisions_so_its_coco_weights_fit(name):
    # BatchNorm2d on both sides (torchvision uses it whenever no weights are given).
    ours = build_model(ModelSpec(name, "resnet50", 91, frozen_batchnorm=False)).state_dict()
    theirs = TORCHVISION_BUILDERS[name](weights=None, weights_backbone=None, num_classes=91).state_dict()
    assert {k: v.shape for k, v in ours.items()} == {k: v.shape for k, v in theirs.items()}


def test_spec_checks_ranges():
    with pytest.raises(ValueError, match="^trainable_backbone_layers: got 7, expected 0..5 for resnet18$"):
        ModelSpec("maskrcnn", "resnet18", 2, trainable_backbone_layers=7)
    with pytest.raises(ValueError, match="at least one category"):
        ModelSpec("retinanet", "resnet18", 1)
    # Issue 20 (20): a checkpoint's spec is checked before a model of its size is built.
    with pytest.raises(ValueError, match=r"^num_classes: got 1000000000, expected 2\.\.10001"):
        ModelSpec("maskrcnn", "resnet18", 10 ** 9)
    with pytest.raises(ValueError, match=r"^image_size: got 100000, expected a value in \[32, 16384\] pixels$"):
        ModelSpec("maskrcnn", "resnet18", 2, image_size=100_000)
    with pytest.raises(ValueError, match=r"^proposals_test: got 10000000, expected a value in \[1, 100000\]$"):
        ModelSpec("maskrcnn", "resnet18", 2, proposals_test=10 ** 7)


# Strides of the feature maps each family's heads see on EfficientNet-Lite.
LITE_LEVELS = {"maskrcnn": {"0": 8, "1": 16, "2": 32, "pool": 64},
               "retinanet": {"0": 8, "1": 16, "2": 32, "p6": 64, "p7": 128}}


@pytest.mark.parametrize("name", list(MODELS))
def test_efficientnet_lite_fpn_levels_anchors_and_normalisation(name):
    spec = ModelSpec(name, "efficientnet_lite0", 2, image_size=128)
    model = build_model(spec).eval()
    levels = LITE_LEVELS[spec.family.kind]
    with torch.no_grad():
        features = model.backbone(torch.zeros(1, 3, 128, 96))
    assert {k: 128 // v.shape[-2] for k, v in features.items()} == levels
    assert all(v.shape[1] == 256 for v in features.values())
    generator = model.anchor_generator if spec.family.kind == "retinanet" else model.rpn.anchor_generator
    assert len(generator.sizes) == len(levels) == len(spec.anchor_sizes)
    assert spec.anchor_sizes[0][0] == 32  # the finest level, stride 8, as RetinaNet's P3
    if spec.family.kind == "maskrcnn":
        assert model.roi_heads.box_roi_pool.featmap_names == ["0", "1", "2"]
    # TensorFlow's (x * 255 - 127) / 128, about [-1, 1]
    assert model.transform.image_mean == pytest.approx([127 / 255] * 3)
    assert model.transform.image_std == pytest.approx([128 / 255] * 3)


@pytest.mark.parametrize("trainable,frozen_units", [(0, 8), (5, 3), (8, 0)])
def test_efficientnet_lite_trainable_stages_and_frozen_batchnorm(trainable, frozen_units):
    spec = ModelSpec("maskrcnn", "efficientnet_lite0", 2, trainable_backbone_layers=trainable,
                     frozen_batchnorm=True)
    model = build_model(spec)
    for unit in range(8):  # the stem and the seven stages
        grads = {p.requires_grad for p in model.backbone.body[str(unit)].parameters()}
        assert grads == {unit >= frozen_units}, unit
    norms = [m for m in model.backbone.body.modules() if isinstance(m, (FrozenBatchNorm2d, torch.nn.BatchNorm2d))]
    assert norms and all(isinstance(m, FrozenBatchNorm2d) and m.eps == 1e-3 for m in norms)
    with pytest.raises(ValueError, match="^trainable_backbone_layers: got 9, expected 0..8 for efficientnet_lite0$"):
        ModelSpec("maskrcnn", "efficientnet_lite0", 2, trainable_backbone_layers=9)


def test_anchor_sizes_and_aspect_ratios_are_options():
    spec = ModelSpec("maskrcnn", "resnet18", 2, anchor_sizes=((24,), (48,), (96,), (192,), (384,)),
                     anchor_aspect_ratios=(2.0, 4.0, 8.0))
    generator = build_model(spec).rpn.anchor_generator
    assert generator.sizes == ((24,), (48,), (96,), (192,), (384,)) and generator.num_anchors_per_location() == [3] * 5
    anchor = generator.cell_anchors[0][2]  # size 24, ratio 8 (torchvision: ratio = height / width)
    width, height = float(anchor[2] - anchor[0]), float(anchor[3] - anchor[1])
    assert height / width == pytest.approx(8.0, rel=0.1) and (width * height) ** 0.5 == pytest.approx(24, rel=0.1)
    with pytest.raises(ValueError, match=r"anchor_sizes: got \[\[32\], \[64\]\], expected 4 lists.*"
                                         r"maskrcnn/efficientnet_lite0 has 4 pyramid levels.*default \[\[32\], \[64\], \[128\], \[256\]\]"):
        ModelSpec("maskrcnn", "efficientnet_lite0", 2, anchor_sizes=((32,), (64,)))
    with pytest.raises(ValueError, match="as many on each level"):
        ModelSpec("retinanet", "resnet18", 2, anchor_sizes=((32,), (64, 80), (128,), (256,), (512,)))
    with pytest.raises(ValueError, match=r"^anchor_aspect_ratios: got \[0.0, 1.0\], expected positive"):
        ModelSpec("retinanet", "resnet18", 2, anchor_aspect_ratios=(0.0, 1.0))


# What the models of checkpoints written before anchors and normalisation were stored had.
BEFORE_ANCHOR_FIELDS = {
    ("maskrcnn", "resnet18"): ((32,), (64,), (128,), (256,), (512,)),
    ("retinanet_v2", "resnet50"): ((32, 40, 50), (64, 80, 101), (128, 161, 203), (256, 322, 406), (512, 645, 812)),
    ("maskrcnn_v2", "mobilenet_v3_large"): ((32, 64, 128, 256, 512),) * 3,
    ("retinanet", "mobilenet_v3_large"): ((32, 64, 128, 256, 512),) * 4,
}


@pytest.mark.parametrize("name,backbone", list(BEFORE_ANCHOR_FIELDS))
def test_checkpoints_from_before_the_anchor_fields_rebuild_as_they_were(name, backbone):
    stored = {"name": name, "backbone": backbone, "num_classes": 2, "image_size": 512,
              "trainable_backbone_layers": 3, "frozen_batchnorm": True, "batchnorm_eps": 1e-5,
              "score_threshold": 0.05, "detections_per_image": 100, "proposals_train": 2000,
              "proposals_test": 1000, "roi_samples_per_image": 512}
    spec = spec_of({"model_spec": stored})
    assert spec.anchor_sizes == BEFORE_ANCHOR_FIELDS[name, backbone]
    assert spec.anchor_aspect_ratios == (0.5, 1.0, 2.0)
    assert (spec.image_mean, spec.image_std) == ((0.485, 0.456, 0.406), (0.229, 0.224, 0.225))
    assert spec_of({"model_spec": to_dict(spec)}) == spec  # what a new checkpoint stores: the numbers


@pytest.mark.parametrize("name,backbone", [("maskrcnn", "efficientnet_lite0"), ("maskrcnn", "resnet18"),
                                           ("maskrcnn_v2", "mobilenet_v3_large"), ("retinanet", "resnet18"),
                                           ("retinanet_v2", "efficientnet_lite0")])
def test_fpn_channels_set_the_width_of_the_pyramid_and_the_heads(name, backbone):
    spec = ModelSpec(name, backbone, 3, image_size=128, fpn_channels=64)
    model = build_model(spec).eval()
    with torch.no_grad():
        features = model.backbone(torch.zeros(1, 3, 128, 96))
        detections = model([torch.rand(3, 128, 96)])
    assert model.backbone.out_channels == 64 and all(v.shape[1] == 64 for v in features.values())
    if spec.family.kind == "maskrcnn":
        mask_convs = [m for m in model.roi_heads.mask_head.modules() if isinstance(m, torch.nn.Conv2d)]
        assert {(m.in_channels, m.out_channels) for m in mask_convs} == {(64, 64)}
        assert model.roi_heads.mask_predictor.mask_fcn_logits.out_channels == 3
        assert model.roi_heads.box_predictor.cls_score.out_features == 3
    else:
        assert model.head.classification_head.conv[0][0].in_channels == 64
    assert set(detections[0]) >= {"boxes", "scores", "labels"}
    with pytest.raises(ValueError, match="^fpn_channels: got 4, expected a value in \\[8, 4096\\]$"):
        ModelSpec(name, backbone, 2, fpn_channels=4)
    # The default is torchvision's width: resnet50 builds stay its own (see above).
    assert ModelSpec(name, backbone, 2).fpn_channels == 256
