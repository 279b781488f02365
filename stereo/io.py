"""Files of the stereo package: calibrations, image pairs, detections, results, disparity maps.

Every reader validates what it reads and raises ``FileNotFoundError``/``ValueError`` naming the
file (and entry) and what would be accepted; every writer is atomic (``synthloc.fileio``).
"""

from __future__ import annotations

import logging
import math
import os
import zipfile
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from synthloc import coco
from synthloc.fileio import (images_from, read_image, read_image_size, read_json, read_pfm, read_yaml,
                             write_bytes_atomic, write_json_atomic, write_pfm, write_yaml_atomic)

from . import calib as calib_parsers
from .calib import StereoCalibration
from .ground import GroundPlane
from .localize import DEPTH_SOURCES, Localization
from .pipeline import Detections
from .ply import encode_ply

log = logging.getLogger(__name__)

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
    """Write calib.yaml (SPEC layout), with optional extra keys (e.g. the RMS error) after it."""
    data = calibration.to_dict()
    data.update(extra or {})
    write_yaml_atomic(path, data)


# ------------------------------------------------------------------------------------ pairs
def stereo_pairs(left: str | os.PathLike, right: str | os.PathLike) -> list[tuple[Path, Path]]:
    """Left/right image pairs: two files, or two folders whose images are paired by name.

    Raises:
        FileNotFoundError, ValueError: missing inputs, a file paired with a folder, the same
            file or folder on both sides, or folders whose images do not pair (``pair_by_name``).
    """
    left, right = Path(left), Path(right)
    if left.is_dir() != right.is_dir() and left.exists() and right.exists():
        raise ValueError(f"--left {left} and --right {right}: expected two files or two folders")
    if left.exists() and right.exists() and left.resolve() == right.resolve():
        kind = "folder" if left.is_dir() else "file"
        raise ValueError(f"--left {left} and --right {right} are the same {kind}: expected the left and the right "
                         f"views in two {kind}s")
    lefts, rights = images_from(left, what="--left images"), images_from(right, what="--right images")
    if not left.is_dir():
        return [(lefts[0], rights[0])]
    return pair_by_name(lefts, rights, f"--left {left}", f"--right {right}")


def _name_difference(a: str, b: str) -> tuple[str, str]:
    """What differs between two names once their common start and end are removed.

    The cut never splits a word: ``left_0``/``right_0`` differ in ``left``/``right`` (not in
    ``lef``/``righ``, with their common ``t`` cut off); numbers may be split (``im0``/``im1``
    differ in ``0``/``1``, ``001``/``101`` in ``0``/``1``).
    """
    start = len(os.path.commonprefix([a, b]))
    end = len(os.path.commonprefix([a[start:][::-1], b[start:][::-1]]))

    def splits(x: str, i: int) -> bool:  # a cut before x[i] falls inside a word
        return 0 < i < len(x) and x[i - 1].isalpha() and x[i].isalpha()

    while start > 0 and (splits(a, start) or splits(b, start)):
        start -= 1
    while end > 0 and (splits(a, len(a) - end) or splits(b, len(b) - end)):
        end -= 1
    return a[start : len(a) - end], b[start : len(b) - end]


def pair_by_name(lefts: Sequence[Path], rights: Sequence[Path], left_what: str = "--left",
                 right_what: str = "--right") -> list[tuple[Path, Path]]:
    """Pair left and right images by name (file stem), in sorted order.

    Equal stems pair (``a.png`` with ``a.png`` or ``a.jpg``). When the two sides share no stem
    at all, the names may differ systematically (``left_001``/``right_001``, ``im0``/``im1``):
    then sorted order pairs them, provided the counts agree and every pair differs in the same
    part of its names; the pairing is logged. Anything else is refused rather than guessed.

    Args:
        lefts, rights: image files of each side.
        left_what, right_what: name the sides in messages (e.g. ``"--left raw/left"``).

    Raises:
        ValueError: different counts, a stem twice on one side, stems on one side only, or
            names that differ unsystematically.
    """
    sides = []
    for files, what in ((lefts, left_what), (rights, right_what)):
        by_stem: dict[str, Path] = {}
        for path in sorted(files):
            if path.stem in by_stem:
                raise ValueError(f"{what} holds {by_stem[path.stem].name} and {path.name}: expected one image per "
                                 "name (pairs are matched by name)")
            by_stem[path.stem] = path
        sides.append(by_stem)
    left_by, right_by = sides
    if len(left_by) != len(right_by):
        raise ValueError(f"{left_what} holds {len(left_by)} images but {right_what} holds {len(right_by)}: "
                         "expected one right image per left image (pairs are matched by name)")
    common = left_by.keys() & right_by.keys()
    if common:
        if len(common) < len(left_by):
            lonely = sorted(left_by.keys() - common)
            raise ValueError(f"{left_what}: {', '.join(left_by[s].name for s in lonely[:3])}"
                             f"{' ...' if len(lonely) > 3 else ''} {'has' if len(lonely) == 1 else 'have'} no right "
                             f"image of the same name in {right_what}: expected the same names on both sides")
        return [(left_by[s], right_by[s]) for s in sorted(common)]
    pairs = [(left_by[a], right_by[b]) for a, b in zip(sorted(left_by), sorted(right_by))]
    differences = {_name_difference(a.stem, b.stem) for a, b in pairs}
    if len(differences) > 1:
        a, b = pairs[0]
        raise ValueError(f"{left_what} and {right_what} share no image name and their names do not differ "
                         f"systematically ({a.name} / {b.name}, ...): expected equal names, or names such as "
                         "left_001/right_001 that differ in the same part")
    (left_part, right_part), = differences
    log.info("%s and %s share no image name: pairing their %d images in sorted order (%s <-> %s%s; names differ "
             "in %r / %r)", left_what, right_what, len(pairs), pairs[0][0].name, pairs[0][1].name,
             ", ..." if len(pairs) > 1 else "", left_part, right_part)
    return pairs


