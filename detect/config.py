"""The training config of ``detect train``: frozen dataclasses, loaded by ``synthloc.config``.

Precedence: these defaults < the YAML file (``configs/detect/<family>.yaml``) < command-line
flags (``--epochs`` etc., and ``--set key=value`` for any key). Unknown keys are errors that list
the valid ones. The resolved config is saved as ``RUN/config.yaml`` and inside each checkpoint.
"""

from __future__ import annotations

import dataclasses
import re
from dataclasses import dataclass, field
from typing import Literal

from .models import ModelSpec
from .transforms import AugmentConfig

_DEVICE = re.compile(r"^(auto|cpu|cuda(:\d+)?)$")


@dataclass(frozen=True)
class ModelConfig:
    """``model``: which detector, its initial weights and input size.

    Attributes:
        name: ``maskrcnn``, ``maskrcnn_v2``, ``retinanet`` or ``retinanet_v2``.
        backbone: one of ``BACKBONES``.
        weights: ``DEFAULT`` (torchvision's pretrained), ``none`` (from scratch) or a file.
        image_size: longer image side in pixels the model works at.
        trainable_backbone_layers: backbone stages trained; null = torchvision's default.
        score_threshold: detections below this score are dropped inside the model (kept low
            for evaluation; ``detect predict`` applies its own ``--score-threshold``).
        detections_per_image: most detections per image.
        proposals_train, proposals_test: RPN proposals per image (Mask R-CNN).
        roi_samples_per_image: proposals per image the box and mask heads learn from (Mask
            R-CNN); the box head's cost grows with it, 512 is torchvision's value.
        depth_head: ``none``, ``inverse`` or ``metres``: a monocular depth head on the FPN
            (``detect.depth_head``), trained where the data has depth labels (``--depth-labels``).
    """

    name: str = "maskrcnn"
    backbone: str = "resnet50"
    weights: str = "none"
    image_size: int = 512
    trainable_backbone_layers: int | None = None
    score_threshold: float = 0.05
    detections_per_image: int = 100
    proposals_train: int = 2000
    proposals_test: int = 1000
    roi_samples_per_image: int = 512
    depth_head: str = "none"

    def __post_init__(self) -> None:
        # The checks of these fields live in ModelSpec; a trial spec applies them here.
        fields = {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name != "weights"}
        if fields["trainable_backbone_layers"] is None:
            fields["trainable_backbone_layers"] = 0
        ModelSpec(num_classes=2, **fields)


@dataclass(frozen=True)
class DataConfig:
    """``data``: batching and augmentation.

    Attributes:
        batch_size: images per step and process.
        workers: DataLoader worker processes (0 = load in the training process).
        augment: see ``AugmentConfig``.
    """

    batch_size: int = 2
    workers: int = 2
    augment: AugmentConfig = field(default_factory=AugmentConfig)

    def __post_init__(self) -> None:
        if self.batch_size < 1:
            raise ValueError(f"data.batch_size {self.batch_size}: expected >= 1")
        if self.workers < 0:
            raise ValueError(f"data.workers {self.workers}: expected >= 0")


@dataclass(frozen=True)
class OptimConfig:
    """``optim``: optimiser and learning-rate schedule (stepped per iteration).

    Attributes:
        name: ``sgd`` (momentum) or ``adamw``.
        lr: peak learning rate.
        momentum: SGD momentum.
        weight_decay: L2 (SGD) or decoupled (AdamW) weight decay.
        warmup_iters: iterations of linear warm-up from ``warmup_factor * lr``.
        warmup_factor: starting fraction of the learning rate.
        schedule: ``multistep`` (times ``gamma`` at each of ``milestones``, in epochs),
            ``cosine`` (to 0 at the last iteration) or ``constant``.
        milestones: epochs after which the multistep schedule decays.
        gamma: multistep decay factor.
        grad_clip_norm: clip the gradients' global L2 norm to this; null = no clipping.
        amp: mixed precision on CUDA (ignored on CPU).
    """

    name: Literal["sgd", "adamw"] = "sgd"
    lr: float = 0.01
    momentum: float = 0.9
    weight_decay: float = 1e-4
    warmup_iters: int = 200
    warmup_factor: float = 0.001
    schedule: Literal["multistep", "cosine", "constant"] = "multistep"
    milestones: tuple[int, ...] = (8, 11)
    gamma: float = 0.1
    grad_clip_norm: float | None = 10.0
    amp: bool = True

    def __post_init__(self) -> None:
        if self.lr <= 0:
            raise ValueError(f"optim.lr {self.lr}: expected a positive learning rate")
        if self.warmup_iters < 0 or not 0 < self.warmup_factor <= 1:
            raise ValueError("optim.warmup_iters must be >= 0 and optim.warmup_factor in (0, 1]")
        if self.grad_clip_norm is not None and self.grad_clip_norm <= 0:
            raise ValueError(f"optim.grad_clip_norm {self.grad_clip_norm}: expected a positive norm or null")
        if list(self.milestones) != sorted(self.milestones) or any(m < 1 for m in self.milestones):
            raise ValueError(f"optim.milestones {list(self.milestones)}: expected increasing epochs >= 1")


@dataclass(frozen=True)
class TrainConfig:
    """``train``: the loop.

    Attributes:
        epochs: total epochs.
        device: ``auto`` (CUDA when present), ``cpu``, ``cuda`` or ``cuda:N``.
        seed: seeds shuffling, augmentation and initialisation; a resumed run repeats the
            epochs it continues exactly as an uninterrupted run would.
        early_stopping_patience: stop after this many epochs without a better validation
            value; null = never.
        min_delta: smallest improvement that counts.
    """

    epochs: int = 12
    device: str = "auto"
    seed: int = 0
    early_stopping_patience: int | None = None
    min_delta: float = 0.0

    def __post_init__(self) -> None:
        if self.epochs < 1:
            raise ValueError(f"train.epochs {self.epochs}: expected >= 1")
        if not _DEVICE.match(self.device):
            raise ValueError(f"device {self.device!r}: expected auto, cpu, cuda or cuda:N")
        if self.early_stopping_patience is not None and self.early_stopping_patience < 1:
            raise ValueError(f"train.early_stopping_patience {self.early_stopping_patience}: expected >= 1 or null")


@dataclass(frozen=True)
class DetectConfig:
    """The whole ``detect train`` config."""

    model: ModelConfig = field(default_factory=ModelConfig)
    data: DataConfig = field(default_factory=DataConfig)
    optim: OptimConfig = field(default_factory=OptimConfig)
    train: TrainConfig = field(default_factory=TrainConfig)


# Command-line flags of ``detect train`` and the config keys they set.
FLAG_KEYS = {
    "model": "model.name",
    "backbone": "model.backbone",
    "weights": "model.weights",
    "image_size": "model.image_size",
    "epochs": "train.epochs",
    "batch_size": "data.batch_size",
    "lr": "optim.lr",
    "device": "train.device",
    "workers": "data.workers",
    "depth_head": "model.depth_head",
}

__all__ = ["AugmentConfig", "DataConfig", "DetectConfig", "FLAG_KEYS", "ModelConfig",
           "OptimConfig", "TrainConfig"]
