"""Stereo calibrations: one validated, frozen ``StereoCalibration`` from any supported source.

Conventions (docs/formats.md, calib.yaml): ``image_size`` is (width, height) in pixels; K1/K2 are 3x3
OpenCV camera matrices (0-based principal point), D1/D2 OpenCV distortion vectors
(k1, k2, p1, p2[, k3, ...]); ``x_right = R @ x_left + T`` with T in metres, so a horizontal rig
has ``T ~ [-B, 0, 0]``. ``rectified: true`` means D1 = D2 = 0, R = I, T = [-B, 0, 0] and K2 equal
to K1 except for cx.

The parsers here turn already-read data (a mapping, or the text of a KITTI / Middlebury file)
into a calibration; ``stereo.io.read_calibration`` finds the format of a file and reads it.
MATLAB's stereoParameters use the transposed (row-vector) convention: ``IntrinsicMatrix`` is
K^T with a 1-based principal point, ``RotationOfCamera2`` is R^T and ``ImageSize`` is
[rows, cols]; ``from_mapping`` converts all of that.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from synthloc.stereo_geometry import (CALIB_YAML_EXTRA_KEYS, CALIB_YAML_KEYS, StereoGeometry, calib_yaml,
                                      scale_camera_matrix)

MAX_BASELINE_M = 10.0  # larger "baselines" are a units mistake (millimetres) in practice
_DISTORTION_LENGTHS = (4, 5, 8, 12, 14)  # what OpenCV accepts


def _tuple2d(a: np.ndarray) -> tuple[tuple[float, ...], ...]:
    return tuple(tuple(float(v) for v in row) for row in a)


@dataclass(frozen=True)
class StereoCalibration:
    """A stereo rig's calibration, validated on construction (hashable, so it can key caches).

    Attributes:
        image_size: (width, height) in pixels of the images the calibration belongs to.
        K1, K2: 3x3 camera matrices of the left and right cameras (nested tuples).
        D1, D2: distortion coefficients (OpenCV order; 4, 5, 8, 12 or 14 values).
        R: 3x3 rotation, T: translation in metres, with ``x_right = R @ x_left + T``.
        rectified: the images are already rectified (no remapping happens).
        source: where the calibration came from, for messages (not compared).

    Raises:
        ValueError: wrong shapes, non-positive focal length or baseline, a principal point
            outside the image, a non-rotation R, or a "rectified" calibration that is not.
    """

    image_size: tuple[int, int]
    K1: tuple[tuple[float, ...], ...]
    D1: tuple[float, ...]
    K2: tuple[tuple[float, ...], ...]
    D2: tuple[float, ...]
    R: tuple[tuple[float, ...], ...]
    T: tuple[float, ...]
    rectified: bool = False
    source: str = field(default="calibration", compare=False)

    def __post_init__(self) -> None:
        where = self.source
        set_ = object.__setattr__
        set_(self, "image_size", _image_size(self.image_size, where))
        for name in ("K1", "K2"):
            set_(self, name, _tuple2d(_camera_matrix(getattr(self, name), f"{where}: {name}", self.image_size)))
        for name in ("D1", "D2"):
            set_(self, name, tuple(float(v) for v in _distortion(getattr(self, name), f"{where}: {name}")))
        set_(self, "R", _tuple2d(_rotation(self.R, f"{where}: R")))
        t = _array(self.T, (3,), f"{where}: T", "a 3-vector [tx, ty, tz] in metres")
        baseline = float(np.linalg.norm(t))
        if not baseline > 0:
            raise ValueError(f"{where}: T {t.tolist()} gives baseline 0: expected a positive baseline in metres")
        if baseline > MAX_BASELINE_M:
            raise ValueError(
                f"{where}: baseline {baseline:g} m is implausibly large: T must be in metres "
                f"(a file in millimetres? convert it, or for MATLAB exports add WorldUnits: millimeters)")
        set_(self, "T", tuple(float(v) for v in t))
        set_(self, "rectified", bool(self.rectified))
        if self.rectified:
            self._check_rectified()

    def _check_rectified(self) -> None:
        where = self.source
        if any(abs(v) > 1e-9 for v in self.D1 + self.D2):
            raise ValueError(f"{where}: rectified: true needs D1 = D2 = 0, got D1 {list(self.D1)}, D2 {list(self.D2)}")
        if not np.allclose(self.r, np.eye(3), atol=1e-6):
            raise ValueError(f"{where}: rectified: true needs R = identity, got {self.r.tolist()}")
        tx, ty, tz = self.T
        if tx >= 0 or abs(ty) > 1e-4 * abs(tx) + 1e-9 or abs(tz) > 1e-4 * abs(tx) + 1e-9:
            raise ValueError(
                f"{where}: rectified: true needs T = [-B, 0, 0] with B > 0 (right camera to the right "
                f"of the left one; are left and right swapped?), got T {list(self.T)}")
        k1, k2 = self.k1, self.k2
        # fx = fy up to the rounding of a resized image's size (a pixel in a few hundred).
        if not (math.isclose(k1[0, 0], k1[1, 1], rel_tol=3e-3) and math.isclose(k1[0, 0], k2[0, 0], rel_tol=1e-4)
                and math.isclose(k2[0, 0], k2[1, 1], rel_tol=3e-3) and abs(k1[1, 2] - k2[1, 2]) < 1e-3
                and abs(k1[0, 1]) < 1e-9 and abs(k2[0, 1]) < 1e-9):
            raise ValueError(
                f"{where}: rectified: true needs K1 and K2 with one focal length (fx = fy, equal in both), "
                f"no skew and the same cy (only cx may differ), got K1 {k1.tolist()}, K2 {k2.tolist()}")

    # -------------------------------------------------------------------------------- arrays
    @property
    def k1(self) -> np.ndarray:
        """(3, 3) float64 left camera matrix."""
        return np.array(self.K1)

    @property
    def k2(self) -> np.ndarray:
        """(3, 3) float64 right camera matrix."""
        return np.array(self.K2)

    @property
    def d1(self) -> np.ndarray:
        """(n,) float64 left distortion coefficients."""
        return np.array(self.D1)

    @property
    def d2(self) -> np.ndarray:
        """(n,) float64 right distortion coefficients."""
        return np.array(self.D2)

    @property
    def r(self) -> np.ndarray:
        """(3, 3) float64 rotation left -> right."""
        return np.array(self.R)

    @property
    def t_m(self) -> np.ndarray:
        """(3,) float64 translation left -> right in metres."""
        return np.array(self.T)

    @property
    def baseline_m(self) -> float:
        """Distance between the two optical centres in metres."""
        return float(np.linalg.norm(self.T))

    def rectified_geometry(self) -> StereoGeometry:
        """The camera model of an already rectified pair (``rectified: true`` only)."""
        assert self.rectified, "only a rectified calibration has a geometry without stereoRectify"
        k1, k2 = self.k1, self.k2
        return StereoGeometry(focal_px=float(k1[0, 0]), cx_px=float(k1[0, 2]), cy_px=float(k1[1, 2]),
                              baseline_m=-self.T[0], doffs_px=float(k2[0, 2] - k1[0, 2]))

    # ------------------------------------------------------------------------------- scaling
    def for_image_size(self, image_size: tuple[int, int], what: str = "the image") -> StereoCalibration:
        """This calibration for images of ``image_size``, rescaled when they are a uniform resize.

        Intrinsics scale about pixel centres (``x' = (x + 0.5) * s - 0.5``, what ``cv2.resize``
        does); a one-pixel rounding difference between width and height scale is accepted.

        Args:
            image_size: (width, height) of the images to be processed.
            what: names the image in the error message, e.g. ``"left image a.png"``.

        Raises:
            ValueError: the size is not a uniform rescale of the calibrated size.
        """
        w, h = (int(v) for v in image_size)
        cw, ch = self.image_size
        if (w, h) == (cw, ch):
            return self
        sx, sy = w / cw, h / ch
        if abs(w - cw * sy) > 1.0 or abs(h - ch * sx) > 1.0:
            raise ValueError(
                f"{what} is {w}x{h} but calibration {self.source} is for {cw}x{ch}: expected "
                f"{cw}x{ch} or a uniform resize of it (same aspect ratio)")
        k1, k2 = scale_camera_matrix(self.k1, sx, sy), scale_camera_matrix(self.k2, sx, sy)
        return StereoCalibration(image_size=(w, h), K1=k1, D1=self.D1, K2=k2, D2=self.D2, R=self.R,
                                 T=self.T, rectified=self.rectified,
                                 source=f"{self.source} (scaled to {w}x{h})")

    def to_dict(self) -> dict[str, Any]:
        """Plain data in calib.yaml's layout."""
        return calib_yaml(self.image_size, self.K1, self.D1, self.K2, self.D2, self.R, self.T, self.rectified)


