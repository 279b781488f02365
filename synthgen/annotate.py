"""COCO annotations from what is visible after every paste.

An object is visible at a pixel where its share of the final colour, ``alpha_k *
prod_{j painted later}(1 - alpha_j)``, is above ``ALPHA_THRESHOLD`` (0.5), with the same
effective alphas that ``compose.paste`` drew with (objects and distractors alike). Shares are
computed front to back on layer-sized windows. Objects whose visible part has fewer than
``min_visible_px`` pixels or less than ``min_visible_fraction`` of the whole object are not
annotated. Segmentation, bbox and area all come from the visible mask through
``synthloc.coco``, so pycocotools rasterises every annotation back onto exactly that mask.

Objects placed by the camera model also get docs/formats.md's 3D fields (``geometry_fields``):
``depth_m``, ``location_3d``, ``base_3d`` and ``width_m``.

Annotation ids come from the image index alone: image ``i`` owns ids
``i * max_count + 1 .. i * max_count + max_count`` (``max_count`` = ``objects.max_count``),
so every shard, worker and resumed run gives the same ids.
"""

from __future__ import annotations

import numpy as np

from synthloc.coco import annotation_from_mask

from .camera import Rig
from .compose import Layer
from .config import ALPHA_THRESHOLD, GenerateConfig
from .footprint import base_point, inside_count, paste_window
from .recipe import ImageRecipe, ItemRecipe
from .unrectified import RawPair


def first_annotation_id(index: int, config: GenerateConfig) -> int:
    """The lowest annotation id image ``index`` may use."""
    return index * config.objects.max_count + 1


def layer_shares(layers: list[Layer], positions: list[tuple[int, int]], width: int, height: int):
    """Each layer's share of the final colour, ``alpha_k * prod_{j later}(1 - alpha_j)``.

    Args:
        layers: paint order (back to front).
        positions: top-left ``(x, y)`` of each layer.
        width, height: image size.

    Returns:
        ``(shares, background)``: per layer ``(rows, cols, share)``, the image slices of the
        layer's window and the (h', w') float32 share inside it, or None for a layer wholly
        outside the image; and the (height, width) float32 share left to the background.
    """
    transmitted = np.ones((height, width), np.float32)  # product of (1 - alpha) of layers in front
    out: list = [None] * len(layers)
    for k in range(len(layers) - 1, -1, -1):
        x, y = positions[k]
        window = paste_window(layers[k].shape, x, y, width, height)
        if window is None:
            continue
        (rows, cols), (lrows, lcols) = window
        alpha = layers[k].alpha[lrows, lcols]
        seen = transmitted[rows, cols]
        out[k] = (rows, cols, alpha * seen)
        seen *= 1.0 - alpha  # a view: updates ``transmitted`` in place
    return out, transmitted


def visible_masks(layers: list[Layer], positions: list[tuple[int, int]], width: int, height: int):
    """Where each layer is visible in the final image.

    Args:
        layers: paint order (back to front).
        positions: top-left ``(x, y)`` of each layer.
        width, height: image size.

    Returns:
        Per layer ``(rows, cols, mask)``: image slices of the layer's window and the (h', w')
        bool visible mask inside it, or None for a layer wholly outside the image.
    """
    shares, _ = layer_shares(layers, positions, width, height)
    return [None if s is None else (s[0], s[1], s[2] > ALPHA_THRESHOLD) for s in shares]


def _seen_count(footprint: np.ndarray, x: int, y: int, seen: np.ndarray) -> int:
    """Footprint pixels at top-left ``(x, y)`` that fall on ``seen`` (bool, the grid's size)."""
    window = paste_window(footprint.shape, x, y, seen.shape[1], seen.shape[0])
    if window is None:
        return 0
    (rows, cols), (lrows, lcols) = window
    return int(np.count_nonzero(footprint[lrows, lcols] & seen[rows, cols]))


