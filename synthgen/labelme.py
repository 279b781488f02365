"""LabelMe annotations to one COCO file: how hand-labelled real photos become a test set.

Each LabelMe JSON describes one image (``imagePath`` relative to the JSON; embedded
``imageData`` is not needed and not used). Shapes become instance masks:

- ``polygon`` (>= 3 points) and ``rectangle`` (two corners) are rasterised by pycocotools in
  COCO's pixel-corner convention (a point ``(x, y)`` is a pixel corner, as LabelMe's canvas
  places it); ``circle`` (centre and a point on the rim) takes the pixels whose centres lie
  inside; ``mask`` (LabelMe >= 5.3: a PNG of the shape's box) is used as drawn.
- Shapes with the same label and the same non-null ``group_id`` are one instance (their masks
  are united); every other shape is an instance of its own. ``line``, ``linestrip``, ``point``
  and ``points`` cover no area and are skipped with a warning.
- Each instance's mask then goes through ``synthloc.coco.annotation_from_mask``, so its
  polygons, bbox and area follow the project's COCO conventions exactly.

Categories are the labels sorted (ids 1..K) unless a category list is given. Images without
shapes are kept (negatives). ``file_name`` is the image's path relative to the images root,
by default the deepest folder that holds every image.
"""

from __future__ import annotations

import base64
import logging
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from synthloc import coco, fileio
from synthloc.coco_schema import check_file_name
from synthloc.masks import decode_segmentation

log = logging.getLogger(__name__)

AREA_SHAPES = ("polygon", "rectangle", "circle", "mask")
SKIPPED_SHAPES = ("line", "linestrip", "point", "points")


# --------------------------------------------------------------------------------- pure part
def _points(shape: Mapping, what: str) -> np.ndarray:
    try:
        points = np.asarray(shape.get("points"), dtype=np.float64)
    except (TypeError, ValueError):
        points = np.zeros((0,))
    if points.ndim != 2 or points.shape[1] != 2 or not np.isfinite(points).all():
        raise ValueError(f"{what}: 'points' {str(shape.get('points'))[:60]}: expected a list of [x, y] pairs")
    return points


def shape_mask(shape: Mapping, height: int, width: int, what: str = "shape") -> np.ndarray:
    """Rasterise one LabelMe shape of an area type onto an image of height x width.

    Args:
        shape: the LabelMe shape dict (``shape_type``, ``points``, and ``mask`` for masks).
        height, width: the image size in pixels.
        what: names the shape in error messages (file and shape index).

    Returns:
        (height, width) bool mask; parts outside the image are clipped.

    Raises:
        ValueError: an unknown shape type, or points that do not make the shape.
    """
    kind = shape.get("shape_type") or "polygon"
    if kind == "mask":
        return _mask_shape(shape, height, width, what)
    points = _points(shape, what)
    if kind == "polygon":
        if len(points) < 3:
            raise ValueError(f"{what}: polygon with {len(points)} points: expected at least 3")
        polygon = points
    elif kind == "rectangle":
        if len(points) != 2:
            raise ValueError(f"{what}: rectangle with {len(points)} points: expected 2 corners")
        (x0, y0), (x1, y1) = points.min(axis=0), points.max(axis=0)
        polygon = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])
    elif kind == "circle":
        if len(points) != 2:
            raise ValueError(f"{what}: circle with {len(points)} points: expected the centre and a rim point")
        (cx, cy), rim = points
        radius = float(np.hypot(*(rim - points[0])))
        ys, xs = np.mgrid[0:height, 0:width]
        return (xs + 0.5 - cx) ** 2 + (ys + 0.5 - cy) ** 2 <= radius ** 2
    else:
        raise ValueError(f"{what}: shape_type {kind!r}: expected one of {', '.join(AREA_SHAPES)}")
    return decode_segmentation([polygon.ravel().tolist()], height, width)


def _mask_shape(shape: Mapping, height: int, width: int, what: str) -> np.ndarray:
    points = _points(shape, what)
    data = shape.get("mask")
    try:
        raw = base64.b64decode(data, validate=True) if isinstance(data, str) else b""
        small = cv2.imdecode(np.frombuffer(raw, np.uint8), cv2.IMREAD_GRAYSCALE) if raw else None
    except ValueError:
        small = None
    if small is None or len(points) < 1:
        raise ValueError(f"{what}: mask shape without a decodable base64 PNG 'mask'")
    x0, y0 = (int(round(v)) for v in points.min(axis=0))
    mask = np.zeros((height, width), bool)
    sy0, sx0 = max(0, -y0), max(0, -x0)
    ty0, tx0 = max(0, y0), max(0, x0)
    h = min(small.shape[0] - sy0, height - ty0)
    w = min(small.shape[1] - sx0, width - tx0)
    if h > 0 and w > 0:
        mask[ty0:ty0 + h, tx0:tx0 + w] = small[sy0:sy0 + h, sx0:sx0 + w] > 0
    return mask