# --------------------------------------------------------------------------------- validation
def _array(value: Any, shape: tuple[int, ...], where: str, expected: str) -> np.ndarray:
    try:
        a = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ValueError(f"{where}: {str(value)[:80]!r} is not numeric: expected {expected}") from None
    if a.size == int(np.prod(shape)) and a.shape != shape and a.ndim <= 2 and shape == (3,):
        a = a.reshape(shape)  # a 3x1 / 1x3 matrix where a vector is meant
    if a.shape != shape:
        raise ValueError(f"{where}: shape {a.shape}: expected {expected}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{where}: non-finite values in {a.tolist()}: expected {expected}")
    return a


def _image_size(value: Any, where: str) -> tuple[int, int]:
    try:
        w, h = (float(v) for v in value)
    except (TypeError, ValueError):
        raise ValueError(f"{where}: image_size {value!r}: expected [width, height] in pixels") from None
    if not (w > 0 and h > 0 and w == int(w) and h == int(h)):
        raise ValueError(f"{where}: image_size {value!r}: expected two positive integers [width, height]")
    return int(w), int(h)


def _camera_matrix(value: Any, where: str, image_size: tuple[int, int]) -> np.ndarray:
    k = _array(value, (3, 3), where, "a 3x3 camera matrix [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]")
    if not (np.allclose(k[2], [0, 0, 1], atol=1e-9) and abs(k[1, 0]) < 1e-9):
        raise ValueError(f"{where}: {k.tolist()} is not a camera matrix [[fx, s, cx], [0, fy, cy], [0, 0, 1]]")
    if not (k[0, 0] > 0 and k[1, 1] > 0):
        raise ValueError(f"{where}: focal lengths fx {k[0, 0]:g}, fy {k[1, 1]:g}: expected positive pixels")
    w, h = image_size
    if not (-0.5 <= k[0, 2] <= w - 0.5 and -0.5 <= k[1, 2] <= h - 0.5):
        raise ValueError(
            f"{where}: principal point ({k[0, 2]:g}, {k[1, 2]:g}) lies outside the {w}x{h} image "
            "(is image_size [width, height]? is the matrix transposed?)")
    return k


