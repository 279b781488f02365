"""Occluder cutouts from the other classes of labelled photos (``cutouts --occluders-out``).

Branch and limb labels are often drawn as bands a few pixels wider than the wood: against the
sky, most of such a band is sky. An occluder cut out of it as it is would paste blue bands
across trunks. So each piece's alpha is also a *difference matte*: the photo is compared with
its own background estimate, the photo with every labelled pixel inpainted away
(``synthgen.inpaint``), and a pixel of the band is opaque where it differs from that estimate by
``matte_high`` levels or more (largest BGR channel difference), transparent below
``matte_low``, in between partly (colour: the photo's). Off by default (``--occluder-matte``
turns it on): on the cherry photos it thins the sky-backed bands but also breaks bark-on-ground
limbs into specks, whose bark differs little from the ground behind it.
"""

from __future__ import annotations

import os
from collections.abc import Iterator, Sequence
from dataclasses import dataclass

import numpy as np

from synthgen.cutouts import CutoutOptions, make_cutout, object_masks, photo_mask_pairs, read_photo_and_mask
from synthgen.inpaint import InpaintOptions, labelled_pixels, remove_objects, removal_mask
from synthloc.boxes import mask_bbox_xywh
from synthloc.config import Config, require


@dataclass(frozen=True)
class MatteOptions(Config):
    """Difference-matte thresholds in 8-bit levels; ``enabled`` False: the band as labelled."""

    enabled: bool = False
    matte_low: float = 12.0
    matte_high: float = 40.0

    def rules(self) -> None:
        require(0 <= self.matte_low < self.matte_high <= 255, "matte_low, matte_high", (self.matte_low, self.matte_high),
                "0 <= low < high <= 255 (8-bit levels)")


def difference_matte(photo_bgr: np.ndarray, background_bgr: np.ndarray, options: MatteOptions = MatteOptions()
                     ) -> np.ndarray:
    """(H, W) float32 alpha in [0, 1]: where a photo differs from an estimate of what lies
    behind its objects (both (H, W, 3) uint8 BGR), ramped between the two thresholds."""
    difference = np.abs(photo_bgr.astype(np.float32) - background_bgr.astype(np.float32)).max(axis=-1)
    low, high = options.matte_low, options.matte_high
    return np.clip((difference - low) / (high - low), 0.0, 1.0).astype(np.float32)


def occluder_cutouts(images_dir: str | os.PathLike, masks_dir: str | os.PathLike,
                     colours_rgb: Sequence[tuple[int, int, int]], options: CutoutOptions = CutoutOptions(),
                     matte: MatteOptions = MatteOptions()) -> Iterator[tuple[str, np.ndarray]]:
    """(file name, BGRA cutout) of every connected piece of the ``colours_rgb`` classes of colour
    masks (branches, limbs): occluders for ``generate --occluders``.

    ``min_area_px`` (of the labelled piece), ``margin_px`` and ``feather_px`` of ``options``
    apply; a piece whose matte leaves fewer than ``min_area_px / 8`` opaque pixels is dropped.
    Names are ``<photo>_<rrggbb>_<k>.png``, k = 0 for the photo's largest piece of that colour.

    Raises:
        What ``photo_mask_pairs``, ``read_photo_and_mask`` and ``object_masks`` raise.
    """
    for photo_path, mask_path in photo_mask_pairs(images_dir, masks_dir, warn=False):
        photo, mask_image = read_photo_and_mask(photo_path, mask_path)
        alpha = None
        if matte.enabled:
            background = remove_objects(photo, removal_mask(labelled_pixels(mask_image), 2),
                                        InpaintOptions(texture=False))
            alpha = difference_matte(photo, background, matte)
        for rgb in colours_rgb:
            picked = CutoutOptions(mode="color", mask_color_rgb=tuple(rgb), min_area_px=options.min_area_px,
                                   margin_px=options.margin_px, feather_px=options.feather_px)
            tag = "".join(f"{v:02x}" for v in rgb)
            pieces = object_masks(mask_image, picked, what=str(mask_path))
            k = 0
            for mask in pieces:
                if alpha is None:
                    cut = make_cutout(photo, mask, options.margin_px, options.feather_px)
                else:
                    cut = _matted_cutout(photo, alpha, mask, options)
                    if np.count_nonzero(cut[:, :, 3] > 127) < options.min_area_px / 8:
                        continue
                yield f"{photo_path.stem}_{tag}_{k}.png", cut
                k += 1


def _matted_cutout(colour_bgr: np.ndarray, alpha: np.ndarray, mask: np.ndarray, options: CutoutOptions) -> np.ndarray:
    """``make_cutout`` of the matte's colour, its alpha times the matte's (same crop)."""
    cut = make_cutout(colour_bgr, mask, options.margin_px, options.feather_px)
    x, y, _, _ = mask_bbox_xywh(mask)
    x0, y0 = max(0, x - options.margin_px), max(0, y - options.margin_px)
    h, w = cut.shape[:2]
    combined = cut[:, :, 3].astype(np.float32) * alpha[y0:y0 + h, x0:x0 + w]
    cut[:, :, 3] = np.round(combined).astype(np.uint8)
    cut[cut[:, :, 3] == 0, :3] = 0
    return cut
