"""Checks of a COCO instance-segmentation file against the project's COCO conventions.

``check_dataset`` is pure (a parsed JSON value in, a list of problems out); ``check_image_files``
looks at the referenced images; ``validate_file`` does both for a file. Each problem is one line
that names the record it is about (``image 3``, ``annotation 12 (image 3)``, ``category 2``).

Checked: top-level lists; ids integers from 1 and unique (images, annotations, categories);
category names; image ``file_name`` relative, not escaping the images folder, unique; positive
integer width/height; annotations pointing at existing images and categories; a non-empty,
well-formed segmentation (polygons with an even number >= 6 of finite coordinates inside the
image, compressed or uncompressed RLE of the image's size whose runs add up to height x width);
``bbox`` inside the image and equal to the tight box of the rasterised mask; ``area`` equal to
its pixel count; ``iscrowd`` 0/1; the extra fields' ranges (``visible_fraction``,
``occluded_fraction`` in 0..1, ``truncated`` boolean; stereo ``depth_m`` and ``width_m`` > 0,
``location_3d`` and ``base_3d`` three numbers in front of the camera, ``depth_m`` the Z of
``location_3d``); referenced image files that exist, decode, and have the recorded size, and
for stereo records the right view and the disparity PFM (``right/`` and ``disparity/`` beside
``images/``), of the image's size.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from synthloc import coco, fileio

from .output import DISPARITY_DIR, RIGHT_DIR

FRACTION_FIELDS = ("visible_fraction", "occluded_fraction")
# Stereo image fields and the folder beside images/ their files live in (synthgen generate --stereo).
STEREO_FOLDERS = {"right_file_name": RIGHT_DIR, "disparity_file_name": DISPARITY_DIR}
POINT_FIELDS = ("location_3d", "base_3d")


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def rle_run_lengths(counts: str | bytes) -> list[int]:
    """Run lengths of a compressed COCO RLE string (the inverse of pycocotools' encoding).

    pycocotools decodes a corrupt string into garbage without complaint, so validation reads
    the runs itself.

    Raises:
        ValueError: a character outside the RLE alphabet, a truncated run, or a negative run.
    """
    data = counts.encode("ascii", "replace") if isinstance(counts, str) else bytes(counts)
    runs: list[int] = []
    p = 0
    while p < len(data):
        value, k, more = 0, 0, True
        while more:
            if p >= len(data):
                raise ValueError("truncated RLE counts")
            c = data[p] - 48
            if not 0 <= c < 64:
                raise ValueError(f"RLE counts hold {chr(data[p])!r}, outside the RLE alphabet '0'..'o'")
            value |= (c & 0x1F) << (5 * k)
            more = bool(c & 0x20)
            p += 1
            k += 1
            if not more and c & 0x10:
                value |= -1 << (5 * k)
        if len(runs) > 2:
            value += runs[-2]
        if value < 0:
            raise ValueError(f"RLE run {len(runs)} is negative ({value})")
        runs.append(value)
    return runs


def rle_problem(segmentation: Mapping, height: int, width: int) -> str | None:
    """Why an RLE segmentation (compressed or not) is malformed for an image of height x width, or None."""
    size = segmentation.get("size")
    counts = segmentation.get("counts")
    if not (isinstance(size, Sequence) and len(size) == 2 and all(_is_int(v) for v in size)):
        return f"RLE 'size' {size!r}: expected [height, width]"
    if list(size) != [height, width]:
        return f"RLE size {list(size)} does not match the image's [height, width] [{height}, {width}]"
    if isinstance(counts, list):
        if not all(_is_int(c) and c >= 0 for c in counts):
            return "uncompressed RLE 'counts' must be non-negative integers"
        runs = counts
    elif isinstance(counts, (str, bytes)):
        try:
            runs = rle_run_lengths(counts)
        except ValueError as e:
            return f"RLE counts are corrupt: {e}"
    else:
        return f"RLE 'counts' of type {type(counts).__name__}: expected a str or a list of ints"
    if sum(runs) != height * width:
        return f"RLE runs cover {sum(runs)} pixels, the image has {height} x {width} = {height * width}"
    return None


def decode_checked(segmentation: Any, height: int, width: int) -> np.ndarray:
    """``synthloc.coco.decode_segmentation`` that refuses corrupt RLE instead of drawing garbage.

    Returns:
        (height, width) bool mask.

    Raises:
        ValueError: a malformed segmentation (RLE whose runs do not cover the image, corrupt
            counts, a size other than the image's, bad polygons).
    """
    if isinstance(segmentation, Mapping):
        problem = rle_problem(segmentation, height, width)
        if problem:
            raise ValueError(problem)
    return coco.decode_segmentation(segmentation, height, width)


def _segmentation_problem(segmentation: Any, height: int, width: int, tolerance_px: float) -> str | None:
    """Why a segmentation is malformed for an image of height x width, or None."""
    if isinstance(segmentation, Mapping):
        return rle_problem(segmentation, height, width)
    if isinstance(segmentation, Sequence) and not isinstance(segmentation, (str, bytes)):
        if not segmentation:
            return "empty segmentation (no polygon)"
        for k, polygon in enumerate(segmentation):
            if not isinstance(polygon, Sequence) or isinstance(polygon, (str, bytes)):
                return f"polygon {k} is not a list of coordinates"
            if len(polygon) < 6 or len(polygon) % 2:
                return f"polygon {k} has {len(polygon)} coordinates: expected an even number >= 6"
            if not all(_is_number(v) for v in polygon):
                return f"polygon {k} holds a non-numeric or non-finite coordinate"
            xs, ys = np.asarray(polygon[0::2], float), np.asarray(polygon[1::2], float)
            t = tolerance_px
            if xs.min() < -t or ys.min() < -t or xs.max() > width + t or ys.max() > height + t:
                return (f"polygon {k} reaches outside the {width}x{height} image "
                        f"(x {xs.min():g}..{xs.max():g}, y {ys.min():g}..{ys.max():g})")
        return None
    return f"segmentation of type {type(segmentation).__name__}: expected polygons or RLE"


def check_dataset(dataset: Any, tolerance_px: float = 0.0) -> list[str]:
    """Every convention problem of a parsed COCO dataset (no file access).

    Args:
        dataset: the parsed JSON value.
        tolerance_px: accepted deviation of bbox coordinates from the mask's tight box and of
            polygon points outside the image, in pixels; ``area`` may then differ from the
            mask's pixel count by ``tolerance_px`` x the box perimeter. 0 (exact) for synthgen
            output; about 1 for files whose boxes come from float polygons.

    Returns:
        Problem lines, empty when the dataset is valid.
    """
    if not isinstance(dataset, Mapping):
        return [f"top level is a JSON {type(dataset).__name__}: expected an object with images, annotations, "
                "categories"]
    problems = [f"missing or non-list {key!r}" for key in ("images", "annotations", "categories")
                if not isinstance(dataset.get(key), list)]
    if problems:
        return problems

    categories: set[int] = set()
    names: set[str] = set()
    for k, category in enumerate(dataset["categories"]):
        where, _ = _check_record("category", k, category, categories, problems)
        if where is None:
            continue
        name = category.get("name")
        if not isinstance(name, str) or not name:
            problems.append(f"{where}: name {name!r}: expected a non-empty string")
        elif name in names:
            problems.append(f"{where}: duplicate name {name!r}")
        else:
            names.add(name)

    images: dict[int, tuple[int, int]] = {}  # id -> (height, width) of the usable records
    image_ids: set[int] = set()
    file_names: dict[str, int] = {}
    for k, image in enumerate(dataset["images"]):
        where, id_ok = _check_record("image", k, image, image_ids, problems)
        if where is None:
            continue
        width, height = image.get("width"), image.get("height")
        size_ok = _is_int(width) and _is_int(height) and width > 0 and height > 0
        if not size_ok:
            problems.append(f"{where}: width/height {width!r}x{height!r}: expected positive integers")
        file_name = image.get("file_name")
        try:
            coco.check_file_name(file_name)
            if file_name in file_names:
                problems.append(f"{where}: file_name {file_name!r} is also used by image {file_names[file_name]}")
            file_names[file_name] = image.get("id")
        except ValueError as e:
            problems.append(f"{where}: {e}")
        problems.extend(f"{where}: {p}" for p in _stereo_name_problems(image))
        if id_ok and size_ok:
            images[image["id"]] = (height, width)

    annotation_ids: set[int] = set()
    for k, ann in enumerate(dataset["annotations"]):
        iid = ann.get("image_id") if isinstance(ann, Mapping) else None
        where, _ = _check_record("annotation", k, ann, annotation_ids, problems, f" (image {iid})")
        if where is None:
            continue
        if ann.get("category_id") not in categories:
            problems.append(f"{where}: category_id {ann.get('category_id')!r} is not a listed category")
        problems.extend(f"{where}: {p}" for p in _fields_problems(ann))
        if iid not in images:
            problems.append(f"{where}: image_id {iid!r} is not a listed image")
            continue
        problems.extend(f"{where}: {p}" for p in _mask_problems(ann, *images[iid], tolerance_px))
    return problems


def _check_record(kind: str, k: int, record: Any, seen: set[int], problems: list[str],
                  suffix: str = "") -> tuple[str | None, bool]:
    """Name the k-th record of a list in messages and check its id (an integer >= 1, unseen).

    Returns:
        (its name, e.g. ``"image 3"``, or None when the record is not an object; whether its id
        is usable, in which case it is added to ``seen``). Problems go to ``problems``.
    """
    rid = record.get("id") if isinstance(record, Mapping) else None
    where = (f"{kind} {rid}" if _is_int(rid) else f"{kind} #{k}") + suffix
    if not isinstance(record, Mapping):
        problems.append(f"{where}: not an object")
        return None, False
    if not _is_int(rid) or rid < 1:
        problems.append(f"{where}: id {rid!r}: expected an integer >= 1")
        return where, False
    if rid in seen:
        problems.append(f"{where}: duplicate id")
        return where, False
    seen.add(rid)
    return where, True


def _stereo_name_problem(key: str, file_name: Any) -> str | None:
    """Why a ``right_file_name``/``disparity_file_name`` value is unusable, or None."""
    try:
        coco.check_file_name(file_name)
    except ValueError:
        return f"{key} {file_name!r}: expected a relative path inside {STEREO_FOLDERS[key]}/ without '..'"
    if key == "disparity_file_name" and not file_name.lower().endswith(".pfm"):
        return f"{key} {file_name!r}: expected a .pfm file"
    return None


def _stereo_name_problems(image: Mapping) -> Iterable[str]:
    return [problem for key in STEREO_FOLDERS if key in image
            for problem in [_stereo_name_problem(key, image[key])] if problem]


def _fields_problems(ann: Mapping) -> Iterable[str]:
    if ann.get("iscrowd", 0) not in (0, 1) or isinstance(ann.get("iscrowd"), bool):
        yield f"iscrowd {ann.get('iscrowd')!r}: expected 0 or 1"
    for key in FRACTION_FIELDS:
        if key in ann and not (_is_number(ann[key]) and 0.0 <= ann[key] <= 1.0):
            yield f"{key} {ann[key]!r}: expected a number in 0..1"
    if "truncated" in ann and not isinstance(ann["truncated"], bool):
        yield f"truncated {ann['truncated']!r}: expected true or false"
    bad = set()
    for key in ("depth_m", "width_m"):
        if key in ann and not (_is_number(ann[key]) and ann[key] > 0):
            bad.add(key)
            yield f"{key} {ann[key]!r}: expected a number of metres > 0"
    for key in POINT_FIELDS:
        point = ann.get(key)
        if key in ann and not (isinstance(point, Sequence) and len(point) == 3 and all(map(_is_number, point))
                               and point[2] > 0):
            bad.add(key)
            yield f"{key} {point!r}: expected [X, Y, Z] in metres with Z > 0 (in front of the camera)"
    if "depth_m" in ann and "location_3d" in ann and not bad & {"depth_m", "location_3d"}:
        depth, z = ann["depth_m"], ann["location_3d"][2]
        if abs(z - depth) > 1e-3 * max(1.0, depth):
            yield f"depth_m {depth} differs from the Z of location_3d {z}: expected the same depth"


def _mask_problems(ann: Mapping, height: int, width: int, tolerance_px: float) -> Iterable[str]:
    """Segmentation, bbox and area of one annotation against its image's size."""
    segmentation = ann.get("segmentation")
    if segmentation is None:
        yield "no segmentation"
        return
    problem = _segmentation_problem(segmentation, height, width, tolerance_px)
    if problem:
        yield problem
        return
    mask = coco.decode_segmentation(segmentation, height, width)
    pixels = int(np.count_nonzero(mask))
    if pixels == 0:
        yield "segmentation covers no pixel"
        return
    tight = coco.mask_bbox_xywh(mask)
    bbox = ann.get("bbox")
    t = tolerance_px
    if not (isinstance(bbox, Sequence) and len(bbox) == 4 and all(_is_number(v) for v in bbox)):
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
    area = ann.get("area")
    allowed = t * 2 * (tight[2] + tight[3])
    if not _is_number(area):
        yield f"area {area!r}: expected a number"
    elif abs(float(area) - pixels) > allowed:
        yield f"area {area} differs from the mask's {pixels} pixels"


def read_dataset_image(annotations_path: str | os.PathLike, image: Mapping,
                       images_dir: str | os.PathLike | None = None) -> np.ndarray:
    """Read the image of a COCO image record and check it has the recorded size.

    Args:
        annotations_path: the COCO file; the image resolves as SPEC says (``images_dir``, else
            ``images/`` beside the file, else its folder).
        image: the record (``file_name``, ``width``, ``height``).
        images_dir: the images folder, when given.

    Returns:
        (H, W, 3) uint8 BGR image.

    Raises:
        FileNotFoundError: the file is missing.
        ValueError: the name escapes the images folder, the file does not decode, or its size
            differs from the record's (each message names the file).
    """
    path = coco.resolve_image_path(annotations_path, image.get("file_name"), images_dir)
    pixels = fileio.read_image(path)
    if pixels.shape[:2] != (image.get("height"), image.get("width")):
        raise ValueError(f"image {path} is {pixels.shape[1]}x{pixels.shape[0]}{fileio.orientation_note(path)} "
                         f"but {annotations_path} says {image.get('width')}x{image.get('height')}")
    return pixels


def resolve_stereo_path(annotations_path: str | os.PathLike, key: str, file_name: str,
                        images_dir: str | os.PathLike | None = None) -> Path:
    """Where the right view or disparity of a stereo image record lives.

    ``right_file_name`` resolves in ``right/`` and ``disparity_file_name`` in ``disparity/``,
    folders beside ``images/`` as ``synthgen generate --stereo`` writes them: beside
    ``images_dir`` when given, else beside the annotations file.

    Raises:
        ValueError: the name escapes its folder (or a disparity name is not a .pfm).
        FileNotFoundError: no candidate exists (the message lists where it looked).
    """
    problem = _stereo_name_problem(key, file_name)
    if problem:
        raise ValueError(problem)
    roots = ([Path(images_dir).parent] if images_dir is not None else []) + [Path(annotations_path).parent]
    candidates = list(dict.fromkeys(root / STEREO_FOLDERS[key] / file_name for root in roots))
    for candidate in candidates:
        if candidate.is_file():
            return candidate
    raise FileNotFoundError(f"{key} {file_name!r} of {annotations_path} not found (looked at "
                            f"{', '.join(map(str, candidates))})")


def _stereo_file_problem(annotations_path: str | os.PathLike, image: Mapping, key: str,
                         images_dir: str | os.PathLike | None) -> str | None:
    """Why the right view or disparity file of an image record is unusable, or None (an unusable
    name is left to ``check_dataset``)."""
    if _stereo_name_problem(key, image[key]):
        return None
    try:
        path = resolve_stereo_path(annotations_path, key, image[key], images_dir)
        if key == "right_file_name":
            shape = fileio.read_image_size(path)[::-1]  # (height, width), as the PFM's
        else:
            shape = fileio.read_pfm(path).shape
    except (ValueError, FileNotFoundError) as e:
        return str(e)
    if shape != (image.get("height"), image.get("width")):
        size = f"{shape[1]}x{shape[0]}" if len(shape) == 2 else f"of shape {shape} (3 channels)"
        return f"{key} {path} is {size} but {annotations_path} says {image.get('width')}x{image.get('height')}"
    return None


def check_image_files(dataset: Mapping, annotations_path: str | os.PathLike,
                      images_dir: str | os.PathLike | None = None,
                      progress: Callable[[Iterable], Iterable] = lambda it: it) -> list[str]:
    """Problems of the referenced files: missing, undecodable, or of another size.

    Checks each image and, for stereo records, its right view and its disparity PFM (see
    ``resolve_stereo_path``). Records with an unusable ``file_name`` are left to
    ``check_dataset``.
    """
    problems = []
    for image in progress(dataset.get("images", [])):
        if not isinstance(image, Mapping):
            continue
        try:
            coco.check_file_name(image.get("file_name"))
        except ValueError:
            continue
        try:
            read_dataset_image(annotations_path, image, images_dir)
        except (ValueError, FileNotFoundError) as e:
            problems.append(f"image {image.get('id')!r}: {e}")
        for key in STEREO_FOLDERS:
            problem = _stereo_file_problem(annotations_path, image, key, images_dir) if key in image else None
            if problem:
                problems.append(f"image {image.get('id')!r}: {problem}")
    return problems


def validate_file(path: str | os.PathLike, images_dir: str | os.PathLike | None = None,
                  tolerance_px: float = 0.0, check_images: bool = True,
                  progress: Callable[[Iterable], Iterable] = lambda it: it) -> tuple[Any, list[str]]:
    """Read a COCO file and list its problems (conventions first, then image files).

    Raises:
        FileNotFoundError: no such file, or ``images_dir`` is not a folder.
        ValueError: the file is not JSON.
    """
    if images_dir is not None and not Path(images_dir).is_dir():
        raise FileNotFoundError(f"--images {images_dir} does not exist or is not a folder")
    dataset = fileio.read_json(path, "COCO file")
    problems = check_dataset(dataset, tolerance_px)
    if check_images and isinstance(dataset, Mapping) and isinstance(dataset.get("images"), list):
        problems += check_image_files(dataset, path, images_dir, progress)
    return dataset, problems


def summary(dataset: Any, problems: Sequence[str]) -> str:
    """One line: what the dataset holds, and OK or the number of problems."""
    if isinstance(dataset, Mapping) and all(isinstance(dataset.get(k), list)
                                            for k in ("images", "annotations", "categories")):
        annotated = {a.get("image_id") for a in dataset["annotations"] if isinstance(a, Mapping)}
        negatives = sum(1 for i in dataset["images"] if isinstance(i, Mapping) and i.get("id") not in annotated)
        held = (f"{len(dataset['images'])} images ({negatives} without annotations), "
                f"{len(dataset['annotations'])} annotations, {len(dataset['categories'])} categories")
    else:
        held = "not a COCO dataset"
    if not problems:
        return f"OK: {held}"
    return f"{len(problems)} problem{'s' * (len(problems) != 1)} in {held}"