def _distortion(value: Any, where: str) -> np.ndarray:
    if value is None:
        return np.zeros(5)
    try:
        d = np.asarray(value, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise ValueError(f"{where}: {str(value)[:80]!r} is not numeric: expected k1, k2, p1, p2[, k3]") from None
    if d.size == 0:
        return np.zeros(5)
    if d.size not in _DISTORTION_LENGTHS or not np.all(np.isfinite(d)):
        raise ValueError(f"{where}: {d.tolist()}: expected 4, 5, 8, 12 or 14 finite distortion coefficients "
                         "(k1, k2, p1, p2[, k3, ...])")
    return d


def _rotation(value: Any, where: str) -> np.ndarray:
    r = _array(value, (3, 3), where, "a 3x3 rotation matrix")
    if not np.allclose(r.T @ r, np.eye(3), atol=2e-3) or np.linalg.det(r) < 0:
        raise ValueError(f"{where}: {r.tolist()} is not a rotation matrix (orthonormal, determinant +1)")
    return r


# -------------------------------------------------------------------------------- parsers
_ALIASES = {
    "K1": ("K1", "M1", "cameraMatrix1", "camera_matrix1", "camera_matrix_1", "camera_matrix_left"),
    "K2": ("K2", "M2", "cameraMatrix2", "camera_matrix2", "camera_matrix_2", "camera_matrix_right"),
    "D1": ("D1", "distCoeffs1", "dist_coeffs1", "dist_coeffs_1", "distortion_left"),
    "D2": ("D2", "distCoeffs2", "dist_coeffs2", "dist_coeffs_2", "distortion_right"),
    "R": ("R", "RotationOfCamera2"),
    "T": ("T", "TranslationOfCamera2"),
}
_UNITS_M = {"m": 1.0, "meter": 1.0, "meters": 1.0, "metre": 1.0, "metres": 1.0,
            "cm": 0.01, "centimeter": 0.01, "centimeters": 0.01, "centimetre": 0.01, "centimetres": 0.01,
            "mm": 0.001, "millimeter": 0.001, "millimeters": 0.001, "millimetre": 0.001, "millimetres": 0.001}


def _lookup(data: Mapping[str, Any], names: tuple[str, ...]) -> Any:
    for name in names:
        if name in data:
            return data[name]
    return None


def _require(data: Mapping[str, Any], key: str, where: str) -> Any:
    value = _lookup(data, _ALIASES[key])
    if value is None:
        raise ValueError(f"{where}: missing {key} (accepted names: {', '.join(_ALIASES[key])})")
    return value


def _is_transposed_camera_matrix(value: Any) -> bool:
    try:
        k = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        return False
    return k.shape == (3, 3) and abs(k[0, 2]) < 1e-12 and abs(k[1, 2]) < 1e-12 and (k[2, 0] != 0 or k[2, 1] != 0)


def _is_matlab(data: Mapping[str, Any]) -> bool:
    if str(data.get("convention", "")).lower() == "matlab":
        return True
    if any(k in data for k in ("CameraParameters1", "RotationOfCamera2", "TranslationOfCamera2")):
        return True
    return _is_transposed_camera_matrix(_lookup(data, _ALIASES["K1"]))


def _image_size_from(data: Mapping[str, Any], where: str, rows_cols: bool = False) -> tuple[int, int]:
    for key in ("image_size", "imageSize", "ImageSize"):
        if key in data:
            size = data[key]
            try:
                a, b = (v for v in np.asarray(size).reshape(-1).tolist())
            except (TypeError, ValueError):
                raise ValueError(f"{where}: {key} {size!r}: expected [width, height]") from None
            return (b, a) if rows_cols else (a, b)
    for wk, hk in (("image_width", "image_height"), ("width", "height")):
        if wk in data and hk in data:
            return data[wk], data[hk]
    raise ValueError(f"{where}: missing image_size (the [width, height] in pixels the calibration belongs to)")


def from_mapping(data: Any, source: str = "calibration", *, plain: bool = False) -> StereoCalibration:
    """A calibration from parsed YAML/JSON/FileStorage data: calib.yaml, OpenCV names, MATLAB.

    Accepted keys: calib.yaml's (``CALIB_YAML_KEYS``) or OpenCV's (``M1``/``cameraMatrix1``,
    ``distCoeffs1``, ...). MATLAB stereoParameters are recognised by
    ``CameraParameters1``/``RotationOfCamera2`` or by a transposed camera matrix
    (``convention: matlab`` forces it): K = IntrinsicMatrix^T with the principal point made
    0-based, R = RotationOfCamera2^T, image_size read as [rows, cols], T converted from
    ``WorldUnits`` (default metres).

    Args:
        data: the parsed mapping.
        source: names the calibration in messages (the file).
        plain: the data is a plain YAML/JSON file (not OpenCV FileStorage). When it is written
            with calib.yaml's own names (``K1``/``K2``), any other key is an error, so that a typo
            such as ``rectifed: true`` cannot silently mean "not rectified". Foreign layouts
            (OpenCV names, MATLAB exports) carry many keys of their own and are read leniently.

    Raises:
        ValueError: a missing key (the message lists its accepted names), an unknown key of a
            plain calib.yaml (the accepted ones are listed) or an invalid value.
    """
    if not isinstance(data, Mapping):
        raise ValueError(f"{source}: expected a mapping of calibration keys (image_size, K1, D1, ...)")
    if _is_matlab(data):
        return _from_matlab(data, source)
    if plain and ("K1" in data or "K2" in data):
        unknown = [str(key) for key in data if key not in CALIB_YAML_KEYS + CALIB_YAML_EXTRA_KEYS]
        if unknown:
            raise ValueError(f"{source}: unknown key{'s' if len(unknown) > 1 else ''} {', '.join(map(repr, unknown))}: "
                             f"calib.yaml accepts {', '.join(CALIB_YAML_KEYS)} (and {', '.join(CALIB_YAML_EXTRA_KEYS)}, "
                             "which stereo calibrate and synthgen write alongside)")
    return StereoCalibration(
        image_size=_image_size_from(data, source), K1=_require(data, "K1", source),
        D1=_lookup(data, _ALIASES["D1"]), K2=_require(data, "K2", source), D2=_lookup(data, _ALIASES["D2"]),
        R=_require(data, "R", source), T=_require(data, "T", source),
        rectified=_flag(data.get("rectified", False), source), source=source)


def _flag(value: Any, where: str) -> bool:
    if not isinstance(value, bool):
        raise ValueError(f"{where}: rectified {value!r}: expected true or false")
    return value


def _matlab_camera(data: Mapping[str, Any], index: int, where: str):
    """(K, D, image_size) of MATLAB camera ``index`` (1 or 2), OpenCV conventions."""
    nested = data.get(f"CameraParameters{index}")
    if isinstance(nested, Mapping):
        if "IntrinsicMatrix" in nested:
            k = np.asarray(nested["IntrinsicMatrix"], dtype=np.float64).T
        elif "K" in nested:  # newer MATLAB: already column-vector layout, still 1-based
            k = np.asarray(nested["K"], dtype=np.float64)
        else:
            raise ValueError(f"{where}: CameraParameters{index} needs IntrinsicMatrix or K")
        radial = list(np.asarray(nested.get("RadialDistortion", [0, 0]), dtype=np.float64).reshape(-1))
        tangential = list(np.asarray(nested.get("TangentialDistortion", [0, 0]), dtype=np.float64).reshape(-1))
        radial += [0.0] * (3 - len(radial))
        d = [radial[0], radial[1], *tangential[:2], radial[2]]
        size = _image_size_from(nested, f"{where}: CameraParameters{index}", rows_cols=True) \
            if any(key in nested for key in ("ImageSize", "image_size", "imageSize")) else None
    else:
        key = f"K{index}"
        k = np.asarray(_require(data, key, where), dtype=np.float64)
        if k.shape == (3, 3) and _is_transposed_camera_matrix(k):
            k = k.T
        d = _lookup(data, _ALIASES[f"D{index}"])
        size = None
    if k.shape != (3, 3):
        raise ValueError(f"{where}: camera {index} matrix of shape {k.shape}: expected 3x3")
    k = k.copy()
    k[0, 2] -= 1.0  # MATLAB pixel centres start at (1, 1)
    k[1, 2] -= 1.0
    return k, d, size


def _from_matlab(data: Mapping[str, Any], source: str) -> StereoCalibration:
    where = f"{source} (MATLAB stereoParameters)"
    k1, d1, size1 = _matlab_camera(data, 1, where)
    k2, d2, _ = _matlab_camera(data, 2, where)
    size = size1 or _image_size_from(data, where, rows_cols=True)
    units = str(data.get("WorldUnits", data.get("world_units", "m"))).strip().lower()
    if units not in _UNITS_M:
        raise ValueError(f"{where}: WorldUnits {units!r}: expected one of {', '.join(sorted(_UNITS_M))}")
    r = np.asarray(_require(data, "R", where), dtype=np.float64)
    if r.shape != (3, 3):
        raise ValueError(f"{where}: R of shape {r.shape}: expected 3x3")
    t = np.asarray(_require(data, "T", where), dtype=np.float64).reshape(-1) * _UNITS_M[units]
    return StereoCalibration(image_size=size, K1=k1, D1=d1, K2=k2, D2=d2, R=r.T, T=t,
                             rectified=_flag(data.get("rectified", False), where), source=source)


def _numeric_fields(text: str, separator: str) -> dict[str, np.ndarray]:
    fields: dict[str, np.ndarray] = {}
    for line in text.splitlines():
        if separator not in line:
            continue
        key, _, value = line.partition(separator)
        numbers = re.findall(r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?", value)
        if numbers and not re.search(r"[A-DF-Za-df-z]{2,}", value):
            fields[key.strip()] = np.array([float(n) for n in numbers])
    return fields


def from_kitti(text: str, source: str = "calib_cam_to_cam.txt", cameras: tuple[int, int] = (2, 3)) -> StereoCalibration:
    """A rectified calibration from KITTI's ``calib_cam_to_cam.txt`` (P_rect_0i, S_rect_0i).

    KITTI's stereo images (image_2/image_3 by default) are rectified; each P_rect_0i is
    ``K_rect [I | t_i]`` in the rectified camera-0 frame, so B = t_left,x - t_right,x.

    Raises:
        ValueError: the file lacks the P_rect/S_rect entries of the chosen cameras.
    """
    fields = _numeric_fields(text, ":")
    left, right = (f"{c:02d}" for c in cameras)
    try:
        p_left = fields[f"P_rect_{left}"].reshape(3, 4)
        p_right = fields[f"P_rect_{right}"].reshape(3, 4)
        size = fields[f"S_rect_{left}"]
    except (KeyError, ValueError):
        raise ValueError(f"{source}: expected KITTI calib_cam_to_cam entries P_rect_{left}, P_rect_{right} "
                         f"(3x4) and S_rect_{left}") from None

    def tx(p: np.ndarray) -> float:
        return float((p[0, 3] - p[0, 2] * p[2, 3]) / p[0, 0])

    baseline = tx(p_left) - tx(p_right)
    return StereoCalibration(image_size=size, K1=p_left[:, :3], D1=None, K2=p_right[:, :3], D2=None,
                             R=np.eye(3), T=[-baseline, 0.0, 0.0], rectified=True, source=source)


def from_middlebury(text: str, source: str = "calib.txt") -> StereoCalibration:
    """A rectified calibration from a Middlebury ``calib.txt`` (cam0, cam1, doffs, baseline in mm).

    Raises:
        ValueError: a missing entry, or doffs disagreeing with cam1's cx - cam0's cx.
    """
    fields = _numeric_fields(text, "=")
    try:
        k1, k2 = fields["cam0"].reshape(3, 3), fields["cam1"].reshape(3, 3)
        baseline_m = float(fields["baseline"][0]) / 1000.0
        size = (fields["width"][0], fields["height"][0])
    except (KeyError, ValueError):
        raise ValueError(f"{source}: expected Middlebury calib.txt entries cam0, cam1 (3x3), baseline (mm), "
                         "width and height") from None
    if "doffs" in fields and abs(float(fields["doffs"][0]) - (k2[0, 2] - k1[0, 2])) > 0.5:
        raise ValueError(f"{source}: doffs {fields['doffs'][0]:g} disagrees with cam1 cx - cam0 cx "
                         f"= {k2[0, 2] - k1[0, 2]:g}")
    return StereoCalibration(image_size=size, K1=k1, D1=None, K2=k2, D2=None, R=np.eye(3),
                             T=[-baseline_m, 0.0, 0.0], rectified=True, source=source)
