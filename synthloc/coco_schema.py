"""The one validator of COCO files (structure and this project's conventions).

``synthloc.coco.load_dataset`` stops at the first problem of ``dataset_problems``, ``synthgen
validate`` lists them all, the results readers (detect eval, stereo localize) check entries with
``result_problem``. Every problem is one line that names its record. Segmentations are checked by
their codec's ``synthloc.masks.segmentation_problem``; image file names here (``check_file_name``).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from pathlib import PurePosixPath, PureWindowsPath
from typing import Any

import numpy as np

from synthloc.boxes import mask_bbox_xywh
from synthloc.json_values import is_int, is_number
from synthloc.masks import decode_segmentation, segmentation_problem

FRACTION_FIELDS = ("visible_fraction", "occluded_fraction")
POINT_FIELDS = ("location_3d", "base_3d")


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

    categories: set[int] = set()  # the usable ids
    yield from _category_problems(dataset["categories"], exact, categories)
    images: dict[int, tuple[int, int]] = {}  # id -> (height, width) of the usable records
    yield from _image_problems(dataset["images"], exact, image_problems, images)
    yield from _annotation_problems(dataset["annotations"], categories, images, tolerance_px, exact)


def _category_problems(records: list, exact: bool, categories: set[int]) -> Iterator[str]:
    """Problems of the categories list; the usable ids are added to ``categories``."""
    names: set[str] = set()
    for k, category in enumerate(records):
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


def _image_problems(records: list, exact: bool, image_problems: Callable[[Mapping], Iterable[str]] | None,
                    images: dict[int, tuple[int, int]]) -> Iterator[str]:
    """Problems of the images list; each usable record's (height, width) is added to ``images``."""
    image_ids: set[int] = set()
    file_names: dict[str, int] = {}
    for k, image in enumerate(records):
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


def _annotation_problems(records: list, categories: set[int], images: dict[int, tuple[int, int]],
                         tolerance_px: float, exact: bool) -> Iterator[str]:
    """Problems of the annotations list against the usable categories and images."""
    annotation_ids: set[int] = set()
    for k, ann in enumerate(records):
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
    """Range problems of the extra annotation fields (docs/formats.md's COCO conventions), when present."""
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
