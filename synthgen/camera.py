"""The virtual camera and stereo rig: depth <-> pixel size, the ground plane's rows, disparity, 3D.

Pure functions of a frozen ``Rig`` (no file IO). Frame: the rectified left camera, x right,
y down, z forward, metres; pixel centres at integer coordinates, so pixel row ``r`` covers
``[r - 0.5, r + 0.5]``. The rig stands ``height_m`` above flat ground, its optical axis pitched
down by ``pitch_deg`` = theta. In the camera frame "down" is ``g = (0, cos theta, sin theta)``
and the ground is the plane ``g . P = height_m``; as the camera has no roll, the ground seen in
image row ``v`` lies at one depth for every column:

    Z_ground(v) = h / ((v - cy) cos(theta) / f + sin(theta)),   horizon v_h = cy - f tan(theta)

Objects are camera-facing "billboards" at one depth Z (what a pasted photo of a trunk is):
``f * size / Z`` pixels tall and wide, standing on the ground, i.e. the bottom edge of their
lowest pixel row lies on ``ground_row(Z)``. Both cameras share focal length and principal
point (doffs = 0), so disparity is ``d = f * B / Z`` and left pixel ``(x, y)`` shows what
right pixel ``(x - d, y)`` shows: the formulas are ``synthloc.stereo_geometry``'s, the ones
stereo measures with (``Rig.geometry``).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass

import numpy as np

from synthloc.stereo_geometry import StereoGeometry, rectified_calib_yaml


@dataclass(frozen=True)
class Rig:
    """A rectified stereo rig (or a single camera) over flat ground.

    Attributes:
        width, height: image size in pixels.
        focal_px: focal length f (square pixels).
        cx_px, cy_px: principal point of both cameras (pixels).
        baseline_m: distance B between the optical centres (right camera at +B along x).
        height_m: camera height above the ground.
        pitch_deg: downwards tilt of the optical axis.
    """

    width: int
    height: int
    focal_px: float
    cx_px: float
    cy_px: float
    baseline_m: float
    height_m: float
    pitch_deg: float

    @property
    def _pitch(self) -> tuple[float, float]:
        theta = math.radians(self.pitch_deg)
        return math.cos(theta), math.sin(theta)

    @property
    def horizon_row(self) -> float:
        """Image row (float) of the horizon: the ground lies below it."""
        return self.cy_px - self.focal_px * math.tan(math.radians(self.pitch_deg))

    def ground_row(self, depth_m: float) -> float:
        """Image row (float) where the ground at depth Z meets the image: ``cy + f * Y / Z``."""
        cos, sin = self._pitch
        y_m = (self.height_m - depth_m * sin) / cos
        return self.cy_px + self.focal_px * y_m / depth_m

    def ground_depth(self, row: np.ndarray | float) -> np.ndarray:
        """Depth Z (metres) of the ground seen in image row(s) ``row``; inf at and above the horizon."""
        cos, sin = self._pitch
        denominator = (np.asarray(row, dtype=np.float64) - self.cy_px) * cos / self.focal_px + sin
        with np.errstate(divide="ignore"):
            return np.where(denominator > 0, self.height_m / np.maximum(denominator, 1e-300), np.inf)

    @functools.cached_property
    def geometry(self) -> StereoGeometry:
        """The rig's camera model (``synthloc.stereo_geometry``: the formulas stereo measures with)."""
        return StereoGeometry(focal_px=self.focal_px, cx_px=self.cx_px, cy_px=self.cy_px, baseline_m=self.baseline_m)

    def disparity_px(self, depth_m: np.ndarray | float) -> np.ndarray:
        """Disparity ``f * B / Z`` in pixels (0 at infinite depth), float64."""
        return self.geometry.disparity_from_depth(depth_m)

    def backproject(self, x_px: float, y_px: float, depth_m: float) -> list[float]:
        """``[X, Y, Z]`` in metres of image point ``(x_px, y_px)`` at depth Z."""
        return self.geometry.backproject(x_px, y_px, float(depth_m)).tolist()

    def ground_height_m(self, point_xyz) -> float:
        """Height of a camera-frame point above the ground plane (0 on it, metres)."""
        cos, sin = self._pitch
        return self.height_m - (point_xyz[1] * cos + point_xyz[2] * sin)

    def background_disparity(self, far_depth_m: float, ground: bool = True) -> np.ndarray:
        """(height,) float32 disparity of each row of the background.

        The ground plane below the horizon (when ``ground``), a camera-facing plane at
        ``far_depth_m`` above it and wherever the ground lies farther: per row the nearer of
        the two, which is continuous where they meet.
        """
        far = self.disparity_px(far_depth_m)
        rows = np.arange(self.height, dtype=np.float64)
        if not ground:
            return np.full(self.height, far, np.float32)
        return np.maximum(self.disparity_px(self.ground_depth(rows)), far).astype(np.float32)

    def crop(self, x0: int, y0: int, width: int, height: int) -> Rig:
        """The same rig seen through a window of the image whose top-left is ``(x0, y0)``
        (negative: the window is larger than the image, a canvas around it)."""
        return dataclasses.replace(self, width=width, height=height, cx_px=self.cx_px - x0, cy_px=self.cy_px - y0)

    def calibration(self) -> dict:
        """calib.yaml's mapping of the rectified pair (docs/formats.md): D = 0, R = I, T = [-B, 0, 0]."""
        return rectified_calib_yaml((self.width, self.height), self.geometry)


def base_edge_row(rig: Rig, depth_m: float) -> tuple[int, float]:
    """The pixel row on which an object at about ``depth_m`` stands, and its exact depth.

    The object's lowest pixel row ``r`` is the one whose bottom edge ``r + 0.5`` is nearest to
    the ground row of ``depth_m`` (and below the horizon); the depth returned is the ground's
    depth at that edge, so that the object's base lies exactly on the ground plane.

    Returns:
        ``(r, Z)``: the row (may lie below the image) and the depth in metres.
    """
    row = int(math.floor(rig.ground_row(depth_m)))  # the edge r + 0.5 nearest to the ground row
    row = max(row, int(math.floor(rig.horizon_row)) + 1)  # an edge strictly below the horizon
    return row, float(rig.ground_depth(row + 0.5))
