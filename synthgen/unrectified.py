"""The unrectified pair of ``--stereo`` with ``camera.rectified: false``: a raw rig, exactly known.

The raw rig has the ``camera`` section's intrinsics K (both cameras), lens distortion
``distortion_left``/``distortion_right`` and the right camera rotated by ``rotation_deg``
(Rodrigues vector) at ``baseline_m`` to the right: ``x_right = R x_left + T`` with
``T = -R (B, 0, 0)``. Its rectification is OpenCV's, exactly as ``stereo`` computes it:
``cv2.stereoRectify(K, D1, K, D2, size, R, T, CALIB_ZERO_DISPARITY, alpha=0)``
(``synthloc.stereo_geometry.stereo_rectify``) gives R1, R2,
P1, P2 and a rectified grid of the image's size. The scene is rendered on that rectified grid
(focal length, principal point and baseline from P1/P2, camera height and pitch of the
*rectified* left camera), widened by a margin on every side into a canvas that every raw pixel
of both cameras sees; the raw images are the canvas views sampled at the rectified position of
each raw pixel (``cv2.undistortPoints`` with R1/P1, R2/P2, iterated to convergence).

So the files of such a run mean: ``images/`` and ``right/`` raw (distorted, unrectified);
``calib.yaml`` the raw calibration (``rectified: false``) plus a ``rectification`` block with
R1, R2, P1, P2 (what ``stereo`` recomputes from it with alpha 0); ``disparity/`` the left
ground truth on the rectified grid; annotations on the raw left image, with 3D fields in the
raw left camera's frame (``x_raw = R1^T x_rect``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from synthloc.stereo_geometry import StereoGeometry, calib_yaml, camera_matrix, on_image, stereo_rectify

from .camera import Rig
from .config import GenerateConfig, rig_from_config

_CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-10)  # undistortPoints to convergence
_CANVAS_MARGIN = 3  # canvas pixels beyond the farthest raw pixel (interpolation support)


@dataclass(frozen=True, eq=False)
class RawPair:
    """A raw rig, its rectification and the canvas the scene is rendered on.

    Attributes:
        calibration: calib.yaml's mapping: the raw calibration and its ``rectification`` block.
        canvas: the rectified left camera on the canvas grid (what recipes are sampled on).
        window: ``(x0, y0)``: top-left of the rectified image-sized grid inside the canvas.
        size: ``(width, height)`` of the raw images and of the rectified grid.
        r1: (3, 3) float64 rotation raw left camera -> rectified left camera.
        maps_left, maps_right: float32 ``(map_x, map_y)`` of shape (height, width): the canvas
            position each raw pixel shows (``cv2.remap`` maps).
        seen_left: (canvas height, canvas width) bool, the canvas pixels inside the raw left view.
    """

    calibration: dict
    canvas: Rig
    window: tuple[int, int]
    size: tuple[int, int]
    r1: np.ndarray
    maps_left: tuple[np.ndarray, np.ndarray]
    maps_right: tuple[np.ndarray, np.ndarray]
    seen_left: np.ndarray

    def to_raw(self, canvas_bgr: np.ndarray, right: bool = False) -> np.ndarray:
        """The raw view (height, width, 3) uint8 of a canvas view (bilinear)."""
        map_x, map_y = self.maps_right if right else self.maps_left
        return cv2.remap(canvas_bgr, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)

    def labels_to_raw(self, labels: np.ndarray) -> np.ndarray:
        """A (canvas) uint16 label image on the raw left grid (nearest neighbour)."""
        map_x, map_y = self.maps_left
        return cv2.remap(labels, map_x, map_y, cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT, borderValue=0)

    def rectified_window(self, canvas_array: np.ndarray) -> np.ndarray:
        """The rectified image-sized grid of a canvas array (e.g. the disparity)."""
        (x0, y0), (w, h) = self.window, self.size
        return canvas_array[y0:y0 + h, x0:x0 + w]

    def point_to_raw(self, point_xyz: list[float]) -> list[float]:
        """A rectified-left-frame point in the raw left camera frame (metres)."""
        return (self.r1.T @ np.asarray(point_xyz, np.float64)).tolist()


def _matrix(values) -> list[list[float]]:
    return [[float(v) for v in row] for row in np.asarray(values, np.float64)]


def raw_calibration(config: GenerateConfig) -> dict:
    """calib.yaml's raw part (docs/formats.md keys, ``rectified: false``) of the configured raw rig."""
    camera = config.camera
    rig = rig_from_config(camera, config.size)
    k = camera_matrix(rig.focal_px, rig.cx_px, rig.cy_px)
    rotation, _ = cv2.Rodrigues(np.radians(np.asarray(camera.rotation_deg, np.float64)))
    t = -rotation @ np.array([camera.baseline_m, 0.0, 0.0])
    return calib_yaml(config.size, k, camera.distortion_left, k, camera.distortion_right, rotation, t, False)


