"""Training augmentation with ``torchvision.transforms.v2`` on ``tv_tensors``.

Images, boxes and masks move together because the dataset hands them over as
``tv_tensors.Image``, ``tv_tensors.BoundingBoxes`` and ``tv_tensors.Mask``. The training
pipeline is

1. photometric distortion (brightness, contrast, saturation, hue, channel order), on uint8;
2. horizontal (and optionally vertical) flip;
3. scale jitter: resize so the image fits ``image_size`` x ``image_size`` times a random scale,
   then, when the scale can differ from 1, a random ``image_size`` square crop (zero-padded
   where the image is smaller), as in large-scale jitter. Without the crop the model, which
   resizes every input so its longer side is ``image_size``, would undo the jitter;
4. boxes clamped to the canvas, degenerate boxes and their masks and labels dropped;
5. image to float32 in 0..1 (masks stay uint8).

Evaluation needs no pipeline: the model resizes its input itself and maps its outputs back onto
the original pixel grid.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torchvision import tv_tensors
from torchvision.transforms import v2


@dataclass(frozen=True)
class AugmentConfig:
    """Augmentation settings (the ``data.augment`` section of a detect config).

    Attributes:
        hflip_prob: probability of a horizontal flip.
        vflip_prob: probability of a vertical flip (off for upright objects like trunks).
        scale_range: (min, max) scale jitter around the fitted size; ``[1, 1]`` disables it.
        photometric_prob: probability of each photometric distortion.
        brightness, contrast, saturation: (min, max) factors.
        hue: (min, max) hue shift in -0.5..0.5.
    """

    hflip_prob: float = 0.5
    vflip_prob: float = 0.0
    scale_range: tuple[float, float] = (0.75, 1.25)
    photometric_prob: float = 0.5
    brightness: tuple[float, float] = (0.875, 1.125)
    contrast: tuple[float, float] = (0.5, 1.5)
    saturation: tuple[float, float] = (0.5, 1.5)
    hue: tuple[float, float] = (-0.05, 0.05)

    def __post_init__(self) -> None:
        for name in ("hflip_prob", "vflip_prob", "photometric_prob"):
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                raise ValueError(f"data.augment.{name} {value}: expected a probability in 0..1")
        low, high = self.scale_range
        if not 0.0 < low <= high:
            raise ValueError(f"data.augment.scale_range {list(self.scale_range)}: expected 0 < min <= max")
        for name in ("brightness", "contrast", "saturation"):
            low, high = getattr(self, name)
            if not 0.0 <= low <= high:
                raise ValueError(f"data.augment.{name} {[low, high]}: expected 0 <= min <= max")
        if not -0.5 <= self.hue[0] <= self.hue[1] <= 0.5:
            raise ValueError(f"data.augment.hue {list(self.hue)}: expected -0.5 <= min <= max <= 0.5")


def train_transforms(augment: AugmentConfig, image_size: int) -> v2.Compose:
    """The training pipeline for (image, target) pairs of ``CocoDetection``.

    Args:
        augment: augmentation settings.
        image_size: the model's input size (longer side), in pixels.

    Returns:
        A callable taking ``tv_tensors.Image`` (3, H, W) uint8 and a target dict with
        ``boxes`` (XYXY ``BoundingBoxes``), ``labels`` and optionally ``masks``; it returns the
        image as (3, h, w) float32 in 0..1 with the target moved along.
    """
    steps: list = []
    if augment.photometric_prob > 0:
        steps.append(v2.RandomPhotometricDistort(
            brightness=augment.brightness, contrast=augment.contrast, saturation=augment.saturation,
            hue=augment.hue, p=augment.photometric_prob))
    if augment.hflip_prob > 0:
        steps.append(v2.RandomHorizontalFlip(augment.hflip_prob))
    if augment.vflip_prob > 0:
        steps.append(v2.RandomVerticalFlip(augment.vflip_prob))
    canvas = (image_size, image_size)
    steps.append(v2.ScaleJitter(canvas, scale_range=augment.scale_range))
    if augment.scale_range != (1.0, 1.0):
        steps.append(v2.RandomCrop(canvas, pad_if_needed=True))
    steps += [
        v2.ClampBoundingBoxes(),
        v2.SanitizeBoundingBoxes(min_size=1.0),
        v2.ToDtype({tv_tensors.Image: torch.float32, "others": None}, scale=True),
    ]
    return v2.Compose(steps)
