"""Coloured point clouds as binary PLY (MeshLab, CloudCompare, Open3D read it)."""

from __future__ import annotations

import numpy as np

from synthloc.stereo_geometry import StereoGeometry


def encode_ply(points_xyz: np.ndarray, colors_bgr: np.ndarray) -> bytes:
    """A binary little-endian PLY of coloured points.

    Args:
        points_xyz: (N, 3) float points in metres (written as float32).
        colors_bgr: (N, 3) uint8 BGR colours (written as red, green, blue).

    Returns:
        The file's bytes.
    """
    points = np.asarray(points_xyz, np.float32).reshape(-1, 3)
    colors = np.asarray(colors_bgr, np.uint8).reshape(-1, 3)
    assert len(points) == len(colors), "one colour per point"
    vertex = np.empty(len(points), dtype=[("x", "<f4"), ("y", "<f4"), ("z", "<f4"),
                                          ("red", "u1"), ("green", "u1"), ("blue", "u1")])
    vertex["x"], vertex["y"], vertex["z"] = points.T
    vertex["red"], vertex["green"], vertex["blue"] = colors[:, 2], colors[:, 1], colors[:, 0]
    header = ("ply\nformat binary_little_endian 1.0\ncomment synthloc stereo point cloud (metres, "
              "x right, y down, z forward)\n"
              f"element vertex {len(points)}\nproperty float x\nproperty float y\nproperty float z\n"
              "property uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n")
    return header.encode("ascii") + vertex.tobytes()


def scene_points(disparity_px: np.ndarray, geometry: StereoGeometry, image_bgr: np.ndarray, *,
                 mask: np.ndarray | None = None, max_depth_m: float = np.inf) -> tuple[np.ndarray, np.ndarray]:
    """3D points and colours of every pixel with a disparity (``StereoGeometry.points_from_disparity``).

    Args:
        disparity_px: (H, W) float32 disparity, NaN = none.
        geometry: the rectified camera.
        image_bgr: (H, W, 3) uint8 rectified left image (the colours).
        mask: optional (H, W) bool, the pixels to keep (one object).
        max_depth_m: drop points farther than this.

    Returns:
        (N, 3) float32 points (rectified left frame, metres) and (N, 3) uint8 BGR colours.
    """
    xyz = geometry.points_from_disparity(disparity_px)
    keep = np.all(np.isfinite(xyz), axis=2) & (xyz[..., 2] > 0) & (xyz[..., 2] <= max_depth_m)
    if mask is not None:
        keep &= mask
    return xyz[keep], image_bgr[keep]
