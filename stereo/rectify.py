"""Rectification: stereoRectify + initUndistortRectifyMap once per calibration, then remap.

``rectification(calibration, alpha)`` is cached, so a folder of pairs computes the maps once.
Its ``geometry`` comes from stereoRectify's P1/P2 (and matches its Q): the focal length,
principal point and baseline on the rectified grid are never guessed. A ``rectified: true``
calibration gets an identity rectification: no remapping, and the input grid is the output grid.

Detections given on the raw left image are carried onto the rectified grid here
(``rectify_mask_crops``/``rectify_masks``, ``rectify_boxes``), and 3D points come back to the raw
left camera frame with ``to_raw_frame`` (x_raw = R1^T x_rect). ``Rectification.observed`` tells
which rectified pixels show the raw image at all (with ``alpha`` > 0 the rectified frame has
borders that no raw pixel reaches): a mask that ends there is cut, like one at the image edge.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import cv2
import numpy as np

from synthloc.stereo_geometry import StereoGeometry, on_image, stereo_rectify

from .calib import StereoCalibration
from .regions import MaskCrop, crop_mask


@dataclass(frozen=True, eq=False)
class Rectification:
    """Everything needed to rectify a pair of one calibration and to map detections and points.

    Attributes:
        calibration: the calibration (at the images' size).
        geometry: the camera model on the rectified grid.
        R1: (3, 3) rotation raw left camera -> rectified left camera (identity when rectified).
        P1, P2: (3, 4) rectified projection matrices.
        Q: (4, 4) disparity-to-depth matrix (from stereoRectify when it ran).
        maps_left, maps_right: ``initUndistortRectifyMap`` maps (CV_16SC2 and its fraction
            table) for the images, None for an already rectified calibration.
        mask_maps: float32 (map_x, map_y) of the left view, for nearest-neighbour mask
            remapping (the fixed-point maps would floor instead of round).
        observed: (H, W) bool, the rectified left pixels whose source lies inside the raw
            left image; None when no remapping happens (every pixel is observed).
    """

    calibration: StereoCalibration
    geometry: StereoGeometry
    R1: np.ndarray
    P1: np.ndarray
    P2: np.ndarray
    Q: np.ndarray
    maps_left: tuple[np.ndarray, np.ndarray] | None
    maps_right: tuple[np.ndarray, np.ndarray] | None
    mask_maps: tuple[np.ndarray, np.ndarray] | None
    observed: np.ndarray | None

    @property
    def identity(self) -> bool:
        """True when no remapping happens (the calibration is already rectified)."""
        return self.maps_left is None

    @property
    def image_size(self) -> tuple[int, int]:
        """(width, height) of both the raw and the rectified grid."""
        return self.calibration.image_size


@functools.lru_cache(maxsize=8)
def rectification(calibration: StereoCalibration, alpha: float = 0.0) -> Rectification:
    """Rectification of a calibration (cached per calibration and alpha).

    Args:
        calibration: at the size of the images to rectify (see ``for_image_size``).
        alpha: stereoRectify's free scaling, 0 (only valid pixels, zoomed in) .. 1 (all source
            pixels kept, black borders); -1 for OpenCV's default. Ignored when rectified.

    Raises:
        ValueError: alpha out of range, or a rig that is not horizontal left-right.
    """
    if calibration.rectified:
        geometry = calibration.rectified_geometry()
        k2 = calibration.k2
        P1 = np.hstack([calibration.k1, np.zeros((3, 1))])
        P2 = np.hstack([k2, [[-geometry.fb], [0.0], [0.0]]])
        return Rectification(calibration, geometry, np.eye(3), P1, P2, geometry.Q, None, None, None, None)
    if not (alpha == -1 or 0.0 <= alpha <= 1.0):
        raise ValueError(f"rectification alpha {alpha}: expected a value in 0..1, or -1 for OpenCV's default")
    t = calibration.t_m
    if abs(t[0]) < abs(t[1]):
        raise ValueError(f"{calibration.source}: T {t.tolist()} describes a vertical rig: only left-right "
                         "(horizontal) stereo pairs are supported")
    if t[0] > 0:
        raise ValueError(f"{calibration.source}: T[0] = {t[0]:g} m > 0 puts the right camera to the left of "
                         "the left one: swap --left and --right (or the cameras of the calibration)")
    size = calibration.image_size
    R1, R2, P1, P2, Q = stereo_rectify(calibration.k1, calibration.d1, calibration.k2, calibration.d2, size,
                                       calibration.r, t, alpha)
    geometry = StereoGeometry.from_projections(P1, P2)
    assert np.allclose(geometry.Q, Q, rtol=1e-6, atol=1e-9), "StereoGeometry disagrees with stereoRectify's Q"
    maps_left = cv2.initUndistortRectifyMap(calibration.k1, calibration.d1, R1, P1, size, cv2.CV_16SC2)
    maps_right = cv2.initUndistortRectifyMap(calibration.k2, calibration.d2, R2, P2, size, cv2.CV_16SC2)
    mask_maps = cv2.initUndistortRectifyMap(calibration.k1, calibration.d1, R1, P1, size, cv2.CV_32FC1)
    observed = on_image(*mask_maps, size)
    return Rectification(calibration, geometry, R1, P1, P2, Q, maps_left, maps_right, mask_maps, observed)


def rectify_pair(rect: Rectification, left: np.ndarray, right: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Remap a raw pair onto the rectified grid (returned unchanged when already rectified).

    Args:
        left, right: (H, W) or (H, W, C) images of the calibration's size.

    Returns:
        The rectified left and right images, same shapes and dtypes.
    """
    if rect.identity:
        return left, right
    return (cv2.remap(left, *rect.maps_left, cv2.INTER_LINEAR),
            cv2.remap(right, *rect.maps_right, cv2.INTER_LINEAR))


