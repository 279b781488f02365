"""Where a detection lies on a pixel grid: the crop of a mask or of a box (pixel conventions).

Pixel (x, y) has its centre at integer coordinates (OpenCV), so it covers [x - 0.5, x + 0.5]; a
COCO box [x, y, w, h] in pixel-edge coordinates covers the pixels whose centres lie inside it.
"""

from __future__ import annotations

import numpy as np

BOX_MARGIN_PX = 3


def mask_extent(mask: np.ndarray, box_xyxy: np.ndarray | None = None,
                margin_px: int = BOX_MARGIN_PX) -> tuple[int, int, int, int] | None:
    """The tight row/column range of a mask's pixels.

    Args:
        mask: (H, W) bool mask.
        box_xyxy: the detection's box; the mask is searched inside it plus ``margin_px`` (so a
            large image is not scanned per detection). None scans the whole mask.

    Returns:
        (row0, row1, col0, col1), ends exclusive, or None for an empty mask.
    """
    h, w = mask.shape
    r0 = c0 = 0
    window = mask
    if box_xyxy is not None:
        x0, y0, x1, y1 = box_xyxy
        r0, c0 = max(0, int(np.floor(y0)) - margin_px), max(0, int(np.floor(x0)) - margin_px)
        window = mask[r0 : min(h, int(np.ceil(y1)) + margin_px), c0 : min(w, int(np.ceil(x1)) + margin_px)]
    rows = np.flatnonzero(window.any(1))
    if rows.size == 0:
        return None
    cols = np.flatnonzero(window[rows[0] : rows[-1] + 1].any(0))
    return r0 + int(rows[0]), r0 + int(rows[-1]) + 1, c0 + int(cols[0]), c0 + int(cols[-1]) + 1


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