def geometry_fields(item: ItemRecipe, footprint: np.ndarray, rows: slice, cols: slice, mask: np.ndarray,
                    rig: Rig, raw: RawPair | None = None) -> dict:
    """The 3D fields of an object placed by the camera model (docs/formats.md).

    ``location_3d``: the visible mask's pixel centroid back-projected at the object's depth;
    ``base_3d``: the whole object's bottom centre (``placement.base_point``), which lies on the
    ground plane; ``depth_m``: Z of ``location_3d``; ``width_m``: the true width. Metres, in the
    rectified left camera's frame, or with ``raw`` in the raw left camera's frame.

    Args:
        item: with ``depth_m`` and ``width_m``.
        footprint: (h, w) bool footprint of its layer.
        rows, cols, mask: its visible mask on the grid (``visible_masks``), non-empty.
        rig: the grid's camera.
        raw: the unrectified pair whose canvas the grid is, if any.
    """
    ys, xs = np.nonzero(mask)
    location = rig.backproject(cols.start + float(xs.mean()), rows.start + float(ys.mean()), item.depth_m)
    base_x, base_y = base_point(footprint)
    base = rig.backproject(item.x_px + base_x, item.y_px + base_y, item.depth_m)
    if raw is not None:
        location, base = raw.point_to_raw(location), raw.point_to_raw(base)
    return {"depth_m": round(location[2], 6), "location_3d": [round(v, 6) for v in location],
            "base_3d": [round(v, 6) for v in base], "width_m": round(item.width_m, 6)}


def annotate(recipe: ImageRecipe, layers: list[Layer], config: GenerateConfig,
             id_mask: np.ndarray | None = None, rig: Rig | None = None, raw: RawPair | None = None) -> list[dict]:
    """COCO annotations of one image's visible objects.

    Args:
        recipe: the image's recipe (items in paint order).
        layers: its prepared layers.
        config: run config (mask format, visibility bounds, id block size).
        id_mask: optional (H, W) uint16 array, filled in place with the annotation id of the
            object visible at each pixel (0 elsewhere).
        rig: the grid's camera; items placed by the camera model get the 3D fields with it.
        raw: an unrectified pair (``synthgen.unrectified``): the recipe's grid is its canvas,
            visibility counts the canvas pixels the raw left image shows, and the masks (and
            ``id_mask``) are those pixels on the raw left image.

    Returns:
        Annotation dicts with ids from the image's block, in paint order, each with the extra
        fields ``visible_fraction``, ``occluded_fraction`` and ``truncated`` (and
        ``geometry_fields`` for camera-placed items).
    """
    width, height = recipe.width, recipe.height
    positions = [(item.x_px, item.y_px) for item in recipe.items]
    visible = visible_masks(layers, positions, width, height)
    bounds = config.annotation
    chosen = []
    for item, layer, seen, (x, y) in zip(recipe.items, layers, visible, positions):
        if item.kind != "object" or seen is None:
            continue
        rows, cols, mask = seen
        footprint = layer.footprint
        if raw is None:
            inside_px = inside_count(footprint, x, y, width, height)
        else:
            mask = mask & raw.seen_left[rows, cols]
            inside_px = _seen_count(footprint, x, y, raw.seen_left)
        visible_px = int(np.count_nonzero(mask))
        whole_px = int(np.count_nonzero(footprint))
        if visible_px < bounds.min_visible_px or visible_px < bounds.min_visible_fraction * whole_px:
            continue
        extra = {"visible_fraction": round(visible_px / whole_px, 4),
                 "occluded_fraction": round((inside_px - visible_px) / whole_px, 4),
                 "truncated": inside_px < whole_px}
        if item.depth_m is not None:
            assert rig is not None, "camera-placed items need the rig for their 3D fields"
            extra.update(geometry_fields(item, footprint, rows, cols, mask, rig, raw))
        chosen.append((item, rows, cols, mask, extra))
    next_id = first_annotation_id(recipe.index, config)
    annotations = []
    for (item, _, _, _, extra), full in zip(chosen, _output_masks(chosen, width, height, raw)):
        if not full.any():  # visible on the canvas only between raw pixels
            continue
        annotations.append(annotation_from_mask(
            full, annotation_id=next_id, image_id=recipe.index + 1, category_id=item.category_id,
            mask_format=config.mask_format, **extra))
        if id_mask is not None:
            id_mask[full] = next_id
        next_id += 1
    return annotations


def _output_masks(chosen: list, width: int, height: int, raw: RawPair | None):
    """Full-size bool visible masks of the chosen objects, on the output image's grid."""
    if raw is None:
        for _, rows, cols, mask, _ in chosen:
            full = np.zeros((height, width), bool)
            full[rows, cols] = mask
            yield full
        return
    labels = np.zeros((height, width), np.uint16)  # visible masks are disjoint
    for k, (_, rows, cols, mask, _) in enumerate(chosen):
        labels[rows, cols][mask] = k + 1
    raw_labels = raw.labels_to_raw(labels)
    for k in range(len(chosen)):
        yield raw_labels == k + 1
