"""results.json (``stereo localize``'s output, docs/formats.md field order) and the ground truth
``eval-localization`` compares it with."""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from typing import Any

import numpy as np

from synthloc import coco
from synthloc.boxes import boxes_xyxy_to_xywh
from synthloc.coco_schema import POINT_FIELDS, annotation_field_problems, result_problem
from synthloc.detections import Detections
from synthloc.fileio import read_json, write_json_atomic
from synthloc.json_values import is_number

from ..localize import DEPTH_SOURCES, Localization
from .detections import check_depth


def _finite(value: float, digits: int) -> float | None:
    return round(float(value), digits) if math.isfinite(value) else None


def _point(values: np.ndarray) -> list[float] | None:
    return [round(float(v), 4) for v in values] if np.all(np.isfinite(values)) else None


def image_results(file_name: str, width: int, height: int, detections: Detections, localization: Localization) -> dict:
    """One image's record of results.json (docs/formats.md field order, then ``diameter_status``, the stereo
    measurement's own ``stereo_status``, the detection's ``depth_mono_m`` and ``depth_ground_m``
    and ``ground_status``; NaN becomes null)."""
    records = []
    boxes = boxes_xyxy_to_xywh(detections.boxes_xyxy)
    for k in range(len(detections)):
        records.append({
            "category_id": int(detections.category_ids[k]),
            "category": detections.categories[k],
            "score": round(float(detections.scores[k]), 5),
            "bbox": [round(float(v), 2) for v in boxes[k]],
            "segmentation": detections.coco_segmentation(k),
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
            problem = result_problem(det, score_required=False)
            if problem:
                raise ValueError(f"{where}: {problem}")
            for key in POINT_FIELDS:
                value = det.get(key)
                if value is not None and not (isinstance(value, list) and len(value) == 3
                                              and all(map(is_number, value))):
                    raise ValueError(f"{where}: {key} {value!r}: expected [X, Y, Z] in metres or null")
            if det.get("diameter_m") is not None and not is_number(det["diameter_m"]):
                raise ValueError(f"{where}: diameter_m {det['diameter_m']!r}: expected metres or null")
            for key in ("depth_mono_m", "depth_ground_m"):
                check_depth(det, key, where)
            if det.get("depth_source") not in (None, *DEPTH_SOURCES):
                raise ValueError(f"{where}: depth_source {det['depth_source']!r}: expected one of "
                                 f"{', '.join(DEPTH_SOURCES)} or null")
    return images


def read_localization_gt(path: str | os.PathLike) -> dict:
    """A synthgen ``--stereo`` COCO file, checked for the 3D fields eval-localization needs
    (``synthloc.coco_schema``'s rules for ``depth_m``, ``location_3d``, ``base_3d``, ``width_m``).

    Raises:
        FileNotFoundError, ValueError: not COCO, an annotation without ``depth_m``, or a 3D
            field out of range.
    """
    dataset = coco.load_dataset(path)
    for ann in dataset["annotations"]:
        if "depth_m" not in ann:
            raise ValueError(f"{path}: annotation {ann.get('id')} has no depth_m: expected a synthgen --stereo "
                             "annotations file (depth_m, location_3d, base_3d per annotation)")
        problem = next(iter(annotation_field_problems(ann)), None)
        if problem:
            raise ValueError(f"{path}: annotation {ann.get('id')}: {problem}")
    return dataset
