"""Object-free crops of labelled photos: backgrounds from the same photos the cutouts come from.

A detector trained on synthetic images learns what the backgrounds look like as much as what the
objects look like. The photos a user labelled to make cutouts already show the place the
detector will work in (the orchard, the forest floor, the sky between the rows), so the parts of
them that hold no labelled object make the most faithful backgrounds there are.
``free_rectangles`` finds those parts: the largest axis-aligned rectangles that avoid every object
pixel by a margin, greedily, each new one disjoint from the earlier ones.

``background_crops`` cuts them out of a folder of photos and masks; ``synthgen cutouts
--backgrounds-out`` writes them as a background folder for ``synthgen generate``.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from dataclasses import dataclass, replace

import cv2
import numpy as np

from synthgen.cutouts import CutoutOptions, object_masks, photo_mask_pairs, read_photo_and_mask
from synthloc.config import Config, NonNegative, Range, setting


@dataclass(frozen=True)
class CropOptions(Config):
    """Which object-free rectangles become backgrounds (pixels of the photo).

    Attributes:
        margin_px: distance every crop keeps from an object pixel.
        min_width_px, min_height_px: smallest crop kept.
        max_per_photo: most crops taken from one photo (largest first).
        cell_px: the search grid; crops are unions of whole cells (clipped at the photo's edge),
            so a crop may miss up to ``cell_px - 1`` free pixels at each side.
    """

    margin_px: int = setting(8, NonNegative("pixels"))
    min_width_px: int = setting(64, Range(1, unit="pixels"))
    min_height_px: int = setting(64, Range(1, unit="pixels"))
    max_per_photo: int = setting(2, Range(1))
    cell_px: int = setting(8, Range(1, unit="pixels"))


def _largest_free_block(free: np.ndarray, min_cols: int = 1, min_rows: int = 1) -> tuple[int, int, int, int] | None:
    """Largest all-True rectangle of a bool grid with at least ``min_cols`` x ``min_rows`` cells.

    The classic row-by-row histogram scan: ``heights[c]`` counts the free cells ending at this
    row in column c, and a stack finds the widest run under each height. Every maximal
    rectangle is met once; the largest one that is wide and tall enough is a maximal one too
    (growing a rectangle keeps it wide and tall enough), so the size limits are checked there.

    Returns:
        ``(col, row, cols, rows)``, or None when no rectangle is large enough.
    """
    n_rows, n_cols = free.shape
    heights = np.zeros(n_cols, np.int64)
    best_area, best = 0, None
    for row in range(n_rows):
        heights = np.where(free[row], heights + 1, 0)
        stack: list[tuple[int, int]] = []  # (start column, height), heights increasing
        for col in range(n_cols + 1):
            height = int(heights[col]) if col < n_cols else 0
            start = col
            while stack and stack[-1][1] >= height:
                start, top = stack.pop()
                area = top * (col - start)
                if area > best_area and col - start >= min_cols and top >= min_rows:
                    best_area, best = area, (start, row - top + 1, col - start, top)
            stack.append((start, height))
    return best


def free_rectangles(occupied: np.ndarray, options: CropOptions = CropOptions()) -> list[tuple[int, int, int, int]]:
    """The largest disjoint rectangles of a photo that hold no object pixel.

    Args:
        occupied: (H, W) bool, True on every object pixel (of every object of the photo).
        options: margin, minimum size, count and grid.

    Returns:
        Up to ``options.max_per_photo`` boxes ``(x, y, w, h)`` in pixels, largest first, each at
        least ``min_width_px`` x ``min_height_px``, at least ``margin_px`` away from every object
        pixel, and not overlapping one another.
    """
    occupied = np.asarray(occupied, bool)
    h, w = occupied.shape
    if options.margin_px > 0 and occupied.any():
        size = 2 * options.margin_px + 1
        kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (size, size))
        occupied = cv2.dilate(occupied.astype(np.uint8), kernel) > 0
    cell = options.cell_px
    rows, cols = -(-h // cell), -(-w // cell)
    padded = np.zeros((rows * cell, cols * cell), bool)
    padded[:h, :w] = occupied
    free = ~padded.reshape(rows, cell, cols, cell).any(axis=(1, 3))  # a cell is free when all of it is
    min_cols, min_rows = -(-options.min_width_px // cell), -(-options.min_height_px // cell)
    boxes = []
    while len(boxes) < options.max_per_photo:
        block = _largest_free_block(free, min_cols, min_rows)
        if block is None:
            break
        col, row, n_cols, n_rows = block
        x, y = col * cell, row * cell
        box = (x, y, min(w, (col + n_cols) * cell) - x, min(h, (row + n_rows) * cell) - y)
        free[row:row + n_rows, col:col + n_cols] = False
        if box[2] >= options.min_width_px and box[3] >= options.min_height_px:  # else clipped at the edge
            boxes.append(box)
    return boxes


def background_crops(images_dir: str | os.PathLike, masks_dir: str | os.PathLike,
                     mask_options: CutoutOptions = CutoutOptions(),
                     options: CropOptions = CropOptions()) -> Iterator[tuple[str, np.ndarray]]:
    """(file name, BGR crop) of the object-free parts of every photo that has a mask.

    The objects are the pixels ``mask_options`` selects (the ones the cutouts are made of, small
    pieces included); the crops avoid them by ``options.margin_px``. Names are
    ``<photo>_bg<k>.png``, k = 0 for the largest crop of the photo. Photos are paired with masks
    as ``cutouts_from_masks`` pairs them (which warns about photos without a mask).

    Raises:
        What ``photo_mask_pairs``, ``read_photo_and_mask`` and ``object_masks`` raise.
    """
    every_pixel = replace(mask_options, min_area_px=1, keep_together=True)
    for photo_path, mask_path in photo_mask_pairs(images_dir, masks_dir, warn=False):
        photo, mask_image = read_photo_and_mask(photo_path, mask_path)
        occupied = np.zeros(photo.shape[:2], bool)
        for mask in object_masks(mask_image, every_pixel, what=str(mask_path)):
            occupied |= mask
        for k, (x, y, w, h) in enumerate(free_rectangles(occupied, options)):
            yield f"{photo_path.stem}_bg{k}.png", np.ascontiguousarray(photo[y:y + h, x:x + w])
