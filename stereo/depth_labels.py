"""Depth labels for a monocular depth head, with no hand work (pure numpy).

A depth head learns from depth maps in metres on the left image's grid, NaN where the depth is
unknown (the loss skips those pixels). Two sources, both made by ``stereo depth-labels``:

- exact ground truth: a synthgen ``--stereo`` dataset's disparity maps (``OUT/disparity``) and
  its rig (``OUT/calib.yaml``): Z = f * B / (d + doffs) everywhere (objects, ground, background);
- pseudo-labels from the user's own rectified stereo pairs, no labelling at all: the stereo
  pipeline's confident matches only (``DisparityMap.measured_px``: uniqueness and left-right
  checked, never completed values) whose confidence is at least ``min_confidence`` (1: a match
  its superpixel's plane confirms, ``stereo.completion.CONFIDENCE``). They are sparse
  (textureless and occluded areas stay unknown) and carry stereo's errors, which grow as Z^2.
"""

from __future__ import annotations

import numpy as np

from synthloc.stereo_geometry import StereoGeometry

from .disparity import DisparityMap


def depth_from_disparity_labels(disparity_px: np.ndarray, geometry: StereoGeometry,
                                max_depth_m: float = np.inf) -> np.ndarray:
    """(H, W) float32 depth in metres of a disparity map; NaN where unknown or beyond ``max_depth_m``.

    Args:
        disparity_px: (H, W) float disparity in pixels (NaN = unknown).
        geometry: the rectified rig.
    """
    depth = geometry.depth_from_disparity(disparity_px)
    with np.errstate(invalid="ignore"):
        depth[~(depth <= max_depth_m)] = np.nan
    return depth.astype(np.float32)


def pseudo_depth_labels(disparity: DisparityMap, geometry: StereoGeometry, min_confidence: float = 1.0,
                        max_depth_m: float = np.inf) -> np.ndarray:
    """Sparse depth labels from one stereo pair's disparity: its confident matches only.

    Args:
        disparity: the pair's ``compute_disparity`` output (with the completion for a confidence map).
        geometry: the rectified rig.
        min_confidence: smallest confidence (0..1) of a kept match (ignored without a confidence map).
        max_depth_m: farther pixels are left unknown.

    Returns:
        (H, W) float32 depth in metres on the rectified left grid, NaN = unknown.
    """
    matched = np.array(disparity.measured_px, dtype=np.float64)
    if disparity.confidence is not None:
        matched[~(disparity.confidence >= min_confidence)] = np.nan
    return depth_from_disparity_labels(matched, geometry, max_depth_m)
