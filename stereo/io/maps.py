"""Per-pixel files: disparity maps (PFM, scaled PNG, NPY/NPZ), evaluation masks and PLY point clouds."""

from __future__ import annotations

import os
import zipfile
from pathlib import Path

import cv2
import numpy as np

from synthloc.fileio import read_image, read_pfm, write_bytes_atomic, write_pfm

from ..ply import encode_ply


def read_disparity(path: str | os.PathLike, scale: float | None = None, what: str = "disparity") -> np.ndarray:
    """A disparity map in pixels, NaN where unknown.

    PFM (non-finite = unknown), 8/16-bit PNG or TIFF divided by ``scale`` (Middlebury 4/8/16,
    KITTI 256; 0 = unknown; palette PNGs are read as grey), NPY/NPZ (non-finite = unknown).

    Raises:
        FileNotFoundError, ValueError: unreadable file, a PNG without a scale, a colour image.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".pfm":
        data = read_pfm(path)
        if data.ndim != 2:
            raise ValueError(f"{what} {path} is a 3-channel PFM: expected a single-channel disparity map")
        return np.where(np.isfinite(data), data, np.nan).astype(np.float32)
    if suffix in (".npy", ".npz"):
        if not path.is_file():
            raise FileNotFoundError(f"{what} {path} does not exist")
        try:
            loaded = np.load(path, allow_pickle=False)
            data = loaded if suffix == ".npy" else loaded[loaded.files[0]]
        except (ValueError, OSError, IndexError, EOFError, zipfile.BadZipFile) as e:
            detail = " ".join(str(e).split()) or type(e).__name__
            raise ValueError(f"{what} {path} is not a readable NumPy {suffix} file ({detail})") from None
        if data.ndim != 2 or not np.issubdtype(data.dtype, np.number):
            raise ValueError(f"{what} {path} holds a {data.dtype} array of shape {data.shape}: expected (H, W) numbers")
        data = data.astype(np.float32)
        return np.where(np.isfinite(data), data, np.nan)
    if scale is None:
        raise ValueError(f"{what} {path}: an image file needs a scale (--gt-scale: Middlebury 4, 8 or 16, KITTI 256)")
    if not scale > 0:
        raise ValueError(f"{what} scale {scale}: expected a positive number")
    image = read_image(path, cv2.IMREAD_UNCHANGED)
    if image.ndim == 3:
        if not all(np.array_equal(image[..., 0], image[..., c]) for c in range(1, min(3, image.shape[2]))):
            raise ValueError(f"{what} {path} is a colour image: expected a grey disparity PNG")
        image = image[..., 0]
    data = image.astype(np.float32) / np.float32(scale)
    data[image == 0] = np.nan
    return data


def read_eval_mask(path: str | os.PathLike, shape: tuple[int, int]) -> np.ndarray:
    """An evaluation mask: 255 = evaluated (Middlebury's convention), or nonzero for a 0/1 mask.

    Raises:
        FileNotFoundError, ValueError: unreadable, or not of ``shape`` (H, W).
    """
    mask = read_image(path, cv2.IMREAD_GRAYSCALE)
    if mask.shape != tuple(shape):
        raise ValueError(f"mask {path} is {mask.shape[1]}x{mask.shape[0]}: expected the ground truth's "
                         f"{shape[1]}x{shape[0]}")
    return mask > 0 if mask.max() <= 1 else mask == 255


def write_disparity(path: str | os.PathLike, disparity_px: np.ndarray) -> None:
    """Write a disparity map as standard PFM (float32 pixels, NaN = no estimate)."""
    write_pfm(path, disparity_px)


def write_ply(path: str | os.PathLike, points_xyz: np.ndarray, colors_bgr: np.ndarray) -> None:
    """Write a coloured point cloud as binary PLY, atomically."""
    write_bytes_atomic(path, encode_ply(points_xyz, colors_bgr))