def _same_size(left_path: Path, left_size: tuple[int, int], right_path: Path, right_size: tuple[int, int]) -> None:
    if left_size != right_size:
        raise ValueError(f"left image {left_path} is {left_size[0]}x{left_size[1]} but right image {right_path} "
                         f"is {right_size[0]}x{right_size[1]}: expected a pair of one size")


def read_pair(left_path: Path, right_path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Read one pair as BGR uint8; both views must have one size.

    Raises:
        FileNotFoundError, ValueError: unreadable image, or sizes that differ.
    """
    left, right = read_image(left_path), read_image(right_path)
    _same_size(left_path, (left.shape[1], left.shape[0]), right_path, (right.shape[1], right.shape[0]))
    return left, right


def pair_size(left_path: Path, right_path: Path) -> tuple[int, int]:
    """(width, height) of a pair, both views decoded and of one size (checks before any work).

    Raises:
        FileNotFoundError, ValueError: unreadable image, or sizes that differ.
    """
    size = read_image_size(left_path)
    _same_size(left_path, size, right_path, read_image_size(right_path))
    return size


# ------------------------------------------------------------------------------- detections
def _check_depth(entry: dict, key: str, where: str) -> None:
    value = entry.get(key)
    if value is not None and not (coco.is_number(value) and value > 0):
        raise ValueError(f"{where}: {key} {value!r}: expected a depth in metres (> 0) or null")


def read_detections(path: str | os.PathLike) -> list[dict]:
    """Read a ``detect predict`` results list and check every entry's fields.

    Each entry needs ``file_name`` (matched by basename), ``bbox`` [x, y, w, h] and
    ``category_id``; ``score`` defaults to 1, ``segmentation`` (RLE or polygons) is optional
    (its pixels are checked against the image in ``detections_from_entries``), ``category`` (a
    name) is passed through, ``depth_mono_m`` (a depth head's depth, metres) is optional. The
    entry checks are ``synthloc.coco.result_problem``'s, the ones ``detect eval --predictions``
    makes.

    Raises:
        FileNotFoundError, ValueError: naming the file and the entry.
    """
    data = read_json(path, what="detections file")
    if not isinstance(data, list):
        raise ValueError(f"detections file {path}: expected a JSON list of detections (detect predict's output)")
    for k, entry in enumerate(data):
        where = f"detections file {path}, entry {k}"
        problem = coco.result_problem(entry, score_required=False)
        if problem:
            raise ValueError(f"{where}: {problem}")
        if not isinstance(entry.get("file_name"), str) or not entry["file_name"]:
            raise ValueError(f"{where}: needs a 'file_name' (the left image it belongs to)")
        if entry.get("category") is not None and not isinstance(entry["category"], str):
            raise ValueError(f"{where}: category {entry['category']!r}: expected a name (a string)")
        _check_depth(entry, "depth_mono_m", where)
    return data


def read_category_names(path: str | os.PathLike) -> dict[int, str]:
    """Category id -> name from a COCO file's ``categories`` (a dataset or a bare category list).

    Raises:
        FileNotFoundError, ValueError: unreadable, or no valid categories.
    """
    data = read_json(path, what="categories file")
    categories = data.get("categories") if isinstance(data, dict) else data
    if not isinstance(categories, list) or not categories or not all(
            isinstance(c, dict) and isinstance(c.get("id"), int) and isinstance(c.get("name"), str) for c in categories):
        raise ValueError(f"categories file {path}: expected a COCO file with \"categories\": [{{\"id\", \"name\"}}, ...]")
    return {c["id"]: c["name"] for c in categories}


def name_categories(entries: Sequence[dict], names: Mapping[int, str] | None = None, source: str = "detections",
                    names_source: str = "--categories") -> list[dict]:
    """Entries with a ``category`` name each (results.json never says null for it).

    The name comes from ``names`` (a categories file) when given, else from the entry's own
    ``category``, else it is the category id written as text (``"1"``): the id is all that is
    known then, and a name keeps every consumer of results.json on one type.

    Raises:
        ValueError: ``names`` is given but lacks an entry's category id.
    """
    out = []
    for k, entry in enumerate(entries):
        cid = entry["category_id"]
        if names is not None:
            if cid not in names:
                known = ", ".join(f"{i} {n}" for i, n in sorted(names.items())[:6])
                raise ValueError(f"{source}, entry {k}: category_id {cid} is not in {names_source} ({known}): "
                                 "expected the categories of the model that made the detections")
            name = names[cid]
        else:
            name = entry.get("category") or str(cid)
        out.append({**entry, "category": name})
    return out


def detections_by_image(entries: Sequence[dict], left_paths: Sequence[Path], source: str) -> dict[str, list[int]]:
    """Indices of the entries, grouped by the basename of the left image they belong to.

    Every left image has a (possibly empty) list.

    Raises:
        ValueError: an entry names a file that is not among the left images.
    """
    grouped: dict[str, list[int]] = {p.name: [] for p in left_paths}
    for k, entry in enumerate(entries):
        name = Path(entry["file_name"].replace("\\", "/")).name
        if name not in grouped:
            known = ", ".join(sorted(grouped)[:5]) + (", ..." if len(grouped) > 5 else "")
            raise ValueError(f"detections file {source}, entry {k}: file_name {entry['file_name']!r} is not one of "
                             f"the left images ({known})")
        grouped[name].append(k)
    return grouped


def detections_from_entries(entries: Sequence[dict], width: int, height: int, where: str,
                            entry_numbers: Sequence[int] | None = None) -> Detections:
    """Arrays of one image's detections (masks decoded on the image grid).

    Args:
        entries: the image's checked entries (``read_detections``).
        width, height: the left image's size.
        where: names the source in messages, e.g. ``"detections file preds.json"``.
        entry_numbers: each entry's index in that file (for messages); default 0, 1, ...

    Raises:
        ValueError: a segmentation that does not decode on this image (another size, NaN
            coordinates, a malformed RLE), or a box outside the image; the message names the
            entry and its file_name.
    """
    n = len(entries)
    numbers = list(range(n)) if entry_numbers is None else list(entry_numbers)

    def at(k: int) -> str:
        return f"{where}, entry {numbers[k]} ({entries[k]['file_name']})"

    boxes_xywh = np.array([e["bbox"] for e in entries], np.float64).reshape(n, 4)
    boxes = coco.boxes_xywh_to_xyxy(boxes_xywh)
    for k, box in enumerate(boxes):
        if box[0] < -1 or box[1] < -1 or box[2] > width + 1 or box[3] > height + 1:
            raise ValueError(f"{at(k)}: bbox {entries[k]['bbox']} lies outside the {width}x{height} image: "
                             "detections must come from this image size")
    has_mask = np.array([e.get("segmentation") not in (None, [], {}) for e in entries], bool)
    masks = None
    if has_mask.any():
        masks = np.zeros((n, height, width), bool)
        for k in np.flatnonzero(has_mask):
            try:
                masks[k] = coco.decode_segmentation(entries[k]["segmentation"], height, width)
            except (ValueError, TypeError, KeyError) as e:  # pycocotools' own errors on malformed RLEs too
                raise ValueError(f"{at(k)}: segmentation: {e} (the {width}x{height} left image)") from None
    mono = None
    if any(e.get("depth_mono_m") is not None for e in entries):
        mono = np.array([np.nan if e.get("depth_mono_m") is None else float(e["depth_mono_m"]) for e in entries])
    return Detections(
        boxes_xyxy=boxes, masks=masks, has_mask=has_mask,
        scores=np.array([float(e.get("score", 1.0)) for e in entries]),
        category_ids=np.array([e["category_id"] for e in entries], np.int64),
        categories=tuple(e.get("category") for e in entries),
        segmentations=tuple(e.get("segmentation") if has_mask[k] else None for k, e in enumerate(entries)),
        depth_mono_m=mono)


# ---------------------------------------------------------------------------------- results
def _finite(value: float, digits: int) -> float | None:
    return round(float(value), digits) if math.isfinite(value) else None


def _point(values: np.ndarray) -> list[float] | None:
    return [round(float(v), 4) for v in values] if np.all(np.isfinite(values)) else None


def image_results(file_name: str, width: int, height: int, detections: Detections, localization: Localization) -> dict:
    """One image's record of results.json (SPEC field order, then ``diameter_status``, the stereo
    measurement's own ``stereo_status``, the detection's ``depth_mono_m`` and ``depth_ground_m``
    and ``ground_status``; NaN becomes null)."""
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
            "depth_source": localization.depth_source[k],
            "diameter_status": localization.diameter_status[k],
            "stereo_status": localization.stereo_status[k],
            "depth_mono_m": _finite(localization.depth_mono_m[k], 4),
            "depth_ground_m": _finite(localization.depth_ground_m[k], 4),
            "ground_status": localization.ground_status[k],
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
        for j, det in enumerate(image["detections"]):
            where = f"results file {path}, image {image['file_name']!r}, detection {j}"
            if not isinstance(det, dict):
                raise ValueError(f"{where}: expected an object with bbox, segmentation, location_3d, ...")
            problem = coco.result_problem(det, score_required=False)
            if problem:
                raise ValueError(f"{where}: {problem}")
            for key in coco.POINT_FIELDS:
                value = det.get(key)
                if value is not None and not (isinstance(value, list) and len(value) == 3
                                              and all(map(coco.is_number, value))):
                    raise ValueError(f"{where}: {key} {value!r}: expected [X, Y, Z] in metres or null")
            if det.get("diameter_m") is not None and not coco.is_number(det["diameter_m"]):
                raise ValueError(f"{where}: diameter_m {det['diameter_m']!r}: expected metres or null")
            for key in ("depth_mono_m", "depth_ground_m"):
                _check_depth(det, key, where)
            if det.get("depth_source") not in (None, *DEPTH_SOURCES):
                raise ValueError(f"{where}: depth_source {det['depth_source']!r}: expected one of "
                                 f"{', '.join(DEPTH_SOURCES)} or null")
    return images


def read_localization_gt(path: str | os.PathLike) -> dict:
    """A synthgen ``--stereo`` COCO file, checked for the 3D fields eval-localization needs
    (``synthloc.coco``'s rules for ``depth_m``, ``location_3d``, ``base_3d``, ``width_m``).

    Raises:
        FileNotFoundError, ValueError: not COCO, an annotation without ``depth_m``, or a 3D
            field out of range.
    """
    dataset = coco.load_dataset(path)
    for ann in dataset["annotations"]:
        if "depth_m" not in ann:
            raise ValueError(f"{path}: annotation {ann.get('id')} has no depth_m: expected a synthgen --stereo "
                             "annotations file (depth_m, location_3d, base_3d per annotation)")
        problem = next(iter(coco.annotation_field_problems(ann)), None)
        if problem:
            raise ValueError(f"{path}: annotation {ann.get('id')}: {problem}")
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



# ------------------------------------------------------------------------------ ground plane
def read_ground(path: str | os.PathLike) -> GroundPlane:
    """The ground plane of a rig, in its raw left camera frame (x right, y down, z forward).

    Accepted YAML/JSON mappings: ``{normal: [nx, ny, nz], height_m: h}`` (the plane
    {P : n . P = h}, n pointing from the camera down to the ground, as ``stereo ground`` writes
    it); ``{height_m: h, pitch_deg: p}`` (a camera h metres above level ground, pitched down by
    p degrees, no roll); or synthgen's ``OUT/config.yaml``, whose ``camera`` section holds
    ``height_m`` and ``pitch_deg``.

    Raises:
        FileNotFoundError, ValueError: unreadable file or values (the message names the file).
    """
    data = read_yaml(path, what="ground file")
    if isinstance(data, Mapping) and isinstance(data.get("camera"), Mapping) and "normal" not in data:
        data = data["camera"]  # synthgen's resolved config
    if not isinstance(data, Mapping) or "height_m" not in data:
        raise ValueError(f"ground file {path}: expected {{normal: [nx, ny, nz], height_m: h}}, {{height_m: h, "
                         "pitch_deg: p}} or a synthgen OUT/config.yaml (its camera section)")
    try:
        if data.get("normal") is not None:
            normal = data["normal"]
            if not (isinstance(normal, list) and len(normal) == 3 and all(map(coco.is_number, normal))):
                raise ValueError(f"normal {normal!r}: expected [nx, ny, nz]")
            height = data["height_m"]
            if not coco.is_number(height):
                raise ValueError(f"height_m {height!r}: expected metres")
            return GroundPlane(tuple(float(v) for v in normal), float(height))
        height, pitch = data["height_m"], data.get("pitch_deg", 0.0)
        if not (coco.is_number(height) and coco.is_number(pitch) and -90 < pitch < 90):
            raise ValueError(f"height_m {height!r} and pitch_deg {pitch!r}: expected metres and degrees in (-90, 90)")
        return GroundPlane.from_height_pitch(float(height), float(pitch))
    except ValueError as e:
        raise ValueError(f"ground file {path}: {e}") from None
