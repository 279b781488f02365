"""Where a detection lies on a pixel grid: a mask's tight crop, or a box's pixels (conventions).

Pixel (x, y) has its centre at integer coordinates (OpenCV), so it covers [x - 0.5, x + 0.5]; a
COCO box [x, y, w, h] in pixel-edge coordinates covers the pixels whose centres lie inside it.
A mask is always located by its own pixels, never by its box: a detection file whose box does
not enclose its mask must not silently lose part of the mask.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np


@dataclass(frozen=True, eq=False)
class MaskCrop:
    """A mask stored as its tight crop on an image grid.

    Attributes:
        row0, col0: the crop's top-left pixel on the grid.
        mask: (h, w) bool, C-contiguous; its first/last row and column each hold a pixel.
    """

    row0: int
    col0: int
    mask: np.ndarray

    @property
    def extent(self) -> tuple[int, int, int, int]:
        """(row0, row1, col0, col1), ends exclusive."""
        h, w = self.mask.shape
        return self.row0, self.row0 + h, self.col0, self.col0 + w


def mask_extent(mask: np.ndarray) -> tuple[int, int, int, int] | None:
    """The tight row/column range of a mask's pixels (one vectorised scan of the whole mask).

    Args:
        mask: (H, W) bool mask.

    Returns:
        (row0, row1, col0, col1), ends exclusive, or None for an empty mask.
    """
    x, y, w, h = cv2.boundingRect(np.ascontiguousarray(mask).view(np.uint8))
    if w == 0 or h == 0:
        return None
    return y, y + h, x, x + w


def crop_mask(mask: np.ndarray, hint_xyxy: np.ndarray | None = None, margin_px: int = 3) -> MaskCrop | None:
    """The tight crop of a mask, or None when it is empty.

    Args:
        mask: (H, W) bool mask.
        hint_xyxy: the detection's box, where the mask most likely lies: when the box plus
            ``margin_px`` holds every mask pixel (counted on the whole mask, so a mask beyond its
            box is never cut) only that window is searched; None searches the whole mask.
    """
    mask = np.asarray(mask, bool)
    r0 = c0 = 0
    window = mask
    if hint_xyxy is not None and np.all(np.isfinite(hint_xyxy)):
        h, w = mask.shape
        x0, y0, x1, y1 = hint_xyxy
        r0, c0 = min(h, max(0, int(np.floor(y0)) - margin_px)), min(w, max(0, int(np.floor(x0)) - margin_px))
        r1, c1 = max(r0, min(h, int(np.ceil(y1)) + margin_px)), max(c0, min(w, int(np.ceil(x1)) + margin_px))
        window = mask[r0:r1, c0:c1]
        if window.size == 0 or cv2.countNonZero(window.view(np.uint8)) != cv2.countNonZero(mask.view(np.uint8)):
            r0 = c0 = 0
            window = mask
    extent = mask_extent(window)
    if extent is None:
        return None
    a, b, c, d = extent
    return MaskCrop(r0 + a, c0 + c, np.ascontiguousarray(window[a:b, c:d]))


def box_extent(box_xyxy: np.ndarray, width: int, height: int) -> tuple[int, int, int, int] | None:
    """The row/column range of the pixels whose centres lie inside a box, clipped to the image.

    Returns:
        (row0, row1, col0, col1), ends exclusive, or None when no pixel centre is inside.
    """
    x0, y0, x1, y1 = box_xyxy
    c0, c1 = max(0, int(np.ceil(x0 - 0.5))), min(width, int(np.floor(x1 - 0.5)) + 1)
    r0, r1 = max(0, int(np.ceil(y0 - 0.5))), min(height, int(np.floor(y1 - 0.5)) + 1)
    if c1 <= c0 or r1 <= r0:
        return None
    return r0, r1, c0, c1


def row_extents(shape: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per row of a (h, w) bool crop: has-pixels flag, first column, last column (vectorised)."""
    has = shape.any(1)
    first = shape.argmax(1)
    last = shape.shape[1] - 1 - shape[:, ::-1].argmax(1)
    return has, first, last


def base_band(rows: np.ndarray, first: np.ndarray, last: np.ndarray, band_fraction: float) -> tuple[np.ndarray, int, float]:
    """Where a mask meets the ground: its lowest rows, and the bottom-centre point of them.

    Args:
        rows: (n,) ascending crop rows that hold mask pixels.
        first, last: (n,) their first and last columns.
        band_fraction: share of the mask's height, from the bottom, that forms the band (at
            least two rows).

    Returns:
        ``(band, base_row, base_col)``: (n,) bool, the rows of the band; the lowest band row at
        least half as wide as the band's median width (a stray thin row below the object is no
        contact); the median centre column of the band rows. The contact point on the image is
        ``(base_col + col0, base_row + 0.5 + row0)``: the bottom edge of that row, where
        synthgen puts the ground.
    """
    top, bottom = int(rows[0]), int(rows[-1])
    band = rows >= bottom - max(2, int(round(band_fraction * (bottom - top + 1)))) + 1
    widths = last[band] - first[band] + 1
    base_row = int(rows[band][widths >= 0.5 * np.median(widths)].max())
    base_col = float(np.median((first[band] + last[band]) / 2.0))
    return band, base_row, base_col
