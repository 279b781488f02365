"""COCO datasets shared by every synthloc package: ids, categories, annotations, file paths.

- Image, annotation and category ids start at 1; category ids follow sorted category names.
- ``bbox`` is ``[x, y, w, h]`` in pixels of the visible mask, ``area`` its pixel count.
- ``segmentation`` is polygons when they rasterise back exactly, otherwise compressed RLE
  (``synthloc.masks``, the codecs).
- Image ``file_name`` values are relative paths that never leave the images folder.

This module assembles datasets (ids, categories, annotations from masks) and finds their files;
the conventions' other homes: ``synthloc.boxes`` (box formats and conversions),
``synthloc.masks`` (segmentation codecs), ``synthloc.coco_schema`` (the checks ``load_dataset``
and ``synthgen validate`` run).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from synthloc.boxes import mask_bbox_xywh
from synthloc.coco_schema import check_file_name, dataset_problems
from synthloc.fileio import read_json
from synthloc.masks import mask_to_segmentation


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


def resolve_image_path(annotations_path: str | os.PathLike, file_name: str,
                       images_dir: str | os.PathLike | None = None) -> Path:
    """Where an image of a COCO file lives.

    Per docs/formats.md: against ``images_dir`` when given, else ``images/`` beside the annotations file,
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
