"""The ground plane: depth from where an object meets the ground, with no learning (pure numpy).

A camera at height h above flat ground sees the ground point of image pixel (u, v) on the ray
r = ((u - cx) / f, (v - cy) / f, 1) (``StereoGeometry.backproject`` at depth 1); with the plane
written as {P : n . P = h} (n the unit normal pointing from the camera down to the ground, in
the camera frame: x right, y down, z forward), the ray meets it at depth

    Z = h / (n . r)          (only where n . r > 0: below the horizon)

For a camera pitched down by theta with no roll n = (0, cos theta, sin theta), which is
synthgen's camera model (``synthgen.camera``): an object standing on the ground at depth Z has
the bottom edge of its lowest pixel row on the ground row of Z, so the bottom centre of its mask
gives its depth. The plane comes from the rig (height and pitch, e.g. synthgen's
``OUT/config.yaml``), or is fitted to a stereo pair's 3D points (``fit_ground_plane``: RANSAC on
the lower part of the image, a plane within ``max_tilt_deg`` of level).

Where it fails (and what the caller sees):
- the base is not in view: cut by the image bottom, or hidden behind a nearer object
  (``localize`` reports ``base_not_visible`` / ``base_occluded``); a base hidden by grass or
  undergrowth that is not detected looks higher than it is: the depth comes out too large;
- ground that is not the plane: slopes, steps, ditches, a plane fitted on one pair used where
  the vehicle has pitched or rolled since; the error grows with distance, as
  dZ / Z = Z * dv * cos(theta) / (f * h) for a base row off by dv pixels;
- objects that do not stand on the ground (hanging fruit, signs, birds), or near the horizon,
  where a pixel of the base row spans metres of depth.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from synthloc.stereo_geometry import StereoGeometry

from .config import GroundFitConfig


@dataclass(frozen=True)
class GroundPlane:
    """The ground {P : normal . P = height_m} in a camera frame (metres).

    Attributes:
        normal: unit vector from the camera towards the ground (y-down frame: about (0, 1, 0)).
        height_m: the camera centre's distance above the plane (> 0).
    """

    normal: tuple[float, float, float]
    height_m: float

    def __post_init__(self) -> None:
        n = np.asarray(self.normal, np.float64)
        if n.shape != (3,) or not np.all(np.isfinite(n)) or not np.linalg.norm(n) > 0:
            raise ValueError(f"ground normal {self.normal!r}: expected three finite numbers, not all 0")
        if not (math.isfinite(self.height_m) and self.height_m > 0):
            raise ValueError(f"ground height_m {self.height_m!r}: expected the camera's height above the ground "
                             "in metres (> 0)")
        n = n / np.linalg.norm(n)
        if n[1] <= 0:
            raise ValueError(f"ground normal {self.normal!r} points up (its y, the camera's down, is <= 0): expected "
                             "the normal from the camera towards the ground, e.g. [0, 1, 0]")
        object.__setattr__(self, "normal", tuple(float(v) for v in n))
        object.__setattr__(self, "height_m", float(self.height_m))

    @classmethod
    def from_height_pitch(cls, height_m: float, pitch_deg: float = 0.0) -> GroundPlane:
        """The ground of a camera ``height_m`` above it, pitched down by ``pitch_deg``, no roll."""
        theta = math.radians(pitch_deg)
        return cls((0.0, math.cos(theta), math.sin(theta)), height_m)

    @property
    def pitch_deg(self) -> float:
        """The camera's downward pitch relative to the plane (degrees)."""
        n = self.normal
        return math.degrees(math.atan2(n[2], math.hypot(n[0], n[1])))

    @property
    def roll_deg(self) -> float:
        """The camera's roll about its optical axis relative to the plane (degrees)."""
        return math.degrees(math.atan2(-self.normal[0], self.normal[1]))

    def rotated(self, rotation: np.ndarray) -> GroundPlane:
        """The same plane in a frame rotated by ``rotation`` (x_new = rotation @ x, same origin)."""
        return GroundPlane(tuple(np.asarray(rotation, np.float64) @ np.asarray(self.normal)), self.height_m)

    def heights_m(self, points_xyz: np.ndarray) -> np.ndarray:
        """Height of (..., 3) camera-frame points above the plane (0 on it, metres)."""
        return self.height_m - np.asarray(points_xyz, np.float64) @ np.asarray(self.normal)

    def to_dict(self) -> dict:
        """ground.yaml's mapping (``stereo.io.read_ground`` reads it back)."""
        return {"normal": [round(v, 8) for v in self.normal], "height_m": round(self.height_m, 6),
                "pitch_deg": round(self.pitch_deg, 4), "roll_deg": round(self.roll_deg, 4)}


