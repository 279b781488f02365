"""A preview grid of a COCO dataset: some images with their masks, boxes and category names.

``pick_images`` and ``draw_annotations`` are pure; ``preview_grid`` reads the images. Each image
is shrunk to its grid cell before drawing, so labels stay readable whatever the image size;
every instance gets its own colour (synthloc.draw), so touching or occluding objects of one
category stay apart, and each caption names the file and its object count. A stereo dataset
can be shown as rows of left view, right view and disparity.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Iterable, Mapping, Sequence

import cv2
import numpy as np

from synthgen.validate import STEREO_FOLDERS, read_dataset_image, resolve_stereo_path
from synthloc import coco, fileio
from synthloc.boxes import boxes_xywh_to_xyxy
from synthloc.draw import colormap_bgr, draw_instances, image_grid
from synthloc.masks import decode_segmentation

CELL_WIDTH_PX = 400
MAX_IMAGES = 400  # a 20 x 20 grid of 400 px cells: 8000 px wide


def pick_images(dataset: Mapping, num: int, seed: int = 0) -> list[dict]:
    """``num`` image records chosen at random (by ``seed``), in id order; all when fewer.

    Raises:
        ValueError: ``num`` outside 1..MAX_IMAGES, a negative ``seed``, or no images.
    """
    if not 1 <= num <= MAX_IMAGES:
        raise ValueError(f"--num {num}: expected 1..{MAX_IMAGES} images (a grid of more would not fit in memory "
                         "or on a screen)")
    if seed < 0:
        raise ValueError(f"--seed {seed}: expected an integer >= 0")
    images = sorted(dataset["images"], key=lambda image: image["id"])
    if not images:
        raise ValueError("the dataset has no images to preview")
    if num >= len(images):
        return images
    chosen = np.random.default_rng(seed).choice(len(images), size=num, replace=False)
    return [images[i] for i in sorted(chosen)]


def draw_annotations(image_bgr: np.ndarray, annotations: Sequence[Mapping], category_names: Mapping[int, str],
                     size_wh: tuple[int, int] | None = None) -> np.ndarray:
    """Draw the annotations of one image, optionally shrunk to ``size_wh`` first.

    Args:
        image_bgr: (H, W, 3) uint8 image the annotations belong to.
        annotations: its COCO annotations (segmentation, bbox, category_id).
        category_names: category id -> name.
        size_wh: (width, height) to resize to before drawing; masks and boxes follow.

    Returns:
        (h, w, 3) uint8 BGR image with masks, boxes and "name" labels.

    Raises:
        ValueError: a segmentation that cannot be rasterised, corrupt RLE included (the message
            names the annotation).
    """
    h, w = image_bgr.shape[:2]
    out_w, out_h = size_wh or (w, h)
    sx, sy = out_w / w, out_h / h
    small = image_bgr if (out_w, out_h) == (w, h) else cv2.resize(image_bgr, (out_w, out_h), interpolation=cv2.INTER_AREA)
    masks, labels = [], []
    for ann in annotations:
        try:
            mask = decode_segmentation(ann["segmentation"], h, w)
        except (ValueError, KeyError, TypeError) as e:
            raise ValueError(f"annotation {ann.get('id')} (image {ann.get('image_id')}): cannot draw its "
                             f"segmentation ({e})") from None
        if (out_w, out_h) != (w, h):
            mask = cv2.resize(mask.astype(np.uint8), (out_w, out_h), interpolation=cv2.INTER_NEAREST).astype(bool)
        masks.append(mask)
        labels.append(category_names.get(ann.get("category_id"), f"category {ann.get('category_id')}"))
    if not annotations:
        return small.copy()
    boxes_xyxy = boxes_xywh_to_xyxy(np.array([a["bbox"] for a in annotations], float)) * [sx, sy, sx, sy]
    return draw_instances(small, masks=np.stack(masks), boxes_xyxy=boxes_xyxy, labels=labels)


def preview_grid(dataset: Mapping, annotations_path: str | os.PathLike, num: int = 16, seed: int = 0,
                 images_dir: str | os.PathLike | None = None, stereo: bool = False,
                 progress: Callable[[Iterable], Iterable] = lambda it: it) -> np.ndarray:
    """Grid of ``num`` images of a dataset with their annotations drawn.

    Args:
        dataset: a COCO dataset (``synthloc.coco.load_dataset``).
        annotations_path: its file; images resolve as docs/formats.md says.
        num: images in the grid.
        seed: which images.
        images_dir: images folder, when not beside the file.
        stereo: one row per image: the annotated left view, the right view and the disparity
            (TURBO colours, near = red; ``right/`` and ``disparity/`` as ``validate`` finds them).
        progress: wraps the loop over images (a progress bar in the CLI).

    Returns:
        (H, W, 3) uint8 BGR grid; cells are CELL_WIDTH_PX wide, their height follows the
        median aspect of the chosen images.

    Raises:
        ValueError: with ``stereo``, an image without ``right_file_name`` and
            ``disparity_file_name``; an unreadable file (named in the message).
    """
    chosen = pick_images(dataset, num, seed)
    if stereo:
        mono = [image["file_name"] for image in chosen if not all(key in image for key in STEREO_FOLDERS)]
        if mono:
            raise ValueError(f"--stereo: image {mono[0]!r} of {annotations_path} has no right_file_name and "
                             "disparity_file_name: expected a synthgen generate --stereo dataset")
    by_image = coco.annotations_by_image(dataset)
    names = {c["id"]: c["name"] for c in dataset["categories"]}
    aspect = float(np.median([image["height"] / image["width"] for image in chosen]))
    cell = (CELL_WIDTH_PX, max(16, int(round(CELL_WIDTH_PX * aspect))))
    tiles, captions = [], []
    for image in progress(chosen):
        pixels = read_dataset_image(annotations_path, image, images_dir)
        scale = min(cell[0] / image["width"], cell[1] / image["height"])
        size = (max(1, round(image["width"] * scale)), max(1, round(image["height"] * scale)))
        anns = by_image.get(image["id"], [])
        try:
            tiles.append(draw_annotations(pixels, anns, names, size))
        except ValueError as e:
            raise ValueError(f"{annotations_path}: {e}") from None
        captions.append(f"{image['file_name']}: {len(anns)} object{'s' * (len(anns) != 1)}" if anns
                        else f"{image['file_name']}: negative")
        if stereo:
            path = {key: resolve_stereo_path(annotations_path, key, image[key], images_dir) for key in STEREO_FOLDERS}
            disparity = fileio.read_pfm(path["disparity_file_name"])
            if disparity.ndim != 2:
                raise ValueError(f"disparity {path['disparity_file_name']} has 3 channels: expected a one-channel PFM")
            colours, top = colormap_bgr(disparity)
            tiles += [fileio.read_image(path["right_file_name"]), colours]
            captions += [f"right {image['right_file_name']}", f"disparity 0-{top:.0f} px (near = red)"]
    cols = 3 if stereo else max(1, math.ceil(math.sqrt(len(tiles))))
    return image_grid(tiles, cols, cell, captions=captions)
