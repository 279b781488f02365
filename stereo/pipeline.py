"""One stereo pair from raw images to disparity and 3D per detection (arrays in, arrays out).

``process_pair`` chains the steps the CLI, the benchmarks and a caller with its own detector
use: scale the calibration to the images, rectify (cached maps), compute the disparity with the
configured preset, and attach 3D to detections. Detections are plain arrays
(``synthloc.detections.Detections``, the class ``detect`` returns): boxes and optional masks on the raw left image, scores and labels; they are
carried onto the rectified grid for the depth lookup, while the 3D results come back in the raw
left camera's frame (identical to the rectified one for ``rectified: true``).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from synthloc.detections import Detections

from .calib import StereoCalibration
from .config import StereoConfig
from .disparity import DisparityMap, compute_disparity, search_range
from .ground import GroundPlane, fit_ground_plane, ground_candidates
from .localize import LocalizeConfig, Localization, localize
from .rectify import Rectification, rectification, rectify_boxes, rectify_mask_crops, rectify_pair, to_raw_frame
from .regions import crop_mask


@dataclass(frozen=True, eq=False)
class PairResult:
    """What ``process_pair`` produced for one pair.

    Attributes:
        rectification: the (cached) rectification used; its geometry is the disparity's camera.
        left, right: the rectified images.
        disparity: disparity on the rectified left grid.
        localization: 3D per detection in the raw left camera frame, or None without detections.
        ground: the ground plane used for ground-plane depths (rectified left camera frame):
            the given one, or the one fitted to this pair; None when there was none.
    """

    rectification: Rectification
    left: np.ndarray
    right: np.ndarray
    disparity: DisparityMap
    localization: Localization | None
    ground: GroundPlane | None = None


def grey_float(image: np.ndarray) -> np.ndarray:
    """(H, W) float32 grey version of a BGR or grey uint8 image."""
    grey = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY) if image.ndim == 3 else image
    return grey.astype(np.float32)


def process_pair(left: np.ndarray, right: np.ndarray, calibration: StereoCalibration, config: StereoConfig,
                 detections: Detections | None = None, ground: GroundPlane | None = None,
                 fit_ground: bool = True) -> PairResult:
    """Rectify, match and (optionally) localise one pair.

    Args:
        left, right: (H, W, 3) BGR uint8 raw images of one size.
        calibration: the rig's calibration (rescaled here when the images are a uniform resize).
        config: the resolved stereo configuration.
        detections: on the raw left image, or None.
        ground: the ground plane in the raw left camera frame (e.g. ``stereo.io.read_ground``),
            or None: then, when ``config.localize.depth`` may use ground-plane depths (``ground``
            or ``auto``), one is fitted to this pair's disparity with ``config.ground`` (``fit_ground``
            False: never).

    Raises:
        ValueError: the images do not match the calibration.
    """
    h, w = left.shape[:2]
    calib = calibration.for_image_size((w, h), what=f"the {w}x{h} images")
    rect = rectification(calib, config.rectify.alpha)
    left_r, right_r = rectify_pair(rect, left, right)
    max_d = search_range(rect.geometry, w, max_disparity_px=config.max_disparity_px, min_depth_m=config.min_depth_m)
    disparity = compute_disparity(left_r, right_r, config.disparity, max_d)
    plane = ground.rotated(rect.R1) if ground is not None else None
    if plane is None and fit_ground and detections is not None and config.localize.depth in ("ground", "auto"):
        plane = fit_ground_plane(ground_candidates(disparity.measured_px, rect.geometry, config.ground,
                                                   disparity.confidence, config.localize.min_confidence), config.ground)
    localization = None
    if detections is not None:
        localization = attach_3d(rect, disparity, left_r, right_r, detections, config.localize, plane)
    return PairResult(rect, left_r, right_r, disparity, localization, plane)


def attach_3d(rect: Rectification, disparity: DisparityMap, left_rectified: np.ndarray, right_rectified: np.ndarray,
              detections: Detections, config: LocalizeConfig, ground: GroundPlane | None = None) -> Localization:
    """3D per detection, detections given on the raw left image, results in the raw left frame.

    Masks travel as tight crops (raw crop -> rectified crop): no per-detection full-image array.
    A monocular depth given on the raw image is taken as the depth in the rectified frame (they
    differ by the small rectifying rotation; identical for ``rectified: true``).

    Args:
        rect: the pair's rectification.
        disparity: on the rectified left grid; depth is measured on its map and confidence.
        left_rectified, right_rectified: the rectified images (for the sub-pixel refinement).
        detections: on the raw left image.
        config: localisation parameters.
        ground: the ground plane in the rectified left camera frame, or None.
    """
    images = (grey_float(left_rectified), grey_float(right_rectified)) if config.refine else None
    n = len(detections)
    mono = detections.depth_mono_m if detections.depth_mono_m is not None else np.full(n, np.nan)
    common = {"confidence": disparity.confidence, "images": images, "observed": rect.observed,
              "disparity_step_px": disparity.step_px, "ground": ground, "config": config}
    parts: list[tuple[np.ndarray, Localization]] = []
    masked = np.flatnonzero(detections.has_mask)
    if masked.size:
        crops = rectify_mask_crops(rect, [crop_mask(detections.masks[k], detections.boxes_xyxy[k]) for k in masked])
        parts.append((masked, localize(disparity.disparity_px, rect.geometry, rectify_boxes(
            rect, detections.boxes_xyxy[masked]), masks=crops, depth_mono_m=mono[masked], **common)))
    boxed = np.flatnonzero(~detections.has_mask)
    if boxed.size:
        parts.append((boxed, localize(disparity.disparity_px, rect.geometry,
                                      rectify_boxes(rect, detections.boxes_xyxy[boxed]), depth_mono_m=mono[boxed],
                                      **common)))
    merged = {"location_3d": np.full((n, 3), np.nan), "base_3d": np.full((n, 3), np.nan),
              "distance_m": np.full(n, np.nan), "diameter_m": np.full(n, np.nan),
              "depth_std_m": np.full(n, np.nan), "valid_fraction": np.zeros(n),
              "depth_mono_m": np.full(n, np.nan), "depth_ground_m": np.full(n, np.nan)}
    labels = {key: [None] * n for key in ("status", "diameter_status", "depth_source", "stereo_status",
                                          "ground_status")}
    for index, part in parts:
        for key, values in merged.items():
            values[index] = getattr(part, key)
        for key, values in labels.items():
            for k, value in zip(index, getattr(part, key)):
                values[k] = value
    merged["location_3d"] = to_raw_frame(rect, merged["location_3d"])
    merged["base_3d"] = to_raw_frame(rect, merged["base_3d"])
    return Localization(**{key: tuple(values) for key, values in labels.items()}, **merged)