def ray_depth(geometry: StereoGeometry, plane: GroundPlane, x_px: np.ndarray | float,
              y_px: np.ndarray | float) -> np.ndarray:
    """Depth Z (metres) at which the rays of pixels (x, y) meet the ground; NaN at and above the
    horizon (the ray never reaches the ground).

    Args:
        geometry: the camera (focal length, principal point) of the plane's frame.
        plane: the ground in that frame.
        x_px, y_px: pixel coordinates (centres at integers), broadcastable.
    """
    rays = geometry.backproject(x_px, y_px, 1.0)  # z = 1: the ray's depth is its parameter
    towards = rays @ np.asarray(plane.normal)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(towards > 1e-9, plane.height_m / towards, np.nan)


def ground_candidates(disparity_px: np.ndarray, geometry: StereoGeometry, config: GroundFitConfig = GroundFitConfig(),
                      confidence: np.ndarray | None = None, min_confidence: float = 0.3) -> np.ndarray:
    """3D points of the lower image part that may lie on the ground.

    Args:
        disparity_px: (H, W) float disparity, NaN = none.
        geometry: the rectified camera.
        confidence: optional (H, W) 0..1 confidence; pixels below ``min_confidence`` are left out.

    Returns:
        (N, 3) float64 points in metres (rectified left camera frame).
    """
    h, w = disparity_px.shape
    r0 = int(h * (1.0 - config.lower_fraction))
    step = max(1, int(np.sqrt((h - r0) * w / config.max_points)))
    ys, xs = np.mgrid[r0:h:step, 0:w:step]
    d = disparity_px[ys, xs].astype(np.float64)
    z = geometry.depth_from_disparity(d)
    with np.errstate(invalid="ignore"):
        keep = np.isfinite(z) & (z > 0) & (z <= config.max_depth_m)
        if confidence is not None:
            keep &= confidence[ys, xs] >= min_confidence
    return geometry.backproject(xs[keep], ys[keep], z[keep])


def fit_ground_plane(points_xyz: np.ndarray, config: GroundFitConfig = GroundFitConfig()) -> GroundPlane | None:
    """The dominant level plane under the camera (RANSAC, then least squares on its inliers).

    Hypotheses are planes through three random points whose normal lies within
    ``config.max_tilt_deg`` of the camera's down axis with the camera above them (walls and
    trunks are never the ground); the one with most inliers is refitted to them by SVD.

    Args:
        points_xyz: (N, 3) points in metres (``ground_candidates``).
        config: parameters.

    Returns:
        The plane, or None when no hypothesis gets ``min_inliers`` inliers and
        ``min_inlier_fraction`` of the points.
    """
    points = np.asarray(points_xyz, np.float64).reshape(-1, 3)
    n_points = len(points)
    if n_points < max(3, config.min_inliers):
        return None
    rng = np.random.default_rng(config.seed)
    triples = points[rng.integers(0, n_points, size=(config.iterations, 3))]
    normals = np.cross(triples[:, 1] - triples[:, 0], triples[:, 2] - triples[:, 0])
    lengths = np.linalg.norm(normals, axis=1)
    normals = normals / np.where(lengths > 0, lengths, 1.0)[:, None]
    normals *= np.where(normals[:, 1] < 0, -1.0, 1.0)[:, None]  # towards the ground: down in the image
    heights = np.einsum("ij,ij->i", normals, triples[:, 0])
    cos_tilt = math.cos(math.radians(config.max_tilt_deg))
    valid = (lengths > 1e-9) & (normals[:, 1] >= cos_tilt) & (heights > 0)
    if not valid.any():
        return None
    normals, heights = normals[valid], heights[valid]
    tolerance = config.inlier_m + config.inlier_rel * points[:, 2]
    residuals = np.abs(points @ normals.T - heights)  # (N, hypotheses)
    counts = np.count_nonzero(residuals <= tolerance[:, None], axis=0)
    best = int(np.argmax(counts))
    inliers = residuals[:, best] <= tolerance
    plane = _refit(points[inliers])
    if plane is None:
        return None
    inliers = np.abs(plane.heights_m(points)) <= tolerance  # the refined plane's own inliers
    if (np.count_nonzero(inliers) < config.min_inliers
            or np.count_nonzero(inliers) < config.min_inlier_fraction * n_points
            or plane.normal[1] < cos_tilt):
        return None
    return plane


def _refit(points: np.ndarray) -> GroundPlane | None:
    """Least-squares plane through points (smallest singular vector of the centred points)."""
    if len(points) < 3:
        return None
    centre = points.mean(axis=0)
    normal = np.linalg.svd(points - centre, full_matrices=False)[2][-1]
    if normal[1] < 0:
        normal = -normal
    height = float(normal @ centre)
    if not height > 0 or normal[1] <= 0:
        return None
    return GroundPlane(tuple(normal), height)