def instances(shapes: Sequence[Mapping], height: int, width: int, what: str = "LabelMe file") -> list[tuple[str, np.ndarray]]:
    """(label, mask) per instance of one image, in the order of each instance's first shape.

    Shapes sharing a label and a non-null ``group_id`` are united; area-less shapes are skipped
    (with a warning), as are shapes that cover no pixel of the image.

    Raises:
        ValueError: a shape without a label, of an unknown type, or with unusable points.
    """
    groups: dict[Any, tuple[str, np.ndarray]] = {}
    for k, shape in enumerate(shapes):
        where = f"{what}: shape {k}"
        if not isinstance(shape, Mapping):
            raise ValueError(f"{where}: expected an object with label, points, shape_type")
        label = shape.get("label")
        if not isinstance(label, str) or not label.strip():
            raise ValueError(f"{where}: label {label!r}: expected a non-empty string")
        label = label.strip()
        kind = shape.get("shape_type") or "polygon"
        if kind in SKIPPED_SHAPES:
            log.warning("%s (%s %r) covers no area and is skipped", where, kind, label)
            continue
        mask = shape_mask(shape, height, width, f"{where} ({label!r})")
        group = shape.get("group_id")
        key = (label, group) if group is not None else ("shape", k)
        if key in groups:
            groups[key] = (label, groups[key][1] | mask)
        else:
            groups[key] = (label, mask)
    result = []
    for label, mask in groups.values():
        if mask.any():
            result.append((label, mask))
        else:
            log.warning("%s: an instance of %r covers no pixel of the image and is skipped", what, label)
    return result


# ------------------------------------------------------------------------------------- files
def _read_labelme(path: Path) -> dict:
    data = fileio.read_json(path, "LabelMe file")
    if not isinstance(data, dict) or not isinstance(data.get("shapes"), list) or not isinstance(
            data.get("imagePath"), str):
        raise ValueError(f"{path} is not a LabelMe file: expected a JSON object with 'shapes' and 'imagePath'")
    return data


def convert_folder(labelme_dir: str | os.PathLike, out_path: str | os.PathLike | None = None,
                   categories: Sequence[str] | None = None, images_root: str | os.PathLike | None = None,
                   mask_format: str = "polygon") -> tuple[dict, Path]:
    """Convert every LabelMe JSON directly in a folder into one COCO dataset.

    Args:
        labelme_dir: folder of LabelMe ``*.json`` files (any other JSON there is an error,
            except ``out_path`` itself).
        out_path: the COCO file about to be written (skipped when found among the inputs).
        categories: the category names (ids 1..K in sorted order); by default the labels found.
            Given, a label outside it is an error, so real and synthetic sets share ids.
        images_root: folder that ``file_name`` is relative to; by default the deepest folder
            holding every image.
        mask_format: ``"polygon"`` or ``"rle"`` (see synthloc.masks).

    Returns:
        The COCO dataset and the images root its file names are relative to.

    Raises:
        FileNotFoundError: the folder or a referenced image is missing.
        ValueError: no LabelMe file, a malformed one, an unreadable image, an image whose size
            differs from the JSON's, an image outside ``images_root``, or an unlisted label.
    """
    folder = Path(labelme_dir)
    if not folder.is_dir():
        raise FileNotFoundError(f"--labelme folder {folder} does not exist or is not a folder")
    skip = Path(out_path).resolve() if out_path is not None else None
    files = sorted(p for p in folder.glob("*.json") if p.is_file() and p.resolve() != skip)
    if not files:
        raise ValueError(f"--labelme folder {folder} holds no LabelMe .json files")

    records = []
    for path in files:
        data = _read_labelme(path)
        image_path = (path.parent / data["imagePath"].replace("\\", "/")).resolve()
        if not image_path.is_file():
            raise FileNotFoundError(f"{path}: imagePath {data['imagePath']!r} -> {image_path} does not exist")
        width, height = fileio.read_image_size(image_path)  # upright, as LabelMe shows it and detect reads it
        stated = (data.get("imageHeight"), data.get("imageWidth"))
        if stated != (None, None) and stated != (height, width):
            raise ValueError(f"{path}: imageWidth x imageHeight {stated[1]}x{stated[0]} differs from {image_path}, "
                             f"which is {width}x{height}{fileio.orientation_note(image_path)}: expected the "
                             "size of the image the shapes were drawn on")
        records.append((path, image_path, height, width, instances(data["shapes"], height, width, str(path))))

    root = Path(images_root).resolve() if images_root is not None else Path(
        os.path.commonpath([str(image_path.parent) for _, image_path, *_ in records]))
    labels = sorted({label for *_, objects in records for label, _ in objects})
    names = sorted(set(categories)) if categories else labels
    unknown = sorted(set(labels) - set(names))
    if unknown:
        raise ValueError(f"labels {', '.join(map(repr, unknown))} are not in --categories {', '.join(names)}")
    cats = coco.categories_from_names(names)
    ids = {c["name"]: c["id"] for c in cats}
    dataset = coco.new_dataset(cats, info={"description": "hand-labelled images converted from LabelMe by "
                                                          "synthgen labelme2coco"})
    file_names: dict[str, Path] = {}
    for image_id, (path, image_path, height, width, objects) in enumerate(records, start=1):
        try:
            file_name = image_path.relative_to(root).as_posix()
        except ValueError:
            raise ValueError(f"{path}: image {image_path} lies outside the images root {root}: pass an "
                             "--images-root that holds every image") from None
        if file_name in file_names:
            raise ValueError(f"{path} and {file_names[file_name]} both describe image {file_name}")
        file_names[file_name] = path
        dataset["images"].append({"id": image_id, "file_name": check_file_name(file_name),
                                  "width": width, "height": height, "labelme_file": path.name})
        for label, mask in objects:
            dataset["annotations"].append(coco.annotation_from_mask(
                mask, annotation_id=len(dataset["annotations"]) + 1, image_id=image_id, category_id=ids[label],
                mask_format=mask_format))
    return dataset, root
