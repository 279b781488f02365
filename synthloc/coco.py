"""COCO conventions shared by every synthloc package (this module owns them).

- Image, annotation and category ids start at 1; category ids follow sorted category names.
- ``bbox`` is ``[x, y, w, h]`` in pixels of the visible mask, ``area`` its pixel count.
- ``segmentation`` is a list of polygons traced along pixel corners (pixel ``(x, y)`` covers
  ``[x, x+1] x [y, y+1]``), which pycocotools rasterises back onto exactly the same pixels;
  a mask with holes, or any mask whose polygons would not reproduce it exactly, is written as
  compressed RLE (``counts`` as str) instead. ``mask_format="rle"`` writes RLE for every mask.
- Image ``file_name`` values are relative paths that never leave the images folder.

Boxes have two formats, named in every variable: ``boxes_xyxy`` (x0, y0, x1, y1, as torchvision
uses) and ``boxes_xywh`` (COCO). The conversions below are the only ones in the project.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from pathlib import Path, PurePosixPath, PureWindowsPath
from typing import Any

import cv2
import numpy as np
from pycocotools import mask as mask_utils

from synthloc.fileio import read_json

MASK_FORMATS = ("polygon", "rle")

# Each pixel becomes a block of this many pixels a side before contour tracing, so that the
# traced contour runs through block corners that map exactly onto pixel corners.
_TRACE_UPSAMPLE = 3


# --------------------------------------------------------------------------------------- boxes
def boxes_xyxy_to_xywh(boxes_xyxy: np.ndarray) -> np.ndarray:
    """Convert boxes from corner form to COCO form.

    Args:
        boxes_xyxy: (N, 4) float array of ``x0, y0, x1, y1`` in pixels.

    Returns:
        (N, 4) float array of ``x, y, w, h``.
    """
    boxes = np.asarray(boxes_xyxy, dtype=np.float64).reshape(-1, 4)
    return np.concatenate([boxes[:, :2], boxes[:, 2:] - boxes[:, :2]], axis=1)


def boxes_xywh_to_xyxy(boxes_xywh: np.ndarray) -> np.ndarray:
    """Convert boxes from COCO form ``x, y, w, h`` to corner form ``x0, y0, x1, y1``.

    Args:
        boxes_xywh: (N, 4) float array in pixels.

    Returns:
        (N, 4) float array.
    """
    boxes = np.asarray(boxes_xywh, dtype=np.float64).reshape(-1, 4)
    return np.concatenate([boxes[:, :2], boxes[:, :2] + boxes[:, 2:]], axis=1)


def mask_bbox_xywh(mask: np.ndarray) -> list[int]:
    """Tight box of the True pixels of a mask, in COCO form (integers, pixel edges).

    Args:
        mask: (H, W) bool or uint8 array.

    Returns:
        ``[x, y, w, h]``; ``[0, 0, 0, 0]`` for an empty mask.
    """
    ys, xs = _nonzero_extent(mask)
    if ys is None:
        return [0, 0, 0, 0]
    return [int(xs[0]), int(ys[0]), int(xs[1] - xs[0] + 1), int(ys[1] - ys[0] + 1)]


def _nonzero_extent(mask: np.ndarray):
    rows = np.flatnonzero(np.any(mask, axis=1))
    if rows.size == 0:
        return None, None
    cols = np.flatnonzero(np.any(mask, axis=0))
    return (rows[0], rows[-1]), (cols[0], cols[-1])


# ----------------------------------------------------------------------------------------- RLE
def encode_rle(mask: np.ndarray) -> dict:
    """Compressed COCO RLE of a binary mask, ``counts`` as str (JSON-ready).

    Args:
        mask: (H, W) bool or uint8 array.

    Returns:
        ``{"size": [H, W], "counts": str}``.
    """
    rle = mask_utils.encode(np.asfortranarray(np.asarray(mask, dtype=np.uint8)))
    return {"size": [int(rle["size"][0]), int(rle["size"][1])], "counts": rle["counts"].decode("ascii")}


def decode_segmentation(segmentation: Any, height: int, width: int) -> np.ndarray:
    """Rasterise any COCO segmentation (polygons, compressed or uncompressed RLE).

    Args:
        segmentation: list of polygons ``[[x0, y0, x1, y1, ...], ...]`` or an RLE dict whose
            ``counts`` is a str/bytes (compressed) or a list of ints (uncompressed).
        height: image height in pixels.
        width: image width in pixels.

    Returns:
        (H, W) bool mask.

    Raises:
        ValueError: the segmentation has none of the accepted forms, or its size disagrees.
    """
    rles = segmentation_to_rles(segmentation, height, width)
    if not rles:
        return np.zeros((height, width), dtype=bool)
    return mask_utils.decode(mask_utils.merge(rles)).astype(bool)


def segmentation_to_rles(segmentation: Any, height: int, width: int) -> list[dict]:
    """pycocotools RLE objects (``counts`` as bytes) for a COCO segmentation; see decode.

    Raises:
        ValueError: ``segmentation_problem`` finds one (pycocotools itself would decode an RLE
            whose runs do not cover the image from uninitialised memory, without a word).
    """
    problem = segmentation_problem(segmentation, height, width)
    if problem:
        raise ValueError(problem)
    if isinstance(segmentation, Mapping):
        counts = segmentation["counts"]
        if isinstance(counts, list):
            return [mask_utils.frPyObjects({"size": [height, width], "counts": counts}, height, width)]
        return [{"size": [height, width], "counts": counts.encode("ascii") if isinstance(counts, str) else counts}]
    # pycocotools walks every upsampled pixel between vertices: a stray 1e9 would take all
    # memory. Clipping to a band around the image keeps the rasterised pixels unchanged.
    limit = 2.0 * max(height, width) + 2.0
    polygons = [np.clip(np.asarray(p, dtype=np.float64), -limit, limit).tolist() for p in segmentation]
    return mask_utils.frPyObjects(polygons, height, width) if polygons else []


def rle_run_lengths(counts: str | bytes) -> np.ndarray:
    """Run lengths of a compressed COCO RLE string (pycocotools' ``rleFrString``).

    pycocotools decodes a corrupt string into garbage without complaint, so the checks read the
    runs themselves. Each run is a little-endian group of 5-bit chunks (``char - 48``, bit 0x20:
    another chunk follows, bit 0x10 of the last: negative); runs from the fourth on are stored
    as the difference to the run two before. Short strings (most masks) are read in a plain
    loop, long ones vectorised: each is the faster there.

    Returns:
        (N,) int64 run lengths, alternately background and object, starting with background.

    Raises:
        ValueError: a character outside the RLE alphabet, a truncated or overlong run, or a
            negative run.
    """
    if isinstance(counts, str):
        if not counts.isascii():
            raise ValueError("RLE counts hold a non-ASCII character, outside the RLE alphabet '0'..'o'")
        counts = counts.encode("ascii")
    data = bytes(counts)
    runs = _runs_loop(data) if len(data) < 1024 else _runs_vectorised(data)
    bad = np.flatnonzero(runs < 0)
    if bad.size:
        raise ValueError(f"RLE run {bad[0]} is negative ({runs[bad[0]]})")
    return runs


def _runs_loop(data: bytes) -> np.ndarray:
    runs: list[int] = []
    value = shift = 0
    for byte in data:
        chunk = byte - 48
        if not 0 <= chunk < 64:
            raise ValueError(f"RLE counts hold {chr(byte)!r}, outside the RLE alphabet '0'..'o'")
        value |= (chunk & 0x1F) << shift
        shift += 5
        if chunk & 0x20:
            if shift >= 60:
                raise ValueError("RLE counts hold a run of more than 12 characters")
            continue
        if chunk & 0x10:
            value -= 1 << shift
        if len(runs) > 2:
            value += runs[-2]
        runs.append(value)
        value = shift = 0
    if shift:
        raise ValueError("truncated RLE counts")
    return np.asarray(runs, dtype=np.int64)


def _runs_vectorised(data: bytes) -> np.ndarray:
    chunks = np.frombuffer(data, dtype=np.uint8).astype(np.int64) - 48
    outside = np.flatnonzero((chunks < 0) | (chunks >= 64))
    if outside.size:
        raise ValueError(f"RLE counts hold {chr(data[outside[0]])!r}, outside the RLE alphabet '0'..'o'")
    more = (chunks & 0x20) != 0
    if more[-1]:
        raise ValueError("truncated RLE counts")
    ends = np.flatnonzero(~more)
    starts = np.concatenate([[0], ends[:-1] + 1])
    lengths = ends - starts + 1
    if lengths.max() > 12:  # 60 bits: far beyond any image, and what int64 shifts can hold
        raise ValueError("RLE counts hold a run of more than 12 characters")
    position = np.arange(chunks.size) - np.repeat(starts, lengths)
    values = np.add.reduceat((chunks & 0x1F) << (5 * position), starts)
    values = np.where((chunks[ends] & 0x10) != 0, values - (np.int64(1) << (5 * lengths)), values)
    runs = values.copy()
    runs[3::2] = np.cumsum(values[1::2])[1:]
    runs[4::2] = np.cumsum(values[2::2])[1:]
    return runs


# ------------------------------------------------------------------------------------ polygons
def mask_to_polygons(mask: np.ndarray) -> list[list[float]] | None:
    """Polygons traced along pixel corners that rasterise back onto exactly this mask.

    Every connected piece of the mask gets its own polygon. A mask with holes has no exact
    polygon form in COCO (holes would be filled), so None is returned for it, as for any mask
    whose polygons pycocotools would not rasterise back exactly.

    Args:
        mask: (H, W) bool or uint8 array.

    Returns:
        List of flat ``[x0, y0, x1, y1, ...]`` polygons in pixel-corner coordinates, ``[]`` for
        an empty mask, or None when the mask must be written as RLE.
    """
    mask = np.asarray(mask, dtype=bool)
    ys, xs = _nonzero_extent(mask)
    if ys is None:
        return []
    y0, x0 = int(ys[0]), int(xs[0])
    crop = mask[y0 : ys[1] + 1, x0 : xs[1] + 1]
    up = _TRACE_UPSAMPLE
    big = cv2.resize(crop.astype(np.uint8), None, fx=up, fy=up, interpolation=cv2.INTER_NEAREST)
    contours, hierarchy = cv2.findContours(big, cv2.RETR_CCOMP, cv2.CHAIN_APPROX_SIMPLE)
    if hierarchy is not None and (hierarchy[0][:, 3] >= 0).any():
        return None  # a hole
    polygons = []
    for contour in contours:
        block, within = np.divmod(contour.reshape(-1, 2).astype(np.int64), up)
        # Block-corner pixels of the upsampled contour sit on pixel corners of the original.
        corner = block + np.where(within == up - 1, 1.0, np.where(within == 0, 0.0, 0.5))
        corner = corner[np.any(corner != np.roll(corner, 1, axis=0), axis=1)]
        if len(corner) >= 3:
            polygons.append(corner)
    h, w = crop.shape
    if not polygons or not np.array_equal(
            decode_segmentation([p.ravel().tolist() for p in polygons], h, w), crop):
        return None
    polygons = [(p + (x0, y0)).ravel().tolist() for p in polygons]
    return polygons


def mask_to_segmentation(mask: np.ndarray, mask_format: str = "polygon") -> list | dict:
    """COCO segmentation of a binary mask: polygons when exact, otherwise compressed RLE.

    Args:
        mask: (H, W) bool or uint8 array.
        mask_format: ``"polygon"`` (RLE only where polygons cannot be exact) or ``"rle"``.

    Returns:
        A list of polygons or an RLE dict with ``counts`` as str.
    """
    if mask_format not in MASK_FORMATS:
        raise ValueError(f"mask format {mask_format!r}: expected one of {', '.join(MASK_FORMATS)}")
    if mask_format == "polygon":
        polygons = mask_to_polygons(mask)
        if polygons:
            return polygons
    return encode_rle(mask)


def annotation_from_mask(
    mask: np.ndarray,
    *,
    annotation_id: int,
    image_id: int,
    category_id: int,
    mask_format: str = "polygon",
    **extra: Any,
) -> dict:
    """A COCO annotation whose segmentation, bbox and area all come from one visible mask.

    Args:
        mask: (H, W) bool array of the visible pixels; must not be empty.
        annotation_id, image_id, category_id: COCO ids (>= 1).
        mask_format: see ``mask_to_segmentation``.
        **extra: further fields (``visible_fraction``, ``depth_m``, ...), appended as given.

    Returns:
        The annotation dict.
    """
    area = int(np.count_nonzero(mask))
    assert area > 0, "annotations are never written for empty masks"
    annotation = {
        "id": int(annotation_id),
        "image_id": int(image_id),
        "category_id": int(category_id),
        "segmentation": mask_to_segmentation(mask, mask_format),
        "area": area,
        "bbox": mask_bbox_xywh(mask),
        "iscrowd": 0,
    }
    annotation.update(extra)
    return annotation


# ---------------------------------------------------------------------------------- categories
def categories_from_names(names: Sequence[str]) -> list[dict]:
    """COCO categories with ids 1..K in sorted name order."""
    unique = sorted(set(names))
    if len(unique) != len(names):
        raise ValueError(f"duplicate category names in {list(names)}")
    return [{"id": i, "name": n, "supercategory": n} for i, n in enumerate(unique, start=1)]


# ------------------------------------------------------------------------------- file names
def check_file_name(file_name: str) -> str:
    """Reject image file names that would leave the images folder.

    Args:
        file_name: the ``file_name`` of a COCO image record.

    Returns:
        The file name, unchanged, when it is a plain relative path.

    Raises:
        ValueError: absolute path, drive letter, ``..`` component, empty name or NUL byte.
    """
    if not isinstance(file_name, str) or not file_name or "\x00" in file_name:
        raise ValueError(f"image file_name {file_name!r}: expected a non-empty relative path")
    posix, windows = PurePosixPath(file_name), PureWindowsPath(file_name)
    if posix.is_absolute() or windows.is_absolute() or windows.drive or ".." in windows.parts:
        raise ValueError(
            f"image file_name {file_name!r} escapes the images folder: "
            "expected a relative path without '..'"
        )
    return file_name


def resolve_image_path(annotations_path: str | os.PathLike, file_name: str,
                       images_dir: str | os.PathLike | None = None) -> Path:
    """Where an image of a COCO file lives.

    Per SPEC: against ``images_dir`` when given, else ``images/`` beside the annotations file,
    else the annotations file's own folder; the first existing candidate wins.

    Raises:
        ValueError: the file name escapes the images folder.
        FileNotFoundError: no candidate exists (the message lists where it looked).
    """
    check_file_name(file_name)
    root = Path(annotations_path).parent
    bases = [Path(images_dir)] if images_dir is not None else [root / "images", root]
    for base in bases:
        candidate = base / file_name
        if candidate.is_file():
            return candidate
    looked = ", ".join(str(b / file_name) for b in bases)
    hint = ("" if images_dir is not None
            else '; for images kept elsewhere give "synthgen validate" or "detect eval" --images DIR')
    raise FileNotFoundError(f"image {file_name!r} of {annotations_path} not found (looked at {looked}){hint}")


def annotations_file(path: str | os.PathLike) -> Path:
    """The COCO file of a dataset given as the file itself or as a generate output folder.

    Raises:
        FileNotFoundError: no such file, or a folder without ``annotations.json``.
    """
    path = Path(path)
    if path.is_dir():
        candidate = path / "annotations.json"
        if not candidate.is_file():
            raise FileNotFoundError(f"{path} holds no annotations.json: expected a synthgen generate output "
                                    "folder or a COCO JSON file")
        return candidate
    if not path.is_file():
        raise FileNotFoundError(f"dataset {path} does not exist: expected a generate output folder or a COCO JSON file")
    return path


# ------------------------------------------------------------------------------------ datasets
def new_dataset(categories: list[dict], info: dict | None = None) -> dict:
    """An empty COCO dataset dict with the given categories."""
    return {"info": dict(info or {}), "licenses": [], "images": [], "annotations": [],
            "categories": list(categories)}


def load_dataset(path: str | os.PathLike) -> dict:
    """Read a COCO file and check what every consumer relies on (``dataset_problems``).

    Raises:
        FileNotFoundError: no such file.
        ValueError: not JSON, or its first problem (``dataset_problems(exact=False)``); the
            message names the file and the record.
    """
    data = read_json(path, "COCO file")
    problem = next(dataset_problems(data, exact=False), None)
    if problem is not None:
        raise ValueError(f"{path}: {problem}")
    return data


def annotations_by_image(dataset: dict) -> dict[int, list[dict]]:
    """Annotations grouped by image id (every image present, negatives with [])."""
    grouped: dict[int, list[dict]] = {image["id"]: [] for image in dataset["images"]}
    for ann in dataset["annotations"]:
        grouped.setdefault(ann["image_id"], []).append(ann)
    return grouped


# ---------------------------------------------------------------------------------- checks
# The one validator of COCO files: ``load_dataset`` stops at its first problem, ``synthgen
# validate`` lists them all, the results readers (detect eval, stereo localize) check entries
# with ``result_problem``. Every problem is one line that names its record.
FRACTION_FIELDS = ("visible_fraction", "occluded_fraction")
POINT_FIELDS = ("location_3d", "base_3d")


def is_int(value: Any) -> bool:
    """An integer that is not a bool (JSON true is not an id)."""
    return isinstance(value, int) and not isinstance(value, bool)


def is_number(value: Any) -> bool:
    """A finite int or float that is not a bool (NaN would pass every range check)."""
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _finite_numbers(values: Sequence) -> bool:
    """``all(map(is_number, values))``, fast enough for every polygon of a large file (a sum
    of finite numbers is finite, unless beyond 1e308, where no coordinate is meant anyway)."""
    return all(isinstance(v, (int, float)) and v is not True and v is not False for v in values) \
        and math.isfinite(sum(values))


def rle_problem(segmentation: Mapping, height: int, width: int) -> str | None:
    """Why an RLE segmentation (compressed or not) is malformed for an image of height x width, or None."""
    size = segmentation.get("size")
    counts = segmentation.get("counts")
    if not (isinstance(size, Sequence) and len(size) == 2 and all(is_int(v) for v in size)):
        return f"RLE 'size' {size!r}: expected [height, width]"
    if list(size) != [height, width]:
        return f"RLE size {list(size)} does not match the image's [height, width] [{height}, {width}]"
    if isinstance(counts, list):
        if not all(is_int(c) and c >= 0 for c in counts):
            return "uncompressed RLE 'counts' must be non-negative integers"
        total = sum(counts)
    elif isinstance(counts, (str, bytes)):
        try:
            total = int(rle_run_lengths(counts).sum())
        except ValueError as e:
            return f"RLE counts are corrupt: {e}"
    else:
        return f"RLE 'counts' of type {type(counts).__name__}: expected a str or a list of ints"
    if total != height * width:
        return f"RLE runs cover {total} pixels, the image has {height} x {width} = {height * width}"
    return None


def segmentation_problem(segmentation: Any, height: int, width: int, tolerance_px: float | None = None) -> str | None:
    """Why a segmentation cannot be rasterised on an image of height x width, or None.

    Polygons need an even number >= 6 of finite coordinates; RLE (``rle_problem``) the image's
    size and runs that cover it exactly. ``tolerance_px`` given, polygon points must also lie
    within that many pixels of the image (``synthgen validate``; readers let pycocotools clip).
    An empty polygon list is no problem here: it is an empty mask.
    """
    if isinstance(segmentation, Mapping):
        return rle_problem(segmentation, height, width)
    if not isinstance(segmentation, Sequence) or isinstance(segmentation, (str, bytes)):
        return f"segmentation of type {type(segmentation).__name__}: expected polygons or RLE"
    for k, polygon in enumerate(segmentation):
        if not isinstance(polygon, Sequence) or isinstance(polygon, (str, bytes)):
            return f"polygon {k} is not a list of coordinates"
        if len(polygon) < 6 or len(polygon) % 2:
            return f"polygon {k} has {len(polygon)} coordinates: expected an even number >= 6"
        if not _finite_numbers(polygon):
            return f"polygon {k} holds a non-numeric or non-finite coordinate"
        if tolerance_px is not None:
            xs, ys = np.asarray(polygon[0::2], float), np.asarray(polygon[1::2], float)
            t = tolerance_px
            if xs.min() < -t or ys.min() < -t or xs.max() > width + t or ys.max() > height + t:
                return (f"polygon {k} reaches outside the {width}x{height} image "
                        f"(x {xs.min():g}..{xs.max():g}, y {ys.min():g}..{ys.max():g})")
    return None


def dataset_problems(dataset: Any, tolerance_px: float = 0.0, exact: bool = True,
                     image_problems: Callable[[Mapping], Iterable[str]] | None = None) -> Iterator[str]:
    """Every problem of a parsed COCO dataset, in file order (no file access).

    Always checked (what every reader needs, ``exact=False``): an object with ``images``,
    ``annotations`` and ``categories`` lists; categories with a unique integer id and a name;
    images with a unique integer id, a ``file_name`` that stays in the images folder and
    positive integer width/height; annotations pointing at listed images and categories, a
    ``bbox`` of 4 finite numbers with width and height >= 0, a finite ``area``, and a
    segmentation (when one is given) that rasterises on its image (``segmentation_problem``).

    ``exact`` adds this project's conventions (what ``synthgen validate`` checks): ids from 1,
    unique annotation ids, non-empty unique names and file names, a non-empty segmentation
    inside the image whose tight box is ``bbox`` and whose pixel count is ``area``, ``iscrowd``
    0/1, the extra fields' ranges (``visible_fraction``, ``occluded_fraction`` in 0..1,
    ``truncated`` boolean, stereo ``depth_m``/``width_m`` > 0, ``location_3d``/``base_3d`` in
    front of the camera with ``depth_m`` their Z).

    Args:
        dataset: the parsed JSON value.
        tolerance_px: with ``exact``: accepted deviation of bbox coordinates from the mask's
            tight box and of polygon points outside the image, in pixels; ``area`` may then
            differ from the pixel count by ``tolerance_px`` x the box perimeter. 0 for
            synthgen output; about 1 for files whose boxes come from float polygons.
        exact: check the conventions too.
        image_problems: further checks of each usable image record (synthgen's stereo names).

    Yields:
        One line per problem, naming its record (``image 3``, ``annotation 12 (image 3)``).
    """
    if not isinstance(dataset, Mapping):
        yield (f"top level is a JSON {type(dataset).__name__}: expected an object with images, annotations, "
               "categories")
        return
    missing = [f"missing or non-list {key!r}" for key in ("images", "annotations", "categories")
               if not isinstance(dataset.get(key), list)]
    if missing:
        yield from missing
        return

    categories: set[int] = set()
    names: set[str] = set()
    for k, category in enumerate(dataset["categories"]):
        where, problems = _record("category", k, category, categories, exact)
        yield from problems
        if where is None:
            continue
        name = category.get("name")
        if not isinstance(name, str) or (exact and not name):
            yield f"{where}: name {name!r}: expected a non-empty string"
        elif exact and name in names:
            yield f"{where}: duplicate name {name!r}"
        names.add(name)

    images: dict[int, tuple[int, int]] = {}  # id -> (height, width) of the usable records
    image_ids: set[int] = set()
    file_names: dict[str, int] = {}
    for k, image in enumerate(dataset["images"]):
        where, problems = _record("image", k, image, image_ids, exact)
        yield from problems
        if where is None:
            continue
        width, height = image.get("width"), image.get("height")
        size_ok = is_int(width) and is_int(height) and width > 0 and height > 0
        if not size_ok:
            yield f"{where}: width/height {width!r}x{height!r}: expected positive integers"
        file_name = image.get("file_name")
        try:
            check_file_name(file_name)
            if exact and file_name in file_names:
                yield f"{where}: file_name {file_name!r} is also used by image {file_names[file_name]}"
            file_names[file_name] = image.get("id")
        except ValueError as e:
            yield f"{where}: {e}"
        if image_problems is not None:
            yield from (f"{where}: {p}" for p in image_problems(image))
        if not problems and size_ok:
            images[image["id"]] = (height, width)

    annotation_ids: set[int] = set()
    for k, ann in enumerate(dataset["annotations"]):
        iid = ann.get("image_id") if isinstance(ann, Mapping) else None
        where, problems = _record("annotation", k, ann, annotation_ids, exact, f" (image {iid})")
        yield from problems
        if where is None:
            continue
        if ann.get("category_id") not in categories:
            yield f"{where}: category_id {ann.get('category_id')!r} is not a listed category"
        if exact:
            yield from (f"{where}: {p}" for p in annotation_field_problems(ann))
        if iid not in images:
            yield f"{where}: image_id {iid!r} is not a listed image"
            continue
        yield from (f"{where}: {p}" for p in _mask_problems(ann, *images[iid], tolerance_px, exact))


def _record(kind: str, k: int, record: Any, seen: set[int], exact: bool,
            suffix: str = "") -> tuple[str | None, list[str]]:
    """Name the k-th record of a list in messages and check its id (an integer, unseen; >= 1
    with ``exact``).

    Returns:
        (its name, e.g. ``"image 3"``, or None when the record is not an object; its problems).
        A usable id is added to ``seen``.
    """
    rid = record.get("id") if isinstance(record, Mapping) else None
    where = (f"{kind} {rid}" if is_int(rid) else f"{kind} #{k}") + suffix
    if not isinstance(record, Mapping):
        return None, [f"{where}: not an object"]
    if not is_int(rid) or (exact and rid < 1):
        return where, [f"{where}: id {rid!r}: expected an integer" + (" >= 1" if exact else "")]
    if rid in seen:
        return where, [f"{where}: duplicate id"]
    seen.add(rid)
    return where, []


def annotation_field_problems(ann: Mapping) -> Iterator[str]:
    """Range problems of the extra annotation fields (SPEC's COCO conventions), when present."""
    if ann.get("iscrowd", 0) not in (0, 1) or isinstance(ann.get("iscrowd"), bool):
        yield f"iscrowd {ann.get('iscrowd')!r}: expected 0 or 1"
    for key in FRACTION_FIELDS:
        if key in ann and not (is_number(ann[key]) and 0.0 <= ann[key] <= 1.0):
            yield f"{key} {ann[key]!r}: expected a number in 0..1"
    if "truncated" in ann and not isinstance(ann["truncated"], bool):
        yield f"truncated {ann['truncated']!r}: expected true or false"
    bad = set()
    for key in ("depth_m", "width_m"):
        if key in ann and not (is_number(ann[key]) and ann[key] > 0):
            bad.add(key)
            yield f"{key} {ann[key]!r}: expected a number of metres > 0"
    for key in POINT_FIELDS:
        point = ann.get(key)
        if key in ann and not (isinstance(point, Sequence) and len(point) == 3 and all(map(is_number, point))
                               and point[2] > 0):
            bad.add(key)
            yield f"{key} {point!r}: expected [X, Y, Z] in metres with Z > 0 (in front of the camera)"
    if "depth_m" in ann and "location_3d" in ann and not bad & {"depth_m", "location_3d"}:
        depth, z = ann["depth_m"], ann["location_3d"][2]
        if abs(z - depth) > 1e-3 * max(1.0, depth):
            yield f"depth_m {depth} differs from the Z of location_3d {z}: expected the same depth"


def _is_box(bbox: Any) -> bool:
    return isinstance(bbox, Sequence) and len(bbox) == 4 and all(is_number(v) for v in bbox)


def _box_problem(bbox: Any) -> str | None:
    if not _is_box(bbox):
        return f"bbox {bbox!r}: expected [x, y, w, h] of finite numbers"
    if bbox[2] < 0 or bbox[3] < 0:
        return f"bbox {list(bbox)} has a negative width or height: expected [x, y, w, h] with w, h >= 0"
    return None


def _mask_problems(ann: Mapping, height: int, width: int, tolerance_px: float, exact: bool) -> Iterator[str]:
    """Segmentation, bbox and area of one annotation against its image's size."""
    segmentation = ann.get("segmentation")
    area = ann.get("area")
    if not exact:
        box_problem = _box_problem(ann.get("bbox"))
        if box_problem:
            yield box_problem
        if not is_number(area):
            yield f"area {area!r}: expected a finite number"
        if segmentation not in (None, [], {}):
            problem = segmentation_problem(segmentation, height, width)
            if problem:
                yield f"unusable segmentation: {problem}"
        return
    if segmentation is None:
        yield "no segmentation"
        return
    if isinstance(segmentation, list) and not segmentation:
        yield "empty segmentation (no polygon)"
        return
    problem = segmentation_problem(segmentation, height, width, tolerance_px)
    if problem:
        yield problem
        return
    mask = decode_segmentation(segmentation, height, width)
    pixels = int(np.count_nonzero(mask))
    if pixels == 0:
        yield "segmentation covers no pixel"
        return
    tight = mask_bbox_xywh(mask)
    bbox = ann.get("bbox")
    t = tolerance_px
    if not _is_box(bbox):
        yield f"bbox {bbox!r}: expected [x, y, w, h] of finite numbers"
    else:
        x, y, w, h = (float(v) for v in bbox)
        if w <= 0 or h <= 0:
            yield f"bbox {list(bbox)} has a non-positive width or height"
        elif x < -t or y < -t or x + w > width + t or y + h > height + t:
            yield f"bbox {list(bbox)} reaches outside the {width}x{height} image"
        if max(abs(a - b) for a, b in zip((x, y, x + w, y + h), (tight[0], tight[1], tight[0] + tight[2],
                                                                  tight[1] + tight[3]))) > t:
            yield f"bbox {list(bbox)} is not the mask's tight box {tight}"
    allowed = t * 2 * (tight[2] + tight[3])
    if not is_number(area):
        yield f"area {area!r}: expected a number"
    elif abs(float(area) - pixels) > allowed:
        yield f"area {area} differs from the mask's {pixels} pixels"


def result_problem(entry: Any, score_required: bool = True) -> str | None:
    """Why one entry of a COCO results list (``detect predict``'s output) is malformed, or None.

    Checked: an object with a ``bbox`` [x, y, w, h] of finite numbers (w, h >= 0), an integer
    ``category_id`` (and ``image_id``, when there is one), a finite ``score`` (optional unless ``score_required``), and a
    ``segmentation`` that is absent, null, polygons or RLE (its pixels are checked when it is
    decoded on its image: ``segmentation_to_rles``).
    """
    if not isinstance(entry, Mapping):
        return "expected an object with bbox, category_id, score"
    problem = _box_problem(entry.get("bbox"))
    if problem:
        return problem
    if not is_int(entry.get("category_id")):
        return f"category_id {entry.get('category_id')!r}: expected an integer"
    if "image_id" in entry and not is_int(entry["image_id"]):
        return f"image_id {entry['image_id']!r}: expected an integer"
    if ("score" in entry or score_required) and not is_number(entry.get("score")):
        return f"score {entry.get('score')!r}: expected a finite number"
    if not isinstance(entry.get("segmentation"), (Mapping, list, type(None))):
        return f"segmentation of type {type(entry['segmentation']).__name__}: expected polygons or RLE"
    return None
