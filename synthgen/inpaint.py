"""Whole-scene backgrounds: labelled photos with every labelled object inpainted away.

``synthgen cutouts --backgrounds-out DIR --backgrounds-mode inpaint`` writes each photo whole,
at its own size, with its ground, horizon and light, and the labelled tree (every non-zero
pixel of the mask: trunk, branches, limbs, whatever the classes are) removed. Crops
(``synthgen.crops``, mode ``crops``) keep only object-free rectangles, which beside a tall trunk
are narrow strips that generate must then magnify until they cover the frame.

The fill is OpenCV's Telea inpainting (``cv2.inpaint``) solved at ``1 / downscale`` of the
photo's size and upsampled into the removed pixels only: a trunk strip tens of pixels wide is
then a few pixels wide to the solver, which fills it from the sky and ground beside it instead
of smearing the strip's edges across it (full-resolution Telea and NS leave streaks and dark
blobs where labels miss a branch's edge by a pixel; ``cv2.xphoto`` FSR takes 15-20 s per 700 px
photo). A smooth fill alone leaves a soft ghost of the removed tree over the ground's texture,
so (``texture``) the fill gets grain: Gaussian noise (fixed seed) scaled by the local strength
of the photo's fine detail around the hole, itself spread into the hole by the same inpainting.
The mask is grown by ``dilate_px`` first, so that the labels' anti-aliased or missed
edge pixels go too. Pixels outside the grown mask are the photo's own, unchanged.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from dataclasses import dataclass

import cv2
import numpy as np

from synthgen.cutouts import photo_mask_pairs, read_photo_and_mask
from synthloc.config import Config, NonNegative, Range, setting

BACKGROUND_MODES = ("crops", "inpaint")


@dataclass(frozen=True)
class InpaintOptions(Config):
    """How labelled objects are removed (pixels of the photo).

    Attributes:
        dilate_px: the labelled pixels are grown by this radius before they are removed.
        downscale: the fill is solved at 1 / downscale of the photo's size (1 = full size).
        radius_px: Telea's neighbourhood radius, at the solver's resolution.
        texture: add grain of the surroundings' strength to the fill.
    """

    dilate_px: int = setting(4, NonNegative("pixels"))
    downscale: int = setting(4, Range(1))
    radius_px: int = setting(3, Range(1, unit="pixels"))
    texture: bool = True


def labelled_pixels(mask_image: np.ndarray) -> np.ndarray:
    """(H, W) bool: every non-zero pixel of a mask image, whatever its classes.

    Args:
        mask_image: (H, W) gray/instance-id or (H, W, 3|4) BGR(A) mask (alpha ignored).
    """
    image = np.asarray(mask_image)
    if image.ndim == 3:
        return image[..., :3].any(axis=-1)
    return image > 0


def removal_mask(labelled: np.ndarray, dilate_px: int) -> np.ndarray:
    """(H, W) bool: ``labelled`` grown by a disc of radius ``dilate_px``."""
    if dilate_px <= 0 or not labelled.any():
        return labelled.copy()
    size = 2 * dilate_px + 1
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (size, size))
    return cv2.dilate(labelled.astype(np.uint8), kernel) > 0


def remove_objects(photo_bgr: np.ndarray, removed: np.ndarray, options: InpaintOptions = InpaintOptions()) -> np.ndarray:
    """The photo with the ``removed`` pixels filled from their surroundings.

    Args:
        photo_bgr: (H, W, 3) uint8 BGR photo.
        removed: (H, W) bool, the pixels to replace (already grown, see ``removal_mask``).
        options: solver resolution and radius (``dilate_px`` is not used here).

    Returns:
        (H, W, 3) uint8 BGR; equal to ``photo_bgr`` wherever ``removed`` is False.
    """
    if not removed.any():
        return photo_bgr.copy()
    fill = _smooth_fill(photo_bgr, removed, options)
    if options.texture:
        fill = np.clip(fill + _grain(photo_bgr, removed, options), 0, 255)
    return np.where(removed[:, :, None], np.round(fill).astype(np.uint8), photo_bgr)


def _smooth_fill(image: np.ndarray, removed: np.ndarray, options: InpaintOptions) -> np.ndarray:
    """Telea inpainting of ``image`` ((H, W) or (H, W, 3)) at 1 / downscale, upsampled; float32."""
    h, w = removed.shape
    s = options.downscale
    if s == 1:
        return cv2.inpaint(image, removed.astype(np.uint8), options.radius_px, cv2.INPAINT_TELEA).astype(np.float32)
    size = (max(1, -(-w // s)), max(1, -(-h // s)))
    small = cv2.resize(image, size, interpolation=cv2.INTER_AREA)
    # A small pixel is removed when any of the pixels it averages is: no object colour leaks
    # into the solver's boundary.
    small_removed = cv2.resize(removed.astype(np.float32), size, interpolation=cv2.INTER_AREA) > 0
    filled = cv2.inpaint(small, small_removed.astype(np.uint8), options.radius_px, cv2.INPAINT_TELEA)
    return cv2.resize(filled, (w, h), interpolation=cv2.INTER_LINEAR).astype(np.float32)


_GRAIN_SEED = 0x5CE9E
_RIM_PX = 8


def _grain(photo_bgr: np.ndarray, removed: np.ndarray, options: InpaintOptions) -> np.ndarray:
    """(H, W, 1) float32 noise whose local std is that of the photo's fine detail around the hole."""
    photo = photo_bgr.astype(np.float32)
    detail = (photo - cv2.GaussianBlur(photo, (0, 0), 2.0)) ** 2
    # Measured away from the hole's rim: labels miss twigs and edges right beside the objects,
    # whose detail is the objects', not the ground's or the sky's.
    keep = (~removal_mask(removed, _RIM_PX)).astype(np.float32)
    sigma = 8.0  # the neighbourhood whose detail strength is measured, px
    variance = cv2.GaussianBlur(detail.mean(axis=-1) * keep, (0, 0), sigma)
    variance /= np.maximum(cv2.GaussianBlur(keep, (0, 0), sigma), 1e-3)
    strength = np.clip(np.sqrt(variance), 0, 255).astype(np.uint8)
    strength = _smooth_fill(strength, removed, options)
    noise = np.random.default_rng(_GRAIN_SEED).standard_normal(removed.shape, dtype=np.float32)
    noise = cv2.GaussianBlur(noise, (0, 0), 0.8)
    noise /= max(float(noise.std()), 1e-6)
    return (noise * strength)[:, :, None]


def inpainted_backgrounds(images_dir: str | os.PathLike, masks_dir: str | os.PathLike,
                          options: InpaintOptions = InpaintOptions()) -> Iterator[tuple[str, np.ndarray]]:
    """(file name ``<photo>_bg.png``, BGR photo without its labelled objects) of every photo
    that has a mask (paired as ``cutouts_from_masks`` pairs them).

    Raises:
        What ``photo_mask_pairs`` and ``read_photo_and_mask`` raise.
    """
    for photo_path, mask_path in photo_mask_pairs(images_dir, masks_dir, warn=False):
        photo, mask_image = read_photo_and_mask(photo_path, mask_path)
        removed = removal_mask(labelled_pixels(mask_image), options.dilate_px)
        yield f"{photo_path.stem}_bg.png", remove_objects(photo, removed, options)