def rectify_points(rect: Rectification, points_xy: np.ndarray) -> np.ndarray:
    """Raw left pixel coordinates -> rectified left pixel coordinates.

    Args:
        points_xy: (N, 2) float pixel coordinates on the raw left image.

    Returns:
        (N, 2) float64 coordinates on the rectified grid.
    """
    points = np.asarray(points_xy, dtype=np.float64).reshape(-1, 1, 2)
    if rect.identity or len(points) == 0:
        return points.reshape(-1, 2)
    calib = rect.calibration
    return cv2.undistortPoints(points, calib.k1, calib.d1, R=rect.R1, P=rect.P1).reshape(-1, 2)


def rectify_boxes(rect: Rectification, boxes_xyxy: np.ndarray) -> np.ndarray:
    """The boxes, on the rectified grid, that contain the raw boxes' edges.

    Args:
        boxes_xyxy: (N, 4) float ``x0, y0, x1, y1`` on the raw left image.

    Returns:
        (N, 4) float64 boxes on the rectified grid (clipped to it).
    """
    boxes = np.asarray(boxes_xyxy, dtype=np.float64).reshape(-1, 4)
    if rect.identity or len(boxes) == 0:
        return boxes.copy()
    t = np.linspace(0.0, 1.0, 9)
    x0, y0, x1, y1 = (boxes[:, i : i + 1] for i in range(4))
    xs = np.concatenate([x0 + (x1 - x0) * t, x0 + (x1 - x0) * t, np.repeat(x0, 9, 1), np.repeat(x1, 9, 1)], 1)
    ys = np.concatenate([np.repeat(y0, 9, 1), np.repeat(y1, 9, 1), y0 + (y1 - y0) * t, y0 + (y1 - y0) * t], 1)
    mapped = rectify_points(rect, np.stack([xs, ys], -1).reshape(-1, 2)).reshape(len(boxes), -1, 2)
    w, h = rect.image_size
    out = np.concatenate([mapped.min(1), mapped.max(1)], 1)
    return np.clip(out, 0.0, [w, h, w, h])


def rectify_mask_crops(rect: Rectification, crops: list[MaskCrop | None]) -> list[MaskCrop | None]:
    """Carry raw left mask crops onto the rectified grid (nearest neighbour).

    Only the region around each mask is remapped, so this costs little per detection.

    Args:
        crops: tight crops (``regions.crop_mask``) of masks on the raw left image; None = empty.

    Returns:
        The tight crops of the masks on the rectified grid (None where nothing remains).
    """
    if rect.identity:
        return list(crops)
    w, h = rect.image_size
    map_x, map_y = rect.mask_maps
    raw_boxes = [[c0 - 0.5, r0 - 0.5, c1 - 0.5, r1 - 0.5] for r0, r1, c0, c1 in
                 (crop.extent if crop is not None else (0, 1, 0, 1) for crop in crops)]
    out: list[MaskCrop | None] = []
    for crop, box in zip(crops, rectify_boxes(rect, raw_boxes)):
        if crop is None:
            out.append(None)
            continue
        r0, c0 = crop.row0, crop.col0
        x0, y0 = (max(0, int(np.floor(v)) - 2) for v in box[:2])
        x1, y1 = min(w, int(np.ceil(box[2])) + 2), min(h, int(np.ceil(box[3])) + 2)
        if x1 <= x0 or y1 <= y0:
            out.append(None)
            continue
        # The crop's own coordinates: shift the maps by its corner; outside it is background.
        region = cv2.remap(crop.mask.view(np.uint8), map_x[y0:y1, x0:x1] - np.float32(c0),
                           map_y[y0:y1, x0:x1] - np.float32(r0), cv2.INTER_NEAREST,
                           borderMode=cv2.BORDER_CONSTANT, borderValue=0)
        tight = crop_mask(region.view(bool))
        out.append(None if tight is None else MaskCrop(tight.row0 + y0, tight.col0 + x0, tight.mask))
    return out


def rectify_masks(rect: Rectification, masks: np.ndarray) -> np.ndarray:
    """Carry raw left masks onto the rectified grid (nearest neighbour).

    Args:
        masks: (N, H, W) bool masks on the raw left image.

    Returns:
        (N, H, W) bool masks on the rectified grid.
    """
    masks = np.asarray(masks, dtype=bool)
    if rect.identity or len(masks) == 0:
        return masks
    out = np.zeros_like(masks)
    for i, crop in enumerate(rectify_mask_crops(rect, [crop_mask(m) for m in masks])):
        if crop is not None:
            r0, r1, c0, c1 = crop.extent
            out[i, r0:r1, c0:c1] = crop.mask
    return out


def to_raw_frame(rect: Rectification, points_xyz: np.ndarray) -> np.ndarray:
    """Rectified left camera frame -> raw left camera frame (NaN rows stay NaN).

    Args:
        points_xyz: (..., 3) float points in metres.
    """
    points = np.asarray(points_xyz, dtype=np.float64)
    if rect.identity:
        return points
    return points @ rect.R1  # row vectors: (R1^T x)^T = x^T R1


def rectified_calibration(rect: Rectification) -> StereoCalibration:
    """The calibration of the rectified pair (``rectified: true``), as ``stereo rectify`` writes it."""
    if rect.identity:
        return rect.calibration
    g = rect.geometry
    return StereoCalibration(image_size=rect.image_size, K1=rect.P1[:, :3], D1=None, K2=rect.P2[:, :3], D2=None,
                             R=np.eye(3), T=[-g.baseline_m, 0.0, 0.0], rectified=True,
                             source=f"{rect.calibration.source} (rectified)")
