"""Files of the stereo package: calibrations, image pairs, detections, results, disparity maps.

Every reader validates what it reads and raises ``FileNotFoundError``/``ValueError`` naming the
file (and entry) and what would be accepted; every writer is atomic (``synthloc.fileio``).
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from synthloc import coco
from synthloc.fileio import (images_from, read_image, read_json, read_pfm, read_yaml, write_bytes_atomic,
                             write_json_atomic, write_pfm, write_yaml_atomic)

from . import calib as calib_parsers
from .calib import StereoCalibration
from .localize import Localization
from .pipeline import Detections
from .ply import encode_ply

CALIBRATION_FORMATS = ("calib.yaml (plain YAML/JSON)", "OpenCV FileStorage .yml/.yaml/.xml/.json",
                       "MATLAB stereoParameters exported to YAML/JSON", "KITTI calib_cam_to_cam.txt",
                       "Middlebury calib.txt")


# ------------------------------------------------------------------------------ calibrations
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
    try:
        storage = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    except cv2.error as e:
        raise ValueError(f"calibration {path} is not a readable OpenCV FileStorage file ({e.err})") from None
    try:
        if not storage.isOpened():
            raise ValueError(f"calibration {path} is not a readable OpenCV FileStorage file")
        root = storage.root()
        return {key: _filestorage_value(storage.getNode(key)) for key in root.keys()}
    finally:
        storage.release()


def _unwrap_opencv_json(value: Any) -> Any:
    """OpenCV's JSON FileStorage writes matrices as {type_id: opencv-matrix, rows, cols, data}."""
    if isinstance(value, Mapping):
        if value.get("type_id") == "opencv-matrix":
            return np.asarray(value["data"], np.float64).reshape(int(value["rows"]), int(value["cols"]))
        return {k: _unwrap_opencv_json(v) for k, v in value.items()}
    return value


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
        return calib_parsers.from_mapping(_unwrap_opencv_json(read_json(path, what="calibration")), source)
    if suffix in (".yml", ".yaml"):
        if "!!opencv-matrix" in text or text.startswith("%YAML:"):
            return calib_parsers.from_mapping(_read_filestorage(path), source)
        return calib_parsers.from_mapping(read_yaml(path, what="calibration"), source)
    raise ValueError(f"calibration {path}: unknown extension {path.suffix!r}: expected .yaml/.yml/.json/.xml/.txt "
                     f"({', '.join(CALIBRATION_FORMATS)})")


def write_calibration(path: str | os.PathLike, calibration: StereoCalibration, extra: Mapping[str, Any] | None = None) -> None:
    """Write calib.yaml (SPEC layout), with optional extra keys (e.g. the RMS error) after it."""
    data = calibration.to_dict()
    data.update(extra or {})
    write_yaml_atomic(path, data)


# ------------------------------------------------------------------------------------ pairs
def stereo_pairs(left: str | os.PathLike, right: str | os.PathLike) -> list[tuple[Path, Path]]:
    """Left/right image pairs: two files, or two folders matched by sorted name.

    Raises:
        FileNotFoundError, ValueError: missing inputs, a file paired with a folder, or folders
            with different numbers of images.
    """
    left, right = Path(left), Path(right)
    if left.is_dir() != right.is_dir() and left.exists() and right.exists():
        raise ValueError(f"--left {left} and --right {right}: expected two files or two folders")
    lefts, rights = images_from(left, what="--left images"), images_from(right, what="--right images")
    if len(lefts) != len(rights):
        raise ValueError(f"--left {left} holds {len(lefts)} images but --right {right} holds {len(rights)}: "
                         "expected one right image per left image (pairs are matched by sorted name)")
    return list(zip(lefts, rights))


