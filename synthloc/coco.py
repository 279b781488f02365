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

import json
import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path, PurePosixPath, PureWindowsPath
from typing import Any

import cv2
import numpy as np
from pycocotools import mask as mask_utils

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
    """pycocotools RLE objects (``counts`` as bytes) for a COCO segmentation; see decode."""
    if isinstance(segmentation, Mapping):
        if "counts" not in segmentation or "size" not in segmentation:
            raise ValueError("RLE segmentation needs 'counts' and 'size'")
        size = [int(v) for v in segmentation["size"]]
        if size != [int(height), int(width)]:
            raise ValueError(f"RLE size {size} does not match the image size [{height}, {width}]")
        counts = segmentation["counts"]
        if isinstance(counts, list):
            return [mask_utils.frPyObjects(dict(segmentation), height, width)]
        if isinstance(counts, str):
            counts = counts.encode("ascii")
        if not isinstance(counts, bytes):
            raise ValueError("RLE 'counts' must be a str, bytes or a list of ints")
        return [{"size": size, "counts": counts}]
    if isinstance(segmentation, Sequence) and not isinstance(segmentation, (str, bytes)):
        try:
            polygons = [np.asarray(p, dtype=np.float64).ravel() for p in segmentation]
        except (TypeError, ValueError):
            raise ValueError("polygon segmentation must be lists of numbers [x0, y0, x1, y1, ...]") from None
        for p in polygons:
            if len(p) < 6 or len(p) % 2:
                raise ValueError(f"polygon with {len(p)} coordinates: need an even number >= 6")
            if not np.isfinite(p).all():
                raise ValueError("polygon with a NaN or infinite coordinate")
        # pycocotools walks every upsampled pixel between vertices: a stray 1e9 would take all
        # memory. Clipping to a band around the image keeps the rasterised pixels unchanged.
        limit = 2.0 * max(height, width) + 2.0
        polygons = [np.clip(p, -limit, limit).tolist() for p in polygons]
        return mask_utils.frPyObjects(polygons, height, width) if polygons else []
    raise ValueError(f"segmentation of type {type(segmentation).__name__}: expected polygons or RLE")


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
    """Read a COCO file and check the structure every consumer relies on.

    Checks: a JSON object with ``images``, ``annotations`` and ``categories`` lists; images
    with an int ``id``, ``file_name`` (not escaping the images folder), ``width``/``height``;
    annotations pointing at existing images and categories. Values are checked in depth by
    ``synthgen validate``.

    Raises:
        FileNotFoundError: no such file.
        ValueError: not JSON, or not a COCO dataset; the message names the file and the problem.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"COCO file {path} does not exist")
    try:
        with open(path, encoding="utf-8") as f:
            data = json.load(f)
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise ValueError(f"{path} is not valid JSON ({e}): expected a COCO annotations file") from None
    if not isinstance(data, dict):
        raise ValueError(f"{path}: expected a JSON object with images, annotations, categories")
    for key in ("images", "annotations", "categories"):
        if not isinstance(data.get(key), list):
            raise ValueError(f"{path}: missing or non-list {key!r}: expected a COCO annotations file")
    image_ids = set()
    for image in data["images"]:
        if not isinstance(image, dict) or not isinstance(image.get("id"), int):
            raise ValueError(f"{path}: image record {str(image)[:80]} needs an integer 'id'")
        for key in ("width", "height"):
            if not isinstance(image.get(key), int) or image[key] <= 0:
                raise ValueError(f"{path}: image {image['id']} needs a positive integer {key!r}")
        try:
            check_file_name(image.get("file_name"))
        except ValueError as e:
            raise ValueError(f"{path}: {e}") from None
        image_ids.add(image["id"])
    category_ids = set()
    for category in data["categories"]:
        if not isinstance(category, dict) or not isinstance(category.get("id"), int) \
                or not isinstance(category.get("name"), str):
            raise ValueError(f"{path}: category {str(category)[:80]} needs an integer 'id' and a 'name'")
        category_ids.add(category["id"])
    for ann in data["annotations"]:
        if not isinstance(ann, dict):
            raise ValueError(f"{path}: annotation {str(ann)[:80]} is not an object")
        bbox = ann.get("bbox")
        if not (isinstance(bbox, list) and len(bbox) == 4
                and all(isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
                        for v in bbox)):
            raise ValueError(f"{path}: annotation {ann.get('id')} needs a 'bbox' of 4 finite numbers [x, y, w, h]")
        area = ann.get("area")
        if not isinstance(area, (int, float)) or isinstance(area, bool) or not math.isfinite(area):
            raise ValueError(f"{path}: annotation {ann.get('id')} needs a finite number 'area'")
        if ann.get("image_id") not in image_ids:
            raise ValueError(f"{path}: annotation {ann.get('id')} refers to unknown image {ann.get('image_id')}")
        if ann.get("category_id") not in category_ids:
            raise ValueError(
                f"{path}: annotation {ann.get('id')} refers to unknown category {ann.get('category_id')}")
    return data


def annotations_by_image(dataset: dict) -> dict[int, list[dict]]:
    """Annotations grouped by image id (every image present, negatives with [])."""
    grouped: dict[int, list[dict]] = {image["id"]: [] for image in dataset["images"]}
    for ann in dataset["annotations"]:
        grouped.setdefault(ann["image_id"], []).append(ann)
    return grouped
