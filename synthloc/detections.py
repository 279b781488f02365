"""Detections on one image as plain arrays: what ``detect`` produces and ``stereo`` consumes.

One class for both sides: a detector's output (``detect.predict.Predictor``) and the entries
of a ``detect predict`` results file (``stereo.io.detections_from_entries``) are the same data,
so ``stereo localize --checkpoint`` hands the predictor's output to the pipeline as it is.
Category ids are the dataset's (COCO ids), never a model's internal labels
(``detect.data.LabelMap`` is the one map between the two).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .masks import encode_rle


@dataclass(frozen=True, eq=False)
class Detections:
    """N detections on one image, on its pixel grid (for stereo: the raw left image).

    Attributes:
        boxes_xyxy: (N, 4) float boxes ``x0, y0, x1, y1`` in pixels (float32 from a detector,
            float64 from a results file).
        masks: (N, H, W) bool masks, or None when no detection has one (a box model).
        has_mask: (N,) bool, which detections' masks are real (the others use their box).
        scores: (N,) float confidences in 0..1.
        category_ids: (N,) int64 category ids of the dataset.
        categories: N category names (None where unknown).
        segmentations: N COCO segmentations as given (None where absent), written back as
            they are; None: made from ``masks`` (RLE) when written (``coco_segmentation``).
        depth_mono_m: (N,) float monocular depths in metres of a depth head (NaN where it could
            not be measured), or None when there is none.
        depth_map_m: (H, W) float32 the depth head's dense depth map in metres, or None.
    """

    boxes_xyxy: np.ndarray
    masks: np.ndarray | None
    has_mask: np.ndarray
    scores: np.ndarray
    category_ids: np.ndarray
    categories: tuple[str | None, ...]
    segmentations: tuple | None = None
    depth_mono_m: np.ndarray | None = None
    depth_map_m: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.boxes_xyxy)

    def coco_segmentation(self, k: int) -> dict | list | None:
        """Detection ``k``'s COCO segmentation: as given, else its mask as RLE, else None."""
        if self.segmentations is not None:
            return self.segmentations[k]
        if self.masks is not None and self.has_mask[k]:
            return encode_rle(self.masks[k])
        return None
