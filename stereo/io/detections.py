"""Detections files: a ``detect predict`` results list, checked, named and grouped by left image,
and one image's entries as ``synthloc.detections.Detections`` arrays."""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from synthloc.boxes import boxes_xywh_to_xyxy
from synthloc.coco_schema import result_problem
from synthloc.detections import Detections
from synthloc.fileio import read_json
from synthloc.json_values import is_number
from synthloc.masks import decode_segmentation


def check_depth(entry: dict, key: str, where: str) -> None:
    value = entry.get(key)
    if value is not None and not (is_number(value) and value > 0):
        raise ValueError(f"{where}: {key} {value!r}: expected a depth in metres (> 0) or null")


def read_detections(path: str | os.PathLike) -> list[dict]:
    """Read a ``detect predict`` results list and check every entry's fields.

    Each entry needs ``file_name`` (matched by basename), ``bbox`` [x, y, w, h] and
    ``category_id``; ``score`` defaults to 1, ``segmentation`` (RLE or polygons) is optional
    (its pixels are checked against the image in ``detections_from_entries``), ``category`` (a
    name) is passed through, ``depth_mono_m`` (a depth head's depth, metres) is optional. The
    entry checks are ``synthloc.coco_schema.result_problem``'s, the ones ``detect eval --predictions``
    makes.

    Raises:
        FileNotFoundError, ValueError: naming the file and the entry.
    """
    data = read_json(path, what="detections file")
    if not isinstance(data, list):
        raise ValueError(f"detections file {path}: expected a JSON list of detections (detect predict's output)")
    for k, entry in enumerate(data):
        where = f"detections file {path}, entry {k}"
        problem = result_problem(entry, score_required=False)
        if problem:
            raise ValueError(f"{where}: {problem}")
        if not isinstance(entry.get("file_name"), str) or not entry["file_name"]:
            raise ValueError(f"{where}: needs a 'file_name' (the left image it belongs to)")
        if entry.get("category") is not None and not isinstance(entry["category"], str):
            raise ValueError(f"{where}: category {entry['category']!r}: expected a name (a string)")
        check_depth(entry, "depth_mono_m", where)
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
    boxes = boxes_xywh_to_xyxy(boxes_xywh)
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
                masks[k] = decode_segmentation(entries[k]["segmentation"], height, width)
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
