"""Where a layer lies on the image: its overlap window, and the extent and base of a footprint.

A footprint is the (h, w) bool array of the pixels a layer covers (``compose.Layer.footprint``);
a layer pasted at top-left ``(x, y)`` overlaps the image in ``paste_window``. Compositing,
placement and annotation all measure layers with these helpers, so they live below all three.
"""

from __future__ import annotations

import cv2
import numpy as np


def paste_window(layer_shape: tuple[int, int], x: int, y: int, width: int, height: int):
    """Overlap of a layer at top-left ``(x, y)`` with the image.

    Returns:
        ``(image_slices, layer_slices)`` as ``(rows, cols)`` slice pairs, or None when the
        layer lies wholly outside the image.
    """
    h, w = layer_shape
    x0, y0, x1, y1 = max(x, 0), max(y, 0), min(x + w, width), min(y + h, height)
    if x0 >= x1 or y0 >= y1:
        return None
    return (slice(y0, y1), slice(x0, x1)), (slice(y0 - y, y1 - y), slice(x0 - x, x1 - x))


def footprint_box(footprint: np.ndarray) -> tuple[int, int, int, int]:
    """``(row0, row1, col0, col1)`` inclusive extent of a non-empty footprint (h, w) bool."""
    x, y, w, h = cv2.boundingRect(footprint.view(np.uint8))
    return y, y + h - 1, x, x + w - 1


def base_point(footprint: np.ndarray) -> tuple[float, float]:
    """Bottom centre ``(x, y)`` of a non-empty footprint in its own pixel coordinates.

    ``y`` is the bottom edge of the lowest row (``row + 0.5``: where the object meets the
    ground), ``x`` the mean centre of the lowest rows (the lowest 5 %, at least 2), so that a
    slightly rotated base is not reduced to its lowest corner.
    """
    rows = np.flatnonzero(footprint.any(axis=1))
    bottom = int(rows[-1])
    band = rows[rows > bottom - max(2, round(0.05 * (bottom - rows[0] + 1)))]
    centres = [(cols[0] + cols[-1]) / 2.0 for cols in (np.flatnonzero(footprint[r]) for r in band)]
    return float(np.mean(centres)), bottom + 0.5


def inside_count(footprint: np.ndarray, x: int, y: int, width: int, height: int) -> int:
    """Footprint pixels that fall inside a ``width x height`` image at top-left ``(x, y)``."""
    window = paste_window(footprint.shape, x, y, width, height)
    if window is None:
        return 0
    _, (lrows, lcols) = window
    return int(np.count_nonzero(footprint[lrows, lcols]))
