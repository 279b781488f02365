"""Box formats and their conversions (this module owns them).

Boxes have two formats, named in every variable: ``boxes_xyxy`` (x0, y0, x1, y1, as torchvision
uses) and ``boxes_xywh`` (COCO's ``bbox``), in pixels. The conversions below are the only ones in
the project, and ``mask_bbox_xywh`` is the one tight box of a mask (pixel ``(x, y)`` covers
``[x, x+1] x [y, y+1]``, so the box spans pixel edges).
"""

from __future__ import annotations

import numpy as np


def boxes_xyxy_to_xywh(boxes_xyxy: np.ndarray) -> np.ndarray:
    """Convert boxes from corner form to COCO form.

    Args:
        boxes_xyxy: (N, 4) float array of ``x0, y0, x1, y1`` in pixels.

    Returns:
        (N, 4) float array of ``x, y, w, h``.
    """
    boxes = np.asarray(boxes_xyxy, dtype=np.float64).reshape(-1, 4)
    return np.concatenate([boxes[:, :2], boxes[:, 2:] - boxes[:, :2]], axis=1)


def boxes_xywh_to_xyxy(boxes_xywh: np.ndarray) -> np.ndarray:
    """Convert boxes from COCO form ``x, y, w, h`` to corner form ``x0, y0, x1, y1``.

    Args:
        boxes_xywh: (N, 4) float array in pixels.

    Returns:
        (N, 4) float array.
    """
    boxes = np.asarray(boxes_xywh, dtype=np.float64).reshape(-1, 4)
    return np.concatenate([boxes[:, :2], boxes[:, :2] + boxes[:, 2:]], axis=1)


def mask_bbox_xywh(mask: np.ndarray) -> list[int]:
    """Tight box of the True pixels of a mask, in COCO form (integers, pixel edges).

    Args:
        mask: (H, W) bool or uint8 array.

    Returns:
        ``[x, y, w, h]``; ``[0, 0, 0, 0]`` for an empty mask.
    """
    rows = np.flatnonzero(np.any(mask, axis=1))
    if rows.size == 0:
        return [0, 0, 0, 0]
    cols = np.flatnonzero(np.any(mask, axis=0))
    return [int(cols[0]), int(rows[0]), int(cols[-1] - cols[0] + 1), int(rows[-1] - rows[0] + 1)]