def read_pair(left_path: Path, right_path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Read one pair as BGR uint8; both views must have one size.

    Raises:
        FileNotFoundError, ValueError: unreadable image, or sizes that differ.
    """
    left, right = read_image(left_path), read_image(right_path)
    if left.shape != right.shape:
        raise ValueError(f"left image {left_path} is {left.shape[1]}x{left.shape[0]} but right image {right_path} "
                         f"is {right.shape[1]}x{right.shape[0]}: expected a pair of one size")
    return left, right


# ------------------------------------------------------------------------------- detections
def _number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def read_detections(path: str | os.PathLike) -> list[dict]:
    """Read a ``detect predict`` results list and check every entry's fields.

    Each entry needs ``file_name`` (matched by basename), ``bbox`` [x, y, w, h] and
    ``category_id``; ``score`` defaults to 1, ``segmentation`` (RLE or polygons) is optional,
    ``category`` (a name) is passed through.

    Raises:
        FileNotFoundError, ValueError: naming the file and the entry.
    """
    data = read_json(path, what="detections file")
    if not isinstance(data, list):
        raise ValueError(f"detections file {path}: expected a JSON list of detections (detect predict's output)")
    for k, entry in enumerate(data):
        where = f"detections file {path}, entry {k}"
        if not isinstance(entry, dict):
            raise ValueError(f"{where}: expected an object with file_name, bbox, category_id, score")
        if not isinstance(entry.get("file_name"), str) or not entry["file_name"]:
            raise ValueError(f"{where}: needs a 'file_name' (the left image it belongs to)")
        bbox = entry.get("bbox")
        if not (isinstance(bbox, list) and len(bbox) == 4 and all(_number(v) for v in bbox)
                and bbox[2] >= 0 and bbox[3] >= 0):
            raise ValueError(f"{where}: bbox {bbox!r}: expected [x, y, w, h] with w, h >= 0")
        if not isinstance(entry.get("category_id"), int) or isinstance(entry.get("category_id"), bool):
            raise ValueError(f"{where}: category_id {entry.get('category_id')!r}: expected an integer")
        if "score" in entry and not _number(entry["score"]):
            raise ValueError(f"{where}: score {entry['score']!r}: expected a number")
    return data


def read_category_names(path: str | os.PathLike) -> dict[int, str]:
    """Category id -> name from a COCO file's ``categories`` (a dataset or a bare category list).

    Raises:
        FileNotFoundError, ValueError: unreadable, or no valid categories.
    """
    data = read_json(path, what="categories file")
    categories = data.get("categories") if isinstance(data, dict) else data
    if not isinstance(categories, list) or not all(
            isinstance(c, dict) and isinstance(c.get("id"), int) and isinstance(c.get("name"), str) for c in categories):
        raise ValueError(f"categories file {path}: expected a COCO file with \"categories\": [{{\"id\", \"name\"}}, ...]")
    return {c["id"]: c["name"] for c in categories}


def detections_by_image(entries: Sequence[dict], left_paths: Sequence[Path], source: str) -> dict[str, list[dict]]:
    """Entries grouped by the basename of the left image they belong to (every image present).

    Raises:
        ValueError: an entry names a file that is not among the left images.
    """
    grouped: dict[str, list[dict]] = {p.name: [] for p in left_paths}
    for k, entry in enumerate(entries):
        name = Path(entry["file_name"].replace("\\", "/")).name
        if name not in grouped:
            known = ", ".join(sorted(grouped)[:5]) + (", ..." if len(grouped) > 5 else "")
            raise ValueError(f"detections file {source}, entry {k}: file_name {entry['file_name']!r} is not one of "
                             f"the left images ({known})")
        grouped[name].append(entry)
    return grouped


def detections_from_entries(entries: Sequence[dict], width: int, height: int, where: str) -> Detections:
    """Arrays of one image's detections (masks decoded on the image grid).

    Raises:
        ValueError: a segmentation of another image size, or a box outside the image.
    """
    n = len(entries)
    boxes_xywh = np.array([e["bbox"] for e in entries], np.float64).reshape(n, 4)
    boxes = coco.boxes_xywh_to_xyxy(boxes_xywh)
    for k, box in enumerate(boxes):
        if box[0] < -1 or box[1] < -1 or box[2] > width + 1 or box[3] > height + 1:
            raise ValueError(f"{where}, detection {k}: bbox {entries[k]['bbox']} lies outside the {width}x{height} "
                             "image: detections must come from this image size")
    has_mask = np.array([e.get("segmentation") not in (None, [], {}) for e in entries], bool)
    masks = None
    if has_mask.any():
        masks = np.zeros((n, height, width), bool)
        for k in np.flatnonzero(has_mask):
            try:
                masks[k] = coco.decode_segmentation(entries[k]["segmentation"], height, width)
            except ValueError as e:
                raise ValueError(f"{where}, detection {k}: {e} (the {width}x{height} left image)") from None
    return Detections(
        boxes_xyxy=boxes, masks=masks, has_mask=has_mask,
        scores=np.array([float(e.get("score", 1.0)) for e in entries]),
        category_ids=np.array([e["category_id"] for e in entries], np.int64),
        categories=tuple(e.get("category") for e in entries),
        segmentations=tuple(e.get("segmentation") if has_mask[k] else None for k, e in enumerate(entries)))


# ---------------------------------------------------------------------------------- results
def _finite(value: float, digits: int) -> float | None:
    return round(float(value), digits) if math.isfinite(value) else None


def _point(values: np.ndarray) -> list[float] | None:
    return [round(float(v), 4) for v in values] if np.all(np.isfinite(values)) else None


def image_results(file_name: str, width: int, height: int, detections: Detections, localization: Localization) -> dict:
    """One image's record of results.json (SPEC field order; NaN becomes null)."""
    records = []
    boxes = coco.boxes_xyxy_to_xywh(detections.boxes_xyxy)
    for k in range(len(detections)):
        records.append({
            "category_id": int(detections.category_ids[k]),
            "category": detections.categories[k],
            "score": round(float(detections.scores[k]), 5),
            "bbox": [round(float(v), 2) for v in boxes[k]],
            "segmentation": detections.segmentations[k],
            "location_3d": _point(localization.location_3d[k]),
            "base_3d": _point(localization.base_3d[k]),
            "distance_m": _finite(localization.distance_m[k], 4),
            "diameter_m": _finite(localization.diameter_m[k], 4),
            "depth_std_m": _finite(localization.depth_std_m[k], 4),
            "valid_fraction": _finite(localization.valid_fraction[k], 4),
            "status": localization.status[k],
        })
    return {"file_name": file_name, "width": int(width), "height": int(height), "detections": records}


def write_results(path: str | os.PathLike, images: list[dict], config: Mapping[str, Any] | None = None) -> None:
    """Write results.json atomically (strict JSON: a NaN would be refused, not written)."""
    data: dict[str, Any] = {"images": images}
    if config is not None:
        data["config"] = dict(config)
    write_json_atomic(path, data)


def read_results(path: str | os.PathLike) -> list[dict]:
    """The ``images`` of a results.json, checked.

    Raises:
        FileNotFoundError, ValueError: not a results.json (the message names the file).
    """
    data = read_json(path, what="results file")
    images = data.get("images") if isinstance(data, dict) else None
    if not isinstance(images, list):
        raise ValueError(f"results file {path}: expected {{\"images\": [...]}} as stereo localize writes it")
    for k, image in enumerate(images):
        if not (isinstance(image, dict) and isinstance(image.get("file_name"), str)
                and isinstance(image.get("detections"), list)
                and isinstance(image.get("width"), int) and isinstance(image.get("height"), int)):
            raise ValueError(f"results file {path}, image {k}: needs file_name, width, height and a detections list")
    return images


def read_localization_gt(path: str | os.PathLike) -> dict:
    """A synthgen ``--stereo`` COCO file, checked for the 3D fields eval-localization needs.

    Raises:
        FileNotFoundError, ValueError: not COCO, or an annotation without a positive ``depth_m``.
    """
    dataset = coco.load_dataset(path)
    for ann in dataset["annotations"]:
        depth = ann.get("depth_m")
        if not (_number(depth) and depth > 0):
            raise ValueError(f"{path}: annotation {ann.get('id')} has depth_m {depth!r}: expected a synthgen --stereo "
                             "annotations file (depth_m, location_3d, base_3d per annotation)")
        for key in ("location_3d", "base_3d"):
            value = ann.get(key)
            if value is not None and not (isinstance(value, list) and len(value) == 3 and all(map(_number, value))):
                raise ValueError(f"{path}: annotation {ann.get('id')}: {key} {value!r}: expected [X, Y, Z] in metres")
    return dataset


# --------------------------------------------------------------------------- disparity maps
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
        except (ValueError, OSError, IndexError) as e:
            raise ValueError(f"{what} {path} is not a readable NumPy array file ({e})") from None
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

