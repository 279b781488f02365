"""Training augmentation with ``torchvision.transforms.v2`` on ``tv_tensors``.

Images, boxes and masks move together because the dataset hands them over as
``tv_tensors.Image``, ``tv_tensors.BoundingBoxes`` and ``tv_tensors.Mask``. The training
pipeline is

1. photometric distortion (brightness, contrast, saturation, hue, channel order), on uint8;
2. optional Gaussian blur (out-of-focus and motion-soft photos);
3. horizontal (and optionally vertical) flip;
4. scale jitter (``FitJitterCrop``): resize so the image's longer side is ``longer_side_px`` times a
   random scale, then a random crop (zero-padded where the image is smaller) of the size the image
   has at scale 1, as in large-scale jitter. The crop keeps the image's aspect ratio, so a
   portrait photo is not padded to a square (half the pixels of a 720x320 photo would be
   padding); without the crop the model, which resizes every input so its longer side is
   ``longer_side_px``, would undo the jitter;
5. boxes clamped to the canvas, degenerate boxes and their masks and labels dropped;
6. image to float32 in 0..1 (masks stay uint8).

Evaluation needs no pipeline: the model resizes its input itself and maps its outputs back onto
the original pixel grid.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torchvision import tv_tensors
from torchvision.transforms import v2
from torchvision.transforms.v2 import functional as F

from synthloc.config import Config, Fraction, Interval, setting


@dataclass(frozen=True)
class AugmentConfig(Config):
    """Augmentation settings (the ``data.augment`` section of a detect config).

    Attributes:
        hflip_prob: probability of a horizontal flip.
        vflip_prob: probability of a vertical flip (off for upright objects like trunks).
        scale_range: (min, max) scale jitter around the fitted size; ``[1, 1]`` disables it.
        photometric_prob: probability of each photometric distortion.
        brightness, contrast, saturation: (min, max) factors.
        hue: (min, max) hue shift in -0.5..0.5.
        blur_prob: probability of a Gaussian blur of the image.
        blur_sigma: (min, max) of its sigma in pixels of the input image.
    """

    hflip_prob: float = setting(0.5, Fraction())
    vflip_prob: float = setting(0.0, Fraction())
    scale_range: tuple[float, float] = setting((0.75, 1.25), Interval(0.0, low_open=True))
    photometric_prob: float = setting(0.5, Fraction())
    brightness: tuple[float, float] = setting((0.875, 1.125), Interval(0.0))
    contrast: tuple[float, float] = setting((0.5, 1.5), Interval(0.0))
    saturation: tuple[float, float] = setting((0.5, 1.5), Interval(0.0))
    hue: tuple[float, float] = setting((-0.05, 0.05), Interval(-0.5, 0.5))
    blur_prob: float = setting(0.0, Fraction())
    blur_sigma: tuple[float, float] = setting((0.1, 1.5), Interval(0.0, 10.0, low_open=True))


class FitJitterCrop:
    """Scale jitter that keeps the aspect ratio: resize, then crop or pad to the fitted size.

    The image is resized so that its longer side is ``longer_side_px * s`` (``s`` uniform in
    ``scale_range``), then cut to the size it has at ``s = 1`` (longer side ``longer_side_px``) at a
    random place: a crop where it is larger, zero padding around it where it is smaller. Boxes and
    masks move with it; boxes may leave the canvas (``ClampBoundingBoxes`` follows).
    Randomness comes from torch's generator (seeded per epoch by the training loop).
    """

    def __init__(self, longer_side_px: int, scale_range: tuple[float, float]) -> None:
        self.longer_side_px = int(longer_side_px)
        self.scale_range = (float(scale_range[0]), float(scale_range[1]))

    def __call__(self, image: tv_tensors.Image, target: dict) -> tuple[tv_tensors.Image, dict]:
        h, w = image.shape[-2:]
        fit = self.longer_side_px / max(h, w)
        out_h, out_w = max(1, round(h * fit)), max(1, round(w * fit))
        low, high = self.scale_range
        scale = low + (high - low) * float(torch.rand(()))
        new_h, new_w = max(1, round(h * fit * scale)), max(1, round(w * fit * scale))
        top = _offset(new_h, out_h)
        left = _offset(new_w, out_w)
        target = dict(target)
        image = F.crop(F.resize(image, [new_h, new_w], antialias=True), top, left, out_h, out_w)
        target["boxes"] = F.crop(F.resize(target["boxes"], [new_h, new_w]), top, left, out_h, out_w)
        if "masks" in target:
            target["masks"] = F.crop(F.resize(target["masks"], [new_h, new_w]), top, left, out_h, out_w)
        if "depth" in target:  # magnified s times, a scene looks 1/s as deep (detect.depth_head)
            target["depth"] = F.crop(F.resize(target["depth"], [new_h, new_w]), top, left, out_h, out_w) / scale
        return image, target


def _offset(size: int, window: int) -> int:
    """Random top/left of a ``window`` cut from ``size`` pixels: negative pads (window larger)."""
    low, high = min(0, size - window), max(0, size - window)
    return low + int(torch.randint(high - low + 1, ()))


def train_transforms(augment: AugmentConfig, longer_side_px: int) -> v2.Compose:
    """The training pipeline for (image, target) pairs of ``CocoDetection``.

    Args:
        augment: augmentation settings.
        longer_side_px: the model's input size (``model.image_size``, ``--image-size``): its
            longer side in pixels.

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
    if augment.blur_prob > 0:
        kernel = 2 * math.ceil(3.0 * augment.blur_sigma[1]) + 1  # +-3 sigma of the widest blur
        steps.append(v2.RandomApply([v2.GaussianBlur(kernel, sigma=augment.blur_sigma)], p=augment.blur_prob))
    if augment.hflip_prob > 0:
        steps.append(v2.RandomHorizontalFlip(augment.hflip_prob))
    if augment.vflip_prob > 0:
        steps.append(v2.RandomVerticalFlip(augment.vflip_prob))
    steps.append(FitJitterCrop(longer_side_px, augment.scale_range))
    steps += [
        v2.ClampBoundingBoxes(),
        v2.SanitizeBoundingBoxes(min_size=1.0),
        v2.ToDtype({tv_tensors.Image: torch.float32, "others": None}, scale=True),
    ]
    return v2.Compose(steps)
