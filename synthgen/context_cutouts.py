"""Object cutouts with their context (``cutouts --context-out DIR --context-color R,G,B``).

A trunk cut out alone is a pole without a crown; in the photos its branches and limbs leave it
and cross it. With ``--context-out``, each object cutout of a colour mask gets a *context*: the
pixels of the ``--context-color`` classes (branches, limbs) of the same photo that are connected
to the object (a connected piece of those classes that comes within ``reach`` pixels of the
object's mask: ``CONTEXT_REACH`` of the object's height, at least 3 px). The object's PNG and
its context's PNG (same file name, in the context folder) then share one canvas, pixel for pixel:
the object's margin box grown to hold the whole context, so that no branch is cut by a straight
line at the object's box (only the photo's own edge cuts it). The object's alpha is the same as
without a context; ``generate`` crops every cutout to its alpha > 0 box, so the object's drawn
height, width and position still come from the object's own extent (``foreground_context``).
"""

from __future__ import annotations

import os
from collections.abc import Iterator, Sequence

import cv2
import numpy as np

from synthgen.cutouts import (CutoutOptions, _add_to_dataset, make_cutout, object_masks, photo_mask_pairs,
                              read_photo_and_mask)
from synthgen.inpaint import InpaintOptions, labelled_pixels, remove_objects, removal_mask
from synthgen.occluder_cutouts import MatteOptions, difference_matte
from synthloc.boxes import mask_bbox_xywh

CONTEXT_REACH = 0.03  # of the object's box height: how near a context piece must come to the object


def context_mask(mask_image: np.ndarray, colours_rgb: Sequence[tuple[int, int, int]], obj: np.ndarray,
                 min_area_px: int = 0) -> np.ndarray:
    """(H, W) bool: the pieces of the ``colours_rgb`` classes that reach the object ``obj``.

    A piece (8-connected, over all the context classes together) of at least ``min_area_px``
    pixels belongs to the object when it comes within ``CONTEXT_REACH`` of the object's box
    height (at least 3 px) of an object pixel. Object pixels are never context.
    """
    image = mask_image[..., :3]
    classes = np.zeros(image.shape[:2], bool)
    for rgb in colours_rgb:
        classes |= np.all(image == np.array(rgb[::-1], image.dtype), axis=-1)
    classes &= ~obj
    _, _, _, h = mask_bbox_xywh(obj)
    reach = max(3, round(CONTEXT_REACH * h))
    near = cv2.dilate(obj.view(np.uint8), cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * reach + 1,) * 2)) > 0
    n, labels, stats, _ = cv2.connectedComponentsWithStats(classes.view(np.uint8), connectivity=8)
    touching = np.unique(labels[near & classes])
    keep = [k for k in touching if k > 0 and stats[k, cv2.CC_STAT_AREA] >= min_area_px]
    return np.isin(labels, keep) if keep else np.zeros_like(obj)


def shared_box(obj: np.ndarray, context: np.ndarray, margin_px: int) -> tuple[int, int, int, int]:
    """``(x0, y0, x1, y1)``: the object's and its context's box grown by ``margin_px``, in the photo."""
    x, y, w, h = mask_bbox_xywh(obj | context)
    height, width = obj.shape
    return max(0, x - margin_px), max(0, y - margin_px), min(width, x + w + margin_px), min(height, y + h + margin_px)


def cutouts_with_context(images_dir: str | os.PathLike, masks_dir: str | os.PathLike,
                         colours_rgb: Sequence[tuple[int, int, int]], options: CutoutOptions = CutoutOptions(),
                         dataset: dict | None = None, matte: MatteOptions = MatteOptions()) -> Iterator[tuple[str, np.ndarray, np.ndarray | None]]:
    """(file name, object BGRA, context BGRA or None) for every object of every photo with a mask.

    Context pieces of fewer than ``min_area_px // 8`` pixels are dropped (twigs are small).
    Names, objects and their order are those of ``cutouts_from_masks``; an object whose photo
    shows no context piece near it has None (and its cutout is the one made without context).
    ``dataset`` receives the photos and objects as ``cutouts_from_masks``' does (``--coco-out``).
    With ``matte.enabled`` (``--context-matte``) the context's alpha is also the occluders'
    difference matte (``occluder_cutouts.difference_matte``): branch labels drawn as bands wider
    than the wood keep only the wood, not the sky between its edges and the band's.

    Raises:
        What ``photo_mask_pairs``, ``read_photo_and_mask`` and ``object_masks`` raise.
    """
    for photo_path, mask_path in photo_mask_pairs(images_dir, masks_dir, warn=False):
        photo, mask_image = read_photo_and_mask(photo_path, mask_path)
        if mask_image.ndim != 3:
            raise ValueError(f"{mask_path}: --context-color needs a colour mask, this one has one channel")
        objects = object_masks(mask_image, options, what=str(mask_path))
        alpha = None
        if matte.enabled and objects:
            background = remove_objects(photo, removal_mask(labelled_pixels(mask_image), 2), InpaintOptions(texture=False))
            alpha = difference_matte(photo, background, matte)
        if dataset is not None:
            _add_to_dataset(dataset, photo_path.relative_to(images_dir).as_posix(), photo.shape, objects)
        for k, obj in enumerate(objects):
            name = f"{photo_path.stem}_{k}.png"
            context = context_mask(mask_image, colours_rgb, obj, options.min_area_px // 8)
            if not context.any():
                yield name, make_cutout(photo, obj, options.margin_px, options.feather_px), None
                continue
            box = shared_box(obj, context, options.margin_px)
            cut = make_cutout(photo, context, options.margin_px, options.feather_px, box)
            if alpha is not None:
                x0, y0, x1, y1 = box
                cut[:, :, 3] = np.round(cut[:, :, 3] * alpha[y0:y1, x0:x1]).astype(np.uint8)
                cut[cut[:, :, 3] == 0, :3] = 0
            yield name, make_cutout(photo, obj, options.margin_px, options.feather_px, box), (
                cut if cut[:, :, 3].any() else None)
