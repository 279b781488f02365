"""Stereo calibration from chessboard image pairs (OpenCV), on arrays.

Corners: ``cv2.findChessboardCorners`` on the grey image, refined to sub-pixel accuracy with
``cv2.cornerSubPix``. Calibration: each camera alone (``cv2.calibrateCamera``), then both
together (``cv2.stereoCalibrate`` starting from those intrinsics), whose RMS reprojection error
in pixels is what a user checks (well under 1 px for a good calibration).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from .calib import StereoCalibration

_CRITERIA = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 100, 1e-6)


def board_points(board: tuple[int, int], square_m: float) -> np.ndarray:
    """The chessboard's inner corners in its own plane (z = 0), row by row.

    Args:
        board: (columns, rows) of inner corners, e.g. (9, 6).
        square_m: side of one square in metres.

    Returns:
        (columns * rows, 3) float32 points in metres.
    """
    cols, rows = board
    grid = np.mgrid[0:cols, 0:rows].T.reshape(-1, 2).astype(np.float32)
    return np.concatenate([grid * np.float32(square_m), np.zeros((len(grid), 1), np.float32)], axis=1)


def find_corners(image: np.ndarray, board: tuple[int, int]) -> np.ndarray | None:
    """The inner corners of a chessboard, sub-pixel accurate, or None when it is not found.

    Args:
        image: (H, W, 3) BGR or (H, W) grey uint8 image.
        board: (columns, rows) of inner corners.

    Returns:
        (columns * rows, 1, 2) float32 pixel coordinates in OpenCV's corner order.
    """
    grey = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY) if image.ndim == 3 else image
    flags = cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE | cv2.CALIB_CB_FAST_CHECK
    found, corners = cv2.findChessboardCorners(grey, tuple(board), flags=flags)
    if not found:
        return None
    # Search window about a third of a square, at least 3 px, at most 11 px.
    spacing = float(np.median(np.linalg.norm(np.diff(corners.reshape(-1, 2), axis=0), axis=1)))
    half = int(np.clip(spacing / 3.0, 3, 11))
    return cv2.cornerSubPix(grey, corners, (half, half), (-1, -1), _CRITERIA)


@dataclass(frozen=True, eq=False)
class StereoCalibrationResult:
    """A calibration and how well it fits.

    Attributes:
        calibration: the rig (``rectified: false``).
        rms_px: stereoCalibrate's RMS reprojection error over both views, pixels.
        rms_left_px, rms_right_px: the single-camera RMS errors, pixels.
        pairs_used: number of image pairs.
    """

    calibration: StereoCalibration
    rms_px: float
    rms_left_px: float
    rms_right_px: float
    pairs_used: int


def calibrate_stereo(object_points: np.ndarray, corners_left: list[np.ndarray], corners_right: list[np.ndarray],
                     image_size: tuple[int, int], source: str = "stereo calibrate") -> StereoCalibrationResult:
    """Calibrate a stereo rig from chessboard corners seen in both views.

    Args:
        object_points: (M, 3) float32 board corners (``board_points``).
        corners_left, corners_right: per pair, (M, 1, 2) float32 corners (``find_corners``).
        image_size: (width, height) of the images.
        source: names the result in messages.

    Raises:
        ValueError: fewer than 3 pairs, or OpenCV's result is not a valid calibration.
    """
    if len(corners_left) < 3 or len(corners_left) != len(corners_right):
        raise ValueError(f"{len(corners_left)} usable chessboard pairs: expected at least 3 (better 10-20 "
                         "views at different angles and distances)")
    objects = [np.asarray(object_points, np.float32)] * len(corners_left)
    rms_left, k1, d1, _, _ = cv2.calibrateCamera(objects, corners_left, image_size, None, None)
    rms_right, k2, d2, _, _ = cv2.calibrateCamera(objects, corners_right, image_size, None, None)
    rms, k1, d1, k2, d2, r, t, _, _ = cv2.stereoCalibrate(
        objects, corners_left, corners_right, k1, d1, k2, d2, image_size,
        flags=cv2.CALIB_USE_INTRINSIC_GUESS, criteria=_CRITERIA)
    calibration = StereoCalibration(image_size=image_size, K1=k1, D1=d1.reshape(-1), K2=k2, D2=d2.reshape(-1),
                                    R=r, T=t.reshape(-1), rectified=False, source=source)
    return StereoCalibrationResult(calibration, float(rms), float(rms_left), float(rms_right), len(corners_left))
