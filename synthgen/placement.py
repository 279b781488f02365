"""Where layers land: anchors on the ground band, perspective, truncation and occlusion bounds.

Pure functions on footprints (bool arrays of the pixels a layer covers, see ``Layer``). The
bounds are measured on those footprints, in paint order:

- truncation: the fraction of a footprint outside the image, at most ``max_truncation``;
- occlusion: for every earlier layer, the fraction of its footprint hidden by later ones, at
  most ``max_occlusion`` after the new layer is added.

``perspective_factor`` is the one place where the row of an object's base sets its size in
ground mode; in camera mode (``placement.mode: camera``, ``--stereo``) the rig does instead
(``synthgen.camera``: pixel size ``f * size / Z``, base row from camera height and pitch), and
``place`` only draws the column. The footprint helpers themselves are ``synthgen.footprint``.
"""

from __future__ import annotations

import math

import numpy as np

from .config import PlacementConfig
from .footprint import footprint_box, inside_count, paste_window


def sample_bottom_row(rng: np.random.Generator, config: PlacementConfig, height: int) -> int:
    """Image row (may exceed ``height - 1``) on which a ground-anchored object's base lands."""
    low, high = config.ground_band
    return int(math.floor(rng.uniform(low, high) * height - 1e-9)) if high > low else int(low * height)


def perspective_factor(bottom_row: int, config: PlacementConfig, height: int) -> float:
    """Size multiplier for an object whose base is on ``bottom_row`` (1 without perspective)."""
    if config.mode != "ground" or not config.perspective:
        return 1.0
    low, high = config.ground_band
    t = 0.5 if high <= low else float(np.clip((bottom_row / height - low) / (high - low), 0.0, 1.0))
    near_far = config.perspective_scale
    return near_far[0] + t * (near_far[1] - near_far[0])


class Occupancy:
    """Which layer's footprint is topmost at each pixel, and how much of each is still seen.

    Args:
        width, height: image size in pixels.
    """

    def __init__(self, width: int, height: int):
        self.width, self.height = width, height
        self.owner = np.full((height, width), -1, np.int16)  # paint-order index, -1 = none
        self.whole: list[int] = []    # footprint pixels of each layer
        self.inside: list[int] = []   # ... of them inside the image
        self.visible: list[int] = []  # ... of them not covered by a later layer
        self._last: tuple | None = None  # the latest query, which add() usually repeats

    def _covered_counts(self, footprint: np.ndarray, x: int, y: int) -> np.ndarray:
        last = self._last
        if last is not None and last[0] is footprint and last[1:3] == (x, y) and last[3] == len(self.whole):
            return last[4]
        window = paste_window(footprint.shape, x, y, self.width, self.height)
        if window is None or not self.whole:
            covered = np.zeros(len(self.whole), np.int64)
        else:
            (rows, cols), (lrows, lcols) = window
            under = self.owner[rows, cols][footprint[lrows, lcols]]
            covered = np.bincount(under[under >= 0], minlength=len(self.whole))
        self._last = (footprint, x, y, len(self.whole), covered)
        return covered

    def occlusion_after(self, footprint: np.ndarray, x: int, y: int) -> float:
        """Largest occluded fraction of any earlier layer if this footprint were added."""
        covered = self._covered_counts(footprint, x, y)
        if not covered.any():
            return 0.0
        hidden = np.asarray(self.inside) - np.asarray(self.visible) + covered
        return float(np.max(hidden / np.asarray(self.whole)))

    def add(self, footprint: np.ndarray, x: int, y: int) -> None:
        """Record a placed layer (in paint order)."""
        covered = self._covered_counts(footprint, x, y)
        for k in np.flatnonzero(covered):
            self.visible[k] -= int(covered[k])
        window = paste_window(footprint.shape, x, y, self.width, self.height)
        inside = 0
        if window is not None:
            (rows, cols), (lrows, lcols) = window
            part = footprint[lrows, lcols]
            self.owner[rows, cols][part] = len(self.whole)
            inside = int(np.count_nonzero(part))
        self.whole.append(int(np.count_nonzero(footprint)))
        self.inside.append(inside)
        self.visible.append(inside)


def place(rng: np.random.Generator, footprint: np.ndarray, occupancy: Occupancy, config: PlacementConfig,
          bottom_row: int | None = None, x_center_px: float | None = None,
          x_spread_px: float = 0.0) -> tuple[int, int] | None:
    """Top-left ``(x, y)`` for a layer, or None when no try respects the bounds.

    Uniform mode draws both coordinates; ground mode (``bottom_row`` given) puts the lowest
    footprint row on ``bottom_row`` and draws only ``x``. Positions are drawn so that at most
    about ``max_truncation`` of the footprint's box leaves the image, then checked exactly.

    Args:
        rng: the image's generator.
        footprint: (h, w) bool, non-empty, no larger than the image.
        occupancy: layers placed so far (not modified).
        config: placement bounds.
        bottom_row: ground mode's base row.
        x_center_px: a drawn column for the footprint box's centre (``layout.mode: empirical``):
            the first try puts it there, later ones up to ``x_spread_px`` away.
    """
    width, height = occupancy.width, occupancy.height
    row0, row1, col0, col1 = footprint_box(footprint)
    t = config.max_truncation
    slack_x = int(math.floor(t * (col1 - col0 + 1)))
    slack_y = int(math.floor(t * (row1 - row0 + 1)))
    x_range = (-col0 - slack_x, width - 1 - col1 + slack_x)
    y_range = (-row0 - slack_y, height - 1 - row1 + slack_y)
    min_inside = (1.0 - t) * np.count_nonzero(footprint)
    for attempt in range(config.max_tries):
        if x_center_px is None:
            x = int(rng.integers(x_range[0], max(x_range) + 1))
        else:
            offset = float(rng.uniform(-x_spread_px, x_spread_px)) if attempt else 0.0
            x = int(np.clip(round(x_center_px + offset - (col0 + col1) / 2), x_range[0], max(x_range)))
        y = bottom_row - row1 if bottom_row is not None else int(rng.integers(y_range[0], max(y_range) + 1))
        if inside_count(footprint, x, y, width, height) < min_inside:
            continue
        if occupancy.occlusion_after(footprint, x, y) > config.max_occlusion:
            continue
        return x, y
    return None
