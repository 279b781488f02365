"""The stereo-geometry contract of all three packages: camera model, Q, depth <-> disparity,
back-projection, sigma_Z, calib.yaml's layout, the rectification call and the pixel grid.

synthgen renders with it, stereo measures with it; neither keeps a formula of its own.

- Frames: a camera's frame is x right, y down, z forward, in metres; 3D results are in the
  rectified (or, for a raw rig, the raw) left camera's frame.
- Pixel grid: pixel centres lie at integer coordinates, so pixel (c, r) covers
  ``[c - 0.5, c + 0.5] x [r - 0.5, r + 0.5]`` (OpenCV's convention). Resizing an image by
  ``s`` maps ``x`` to ``(x + 0.5) * s - 0.5`` (what ``cv2.resize`` does): ``scale_camera_matrix``.
- Disparity: on a rectified pair, left pixel (x, y) with disparity d matches right pixel
  (x - d, y) and

      Z = f * B / (d + doffs),   X = (x - cx) * Z / f,   Y = (y - cy) * Z / f,
      sigma_Z = Z^2 * sigma_d / (f * B)

  with f the focal length in pixels, B the baseline in metres, (cx, cy) the left principal
  point and doffs = cx_right - cx_left (0 after ``cv2.stereoRectify`` with
  ``CALIB_ZERO_DISPARITY``). This is exactly what OpenCV's 4x4 matrix Q does in
  ``cv2.reprojectImageTo3D``; ``StereoGeometry.Q`` is built with OpenCV's formula, and
  ``from_projections`` reads the camera off stereoRectify's P1/P2 so that no focal length is
  ever guessed.
- calib.yaml (docs/formats.md): ``image_size`` [width, height], K1, D1, K2, D2, R, T with
  ``x_right = R @ x_left + T`` (T in metres, ``[-B, 0, 0]`` for a rectified rig) and
  ``rectified``; ``calib_yaml`` is the one writer of that mapping, ``CALIB_YAML_KEYS`` its keys
  (``stereo.calib`` reads and validates it, with the foreign formats).
- Rectification: ``stereo_rectify`` is the one ``cv2.stereoRectify`` call (horizontal rig,
  ``CALIB_ZERO_DISPARITY``): what ``stereo`` computes and what synthgen's raw rigs are
  rendered through.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

CALIB_YAML_KEYS = ("image_size", "K1", "D1", "K2", "D2", "R", "T", "rectified")
# Written next to the calibration by `stereo calibrate` (fit figures) and by `synthgen generate
# --stereo` for a raw rig (the rectified grid its ground truth lies on); informational to readers.
CALIB_YAML_EXTRA_KEYS = ("rms_reprojection_error_px", "pairs_used", "board", "square_m", "rectification")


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

    def depth_from_disparity_clamped(self, disparity_px: np.ndarray | float) -> np.ndarray:
        """Depth Z in metres with d + doffs clamped at 1e-9 px: never NaN for a finite disparity, a
        disparity at or below -doffs gives a depth beyond any range (a fitted surface's value).

        Args:
            disparity_px: float array of any shape (or a number), pixels.
        """
        return self.fb / np.maximum(np.asarray(disparity_px, dtype=np.float64) + self.doffs_px, 1e-9)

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

    def points_from_disparity(self, disparity_px: np.ndarray) -> np.ndarray:
        """3D point of every pixel of a disparity map (``cv2.reprojectImageTo3D`` with Q).

        Args:
            disparity_px: (H, W) float disparity in pixels, NaN = none.

        Returns:
            (H, W, 3) float32 X, Y, Z in metres (non-finite where there is no depth).
        """
        return cv2.reprojectImageTo3D(np.asarray(disparity_px, np.float32), self.Q.astype(np.float32))


# ------------------------------------------------------------------------------ pixel grid
def camera_matrix(focal_px: float, cx_px: float, cy_px: float) -> list[list[float]]:
    """``[[f, 0, cx], [0, f, cy], [0, 0, 1]]`` as a fresh nested list (square pixels, no skew)."""
    return [[float(focal_px), 0.0, float(cx_px)], [0.0, float(focal_px), float(cy_px)], [0.0, 0.0, 1.0]]


def on_image(x_px: np.ndarray, y_px: np.ndarray, image_size: tuple[int, int]) -> np.ndarray:
    """Which points fall on a pixel of a (width, height) image: ``-0.5 <= x < w - 0.5`` (and y).

    Args:
        x_px, y_px: float arrays of one shape, pixel coordinates (e.g. a remap's maps).

    Returns:
        bool array of that shape.
    """
    w, h = image_size
    return (x_px >= -0.5) & (x_px < w - 0.5) & (y_px >= -0.5) & (y_px < h - 0.5)


def scale_camera_matrix(k: np.ndarray, sx: float, sy: float) -> np.ndarray:
    """A camera matrix for the image resized by ``(sx, sy)``, about pixel centres.

    ``x' = (x + 0.5) * s - 0.5`` (``cv2.resize``): f and the skew scale, the principal point
    moves with the pixel centres.

    Args:
        k: (3, 3) float camera matrix.
    """
    scale = np.array([[sx, sx, sx], [1.0, sy, sy], [1.0, 1.0, 1.0]])
    shift = np.array([[0.0, 0.0, 0.5 * sx - 0.5], [0.0, 0.0, 0.5 * sy - 0.5], [0.0, 0.0, 0.0]])
    return np.asarray(k, np.float64) * scale + shift


# ------------------------------------------------------------------------------ calib.yaml
def _matrix(values: Any) -> list[list[float]]:
    return [[float(v) for v in row] for row in values]


def calib_yaml(image_size: Sequence[int], K1: Any, D1: Sequence[float], K2: Any, D2: Sequence[float], R: Any,
               T: Sequence[float], rectified: bool) -> dict[str, Any]:
    """calib.yaml's mapping (docs/formats.md layout and key order), plain lists of floats ready for YAML.

    Args:
        image_size: (width, height) in pixels the calibration belongs to.
        K1, K2: 3x3 camera matrices; D1, D2: OpenCV distortion vectors.
        R, T: ``x_right = R @ x_left + T``, T in metres.
        rectified: the pair is already rectified (D = 0, R = I, T = [-B, 0, 0]).
    """
    return {"image_size": [int(v) for v in image_size], "K1": _matrix(K1), "D1": [float(v) for v in D1],
            "K2": _matrix(K2), "D2": [float(v) for v in D2], "R": _matrix(R), "T": [float(v) for v in T],
            "rectified": bool(rectified)}


def rectified_calib_yaml(image_size: Sequence[int], geometry: StereoGeometry) -> dict[str, Any]:
    """calib.yaml's mapping of an ideal rectified pair: D = 0, R = I, T = [-B, 0, 0], K2's cx
    shifted by doffs."""
    g = geometry
    return calib_yaml(image_size, camera_matrix(g.focal_px, g.cx_px, g.cy_px), [0.0] * 5,
                      camera_matrix(g.focal_px, g.cx_px + g.doffs_px, g.cy_px), [0.0] * 5, np.eye(3),
                      [-g.baseline_m, 0.0, 0.0], True)


# --------------------------------------------------------------------------- rectification
def stereo_rectify(k1: np.ndarray, d1: np.ndarray, k2: np.ndarray, d2: np.ndarray, image_size: tuple[int, int],
                   r: np.ndarray, t: np.ndarray, alpha: float) -> tuple[np.ndarray, ...]:
    """The rectification of a horizontal raw rig: ``cv2.stereoRectify`` with ``CALIB_ZERO_DISPARITY``.

    Args:
        k1, d1, k2, d2: camera matrices and distortion of the left and right cameras.
        image_size: (width, height); the rectified grid has the same size.
        r, t: ``x_right = r @ x_left + t`` (t in metres).
        alpha: free scaling, 0 (only valid pixels) .. 1 (every source pixel kept), -1 OpenCV's default.

    Returns:
        ``(R1, R2, P1, P2, Q)``: rotations raw -> rectified, (3, 4) projections, (4, 4) Q.
    """
    R1, R2, P1, P2, Q, _, _ = cv2.stereoRectify(k1, d1, k2, d2, image_size, r, np.asarray(t).reshape(3, 1),
                                                flags=cv2.CALIB_ZERO_DISPARITY, alpha=float(alpha))
    return R1, R2, P1, P2, Q