def _rectified_positions(k, d, r, p, size: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """Rectified-grid position (float64 x, y of shape (h, w)) of every raw pixel of a camera."""
    w, h = size
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float64)
    points = np.stack([xs.ravel(), ys.ravel()], axis=-1).reshape(-1, 1, 2)
    out = cv2.undistortPoints(points, k, d, None, r, p, _CRITERIA).reshape(h, w, 2)
    return out[:, :, 0], out[:, :, 1]


def raw_pair(config: GenerateConfig) -> RawPair:
    """The raw rig of a config (``camera.rectified: false``), its rectification and canvas.

    Costs a few seconds at 2 Mpixel (every raw pixel is undistorted to convergence); make it
    once per run.
    """
    calibration = raw_calibration(config)
    size = tuple(config.size)
    k1, d1 = np.array(calibration["K1"]), np.array(calibration["D1"])
    k2, d2 = np.array(calibration["K2"]), np.array(calibration["D2"])
    # The very call stereo.rectify makes on these values as calib.yaml gives them back.
    r1, r2, p1, p2, _ = stereo_rectify(k1, d1, k2, d2, size, np.array(calibration["R"]), np.array(calibration["T"]),
                                       alpha=0.0)
    calibration["rectification"] = {
        "note": "ground-truth disparity lies on this rectified grid: cv2.stereoRectify(K1, D1, K2, D2, "
                "image_size, R, T, flags=CALIB_ZERO_DISPARITY, alpha=0)",
        "alpha": 0.0, "R1": _matrix(r1), "R2": _matrix(r2), "P1": _matrix(p1), "P2": _matrix(p2)}
    left = _rectified_positions(k1, d1, r1, p1, size)
    right = _rectified_positions(k2, d2, r2, p2, size)
    w, h = size
    xs = np.concatenate([left[0].ravel(), right[0].ravel()])
    ys = np.concatenate([left[1].ravel(), right[1].ravel()])
    x0 = max(0, math.ceil(-xs.min())) + _CANVAS_MARGIN
    y0 = max(0, math.ceil(-ys.min())) + _CANVAS_MARGIN
    canvas_w = x0 + max(w, math.ceil(xs.max()) + 1) + _CANVAS_MARGIN
    canvas_h = y0 + max(h, math.ceil(ys.max()) + 1) + _CANVAS_MARGIN
    g = StereoGeometry.from_projections(p1, p2)
    rectified = Rig(w, h, g.focal_px, g.cx_px, g.cy_px, g.baseline_m, config.camera.height_m, config.camera.pitch_deg)
    canvas = rectified.crop(-x0, -y0, canvas_w, canvas_h)
    maps_left = ((left[0] + x0).astype(np.float32), (left[1] + y0).astype(np.float32))
    maps_right = ((right[0] + x0).astype(np.float32), (right[1] + y0).astype(np.float32))
    # Which canvas pixels the raw left image shows: project them into the raw camera.
    p_canvas = p1[:, :3].copy()
    p_canvas[0, 2] += x0
    p_canvas[1, 2] += y0
    raw_x, raw_y = cv2.initUndistortRectifyMap(k1, d1, r1, p_canvas, (canvas_w, canvas_h), cv2.CV_32FC1)
    seen = on_image(raw_x, raw_y, size)
    return RawPair(calibration, canvas, (x0, y0), size, r1, maps_left, maps_right, seen)
