"""The rectified stereo camera: disparity <-> depth <-> 3D points, and Q.

On a rectified pair, left pixel (x, y) with disparity d matches right pixel (x - d, y) and

    Z = f * B / (d + doffs),   X = (x - cx) * Z / f,   Y = (y - cy) * Z / f

with f the focal length in pixels, B the baseline in metres, (cx, cy) the left principal point
and doffs = cx_right - cx_left (0 after ``cv2.stereoRectify`` with ``CALIB_ZERO_DISPARITY``).
This is exactly what OpenCV's 4x4 matrix Q does in ``cv2.reprojectImageTo3D``; ``Q`` below is
built with OpenCV's formula, and ``from_projections`` reads the camera off stereoRectify's P1/P2
so that no focal length is ever guessed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class StereoGeometry:
    """A rectified pair's camera model (left camera frame: x right, y down, z forward).

    Attributes:
        focal_px: focal length f in pixels (square pixels on a rectified grid).
        cx_px, cy_px: left principal point in pixels.
        baseline_m: distance between the optical centres B, metres (> 0).
        doffs_px: cx_right - cx_left in pixels.
    """

    focal_px: float
    cx_px: float
    cy_px: float
    baseline_m: float
    doffs_px: float = 0.0

    def __post_init__(self) -> None:
        if not (np.isfinite(self.focal_px) and self.focal_px > 0):
            raise ValueError(f"focal length {self.focal_px} px: expected a positive number")
        if not (np.isfinite(self.baseline_m) and self.baseline_m > 0):
            raise ValueError(f"baseline {self.baseline_m} m: expected a positive number")

    @classmethod
    def from_projections(cls, P1: np.ndarray, P2: np.ndarray) -> StereoGeometry:
        """The geometry of ``cv2.stereoRectify``'s horizontal-rig outputs.

        Args:
            P1, P2: (3, 4) float projection matrices of the rectified left and right cameras;
                ``P2[0, 3] = -f * B`` (OpenCV's convention, right camera at +B along x).
        """
        P1, P2 = np.asarray(P1, dtype=np.float64), np.asarray(P2, dtype=np.float64)
        f = float(P1[0, 0])
        return cls(focal_px=f, cx_px=float(P1[0, 2]), cy_px=float(P1[1, 2]),
                   baseline_m=float(-P2[0, 3] / f), doffs_px=float(P2[0, 2] - P1[0, 2]))

    @property
    def fb(self) -> float:
        """f * B in pixel-metres: depth_m = fb / (disparity_px + doffs_px)."""
        return self.focal_px * self.baseline_m

    @property
    def Q(self) -> np.ndarray:
        """(4, 4) float64 disparity-to-depth matrix in OpenCV's form (``reprojectImageTo3D``)."""
        tx = -self.baseline_m
        return np.array([[1.0, 0.0, 0.0, -self.cx_px],
                         [0.0, 1.0, 0.0, -self.cy_px],
                         [0.0, 0.0, 0.0, self.focal_px],
                         [0.0, 0.0, -1.0 / tx, -self.doffs_px / tx]])

    def depth_from_disparity(self, disparity_px: np.ndarray) -> np.ndarray:
        """Depth Z in metres; NaN where the disparity is NaN or d + doffs <= 0 (no finite depth).

        Args:
            disparity_px: array of any shape, float, pixels.
        """
        d = np.asarray(disparity_px, dtype=np.float64) + self.doffs_px
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(d > 0, self.fb / d, np.nan)

    def disparity_from_depth(self, depth_m: np.ndarray | float) -> np.ndarray:
        """Disparity in pixels of points at depth Z (metres): f * B / Z - doffs."""
        return self.fb / np.asarray(depth_m, dtype=np.float64) - self.doffs_px

    def max_disparity_for(self, min_depth_m: float) -> float:
        """The largest disparity (px) a point at ``min_depth_m`` or farther can have."""
        if not min_depth_m > 0:
            raise ValueError(f"minimum depth {min_depth_m} m: expected a positive number")
        return float(self.disparity_from_depth(min_depth_m))

    def backproject(self, x_px: np.ndarray, y_px: np.ndarray, depth_m: np.ndarray) -> np.ndarray:
        """3D points of pixels at known depths.

        Args:
            x_px, y_px: pixel coordinates (pixel centres at integers), broadcastable arrays.
            depth_m: Z in metres, broadcastable with them.

        Returns:
            (..., 3) float64 array of X, Y, Z in metres.
        """
        z = np.asarray(depth_m, dtype=np.float64)
        x = (np.asarray(x_px, dtype=np.float64) - self.cx_px) * z / self.focal_px
        y = (np.asarray(y_px, dtype=np.float64) - self.cy_px) * z / self.focal_px
        x, y, z = np.broadcast_arrays(x, y, z)
        return np.stack([x, y, z], axis=-1)

    def depth_sigma(self, depth_m: np.ndarray | float, disparity_sigma_px: float) -> np.ndarray:
        """First-order depth uncertainty sigma_Z = Z^2 * sigma_d / (f * B), metres."""
        z = np.asarray(depth_m, dtype=np.float64)
        return z * z * float(disparity_sigma_px) / self.fb
