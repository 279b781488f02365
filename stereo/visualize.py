"""Pictures: a disparity colour map with a legend, and detections labelled with their 3D."""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np

from synthloc.draw import colormap_bgr, draw_instances

from .localize import Localization

_FONT = cv2.FONT_HERSHEY_SIMPLEX


def colorize_disparity(disparity_px: np.ndarray, max_disparity_px: float | None = None) -> np.ndarray:
    """A TURBO colour map of a disparity (near = red, far = blue, none = black) with a legend.

    Args:
        disparity_px: (H, W) float disparity in pixels, NaN = no estimate.
        max_disparity_px: value mapped to the top colour; by default the 99th percentile.

    Returns:
        (H, W + legend, 3) uint8 BGR image: the map, then a colour bar labelled in pixels.
    """
    colour, top = colormap_bgr(disparity_px, max_disparity_px or None)
    if top < 1e-3:  # a map of (near) zeros: keep the legend's scale readable
        colour, top = colormap_bgr(disparity_px, 1e-3)
    h = colour.shape[0]
    scale = max(0.35, h / 900.0)
    (text_w, text_h), _ = cv2.getTextSize(f"{top:.0f} px", _FONT, scale, 1)
    legend_w = max(40, 24 + text_w + 12)
    legend = np.full((h, legend_w, 3), 255, np.uint8)
    margin = min(max(text_h + 6, h // 20), (h - 1) // 2)  # a tiny map still gets a one-row bar
    bar = np.linspace(255, 0, h - 2 * margin).astype(np.uint8)[:, None]
    legend[margin:h - margin, 6:20] = cv2.applyColorMap(np.repeat(bar, 14, axis=1), cv2.COLORMAP_TURBO)
    for fraction in np.linspace(0.0, 1.0, 5):
        y = int(round(h - margin - fraction * (h - 2 * margin - 1)))
        cv2.line(legend, (20, y), (24, y), (0, 0, 0), 1)
        cv2.putText(legend, f"{fraction * top:.0f}", (26, min(h - 2, y + text_h // 2)), _FONT, scale, (0, 0, 0), 1,
                    cv2.LINE_AA)
    cv2.putText(legend, "px", (6, max(text_h + 2, margin - 4)), _FONT, scale, (0, 0, 0), 1, cv2.LINE_AA)
    return np.concatenate([colour, legend], axis=1)


def label_3d(location_3d: Sequence[float], diameter_m: float, status: str, category: str | None = None) -> str:
    """``"trunk: 1.23 -0.40 5.61 m, D 31 cm"`` (Hershey fonts have no Ø), or the failure status.

    The colon keeps a name that is only a category id (``"1: 1.23 ..."``) apart from the numbers.
    """
    name = f"{category}: " if category else ""
    if status != "ok" or not np.all(np.isfinite(location_3d)):
        return f"{name}{status}"
    x, y, z = location_3d
    text = f"{name}{x:.2f} {y:.2f} {z:.2f} m"
    if np.isfinite(diameter_m):
        text += f", D {diameter_m * 100:.0f} cm"
    return text


def draw_localization(image_bgr: np.ndarray, boxes_xyxy: np.ndarray, masks: np.ndarray | None,
                      localization: Localization, categories: Sequence[str | None] | None = None) -> np.ndarray:
    """Boxes, masks and 3D labels of detections drawn on a copy of the left image.

    Args:
        image_bgr: (H, W, 3) uint8 left image (the grid the boxes and masks live on).
        boxes_xyxy: (N, 4) float boxes. masks: (N, H, W) bool or None.
        localization: their 3D. categories: N names or None.

    Returns:
        A new (H, W, 3) uint8 image, one colour per detection.
    """
    n = len(boxes_xyxy)
    names = list(categories) if categories is not None else [None] * n
    labels = [label_3d(localization.location_3d[i], localization.diameter_m[i], localization.status[i], names[i])
              for i in range(n)]
    return draw_instances(image_bgr, masks=masks, boxes_xyxy=boxes_xyxy, labels=labels)
