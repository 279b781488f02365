"""Calibration files: calib.yaml, OpenCV FileStorage, MATLAB, KITTI and Middlebury, found by
extension and content (``read_calibration``); calib.yaml written atomically (``write_calibration``)."""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from synthloc.fileio import read_json, read_yaml, write_yaml_atomic

from .. import calib as calib_parsers
from ..calib import StereoCalibration

CALIBRATION_FORMATS = ("calib.yaml (plain YAML/JSON)", "OpenCV FileStorage .yml/.yaml/.xml/.json",
                       "MATLAB stereoParameters exported to YAML/JSON", "KITTI calib_cam_to_cam.txt",
                       "Middlebury calib.txt")


def _filestorage_value(node: Any) -> Any:
    if node.isInt() or node.isReal():
        return node.real()
    if node.isString():
        return node.string()
    if node.isSeq():
        return [_filestorage_value(node.at(i)) for i in range(node.size())]
    if node.isMap():
        matrix = node.mat()
        if matrix is not None:
            return matrix
        return {key: _filestorage_value(node.getNode(key)) for key in node.keys()}
    return None


def _read_filestorage(path: Path) -> dict:
    """The top-level keys of an OpenCV FileStorage file (.xml, or YAML with ``!!opencv-matrix``).

    OpenCV reports a malformed file in three ways: ``isOpened()`` False, ``cv2.error`` (a matrix
    with fewer values than rows x cols) and, from its Python binding, ``SystemError`` (a file
    cut short or with unparsable markup); each becomes one ValueError naming the file.
    """
    storage = None
    try:
        storage = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
        if not storage.isOpened():
            raise ValueError(f"calibration {path} is not a readable OpenCV FileStorage file")
        root = storage.root()
        return {key: _filestorage_value(storage.getNode(key)) for key in root.keys()}
    except (cv2.error, SystemError) as e:
        detail = " ".join(str(getattr(e, "err", None) or "malformed or truncated markup").split())
        raise ValueError(f"calibration {path} is not a readable OpenCV FileStorage file ({detail}): "
                         "expected one written by cv2.FileStorage (e.g. stereoCalibrate's output)") from None
    finally:
        if storage is not None:
            storage.release()


def _unwrap_opencv_json(value: Any) -> Any:
    """OpenCV's JSON FileStorage writes matrices as {type_id: opencv-matrix, rows, cols, data}."""
    if isinstance(value, Mapping):
        if value.get("type_id") == "opencv-matrix":
            return np.asarray(value["data"], np.float64).reshape(int(value["rows"]), int(value["cols"]))
        return {k: _unwrap_opencv_json(v) for k, v in value.items()}
    return value


def _is_opencv_json(value: Any) -> bool:
    """Whether parsed JSON holds an OpenCV FileStorage matrix anywhere (then it is not calib.yaml)."""
    if isinstance(value, Mapping):
        return value.get("type_id") == "opencv-matrix" or any(_is_opencv_json(v) for v in value.values())
    return False


def read_calibration(path: str | os.PathLike) -> StereoCalibration:
    """Read a stereo calibration in any supported format (see ``CALIBRATION_FORMATS``).

    The format is found from the extension and content: ``.txt`` with ``cam0=`` is
    Middlebury, with ``P_rect_`` KITTI; ``.xml`` and YAML with OpenCV's ``!!opencv-matrix``
    tags are FileStorage; other YAML/JSON is calib.yaml or a MATLAB export.

    Raises:
        FileNotFoundError: no such file.
        ValueError: unknown format, missing keys or invalid values (the message names the file).
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"calibration {path} does not exist")
    source = str(path)
    suffix = path.suffix.lower()
    if suffix == ".xml":
        return calib_parsers.from_mapping(_read_filestorage(path), source)
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise ValueError(f"calibration {path} is not a text file: expected {', '.join(CALIBRATION_FORMATS)}") from None
    if suffix == ".txt":
        if "cam0" in text and "=" in text:
            return calib_parsers.from_middlebury(text, source)
        if "P_rect_" in text:
            return calib_parsers.from_kitti(text, source)
        raise ValueError(f"calibration {path}: a .txt file must be a Middlebury calib.txt (cam0=...) "
                         "or a KITTI calib_cam_to_cam.txt (P_rect_02: ...)")
    if suffix == ".json":
        data = read_json(path, what="calibration")
        return calib_parsers.from_mapping(_unwrap_opencv_json(data), source, plain=not _is_opencv_json(data))
    if suffix in (".yml", ".yaml"):
        if "!!opencv-matrix" in text or text.startswith("%YAML:"):
            return calib_parsers.from_mapping(_read_filestorage(path), source)
        return calib_parsers.from_mapping(read_yaml(path, what="calibration"), source, plain=True)
    raise ValueError(f"calibration {path}: unknown extension {path.suffix!r}: expected .yaml/.yml/.json/.xml/.txt "
                     f"({', '.join(CALIBRATION_FORMATS)})")


def write_calibration(path: str | os.PathLike, calibration: StereoCalibration, extra: Mapping[str, Any] | None = None) -> None:
    """Write calib.yaml (docs/formats.md layout), with optional extra keys (e.g. the RMS error) after it."""
    data = calibration.to_dict()
    data.update(extra or {})
    write_yaml_atomic(path, data)
