"""COCO annotations from what is visible after every paste.

An object is visible at a pixel where its share of the final colour, ``alpha_k *
prod_{j painted later}(1 - alpha_j)``, is above ``ALPHA_THRESHOLD`` (0.5), with the same
effective alphas that ``compose.paste`` drew with (objects and distractors alike). Shares are
computed front to back on layer-sized windows. Objects whose visible part has fewer than
``min_visible_px`` pixels or less than ``min_visible_fraction`` of the whole object are not
annotated. Segmentation, bbox and area all come from the visible mask through
``synthloc.coco``, so pycocotools rasterises every annotation back onto exactly that mask.

Annotation ids come from the image index alone: image ``i`` owns ids
``i * max_count + 1 .. i * max_count + max_count`` (``max_count`` = ``objects.max_count``),
so every shard, worker and resumed run gives the same ids.
"""

from __future__ import annotations

import numpy as np

from synthloc.coco import annotation_from_mask

from .compose import Layer, paste_window
from .config import ALPHA_THRESHOLD, GenerateConfig
from .placement import inside_count
from .recipe import ImageRecipe


def first_annotation_id(index: int, config: GenerateConfig) -> int:
    """The lowest annotation id image ``index`` may use."""
    return index * config.objects.max_count + 1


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
        out[k] = (rows, cols, alpha * seen > ALPHA_THRESHOLD)
        seen *= 1.0 - alpha  # a view: updates ``transmitted`` in place
    return out


def annotate(recipe: ImageRecipe, layers: list[Layer], config: GenerateConfig,
             id_mask: np.ndarray | None = None) -> list[dict]:
    """COCO annotations of one image's visible objects.

    Args:
        recipe: the image's recipe (items in paint order).
        layers: its prepared layers.
        config: run config (mask format, visibility bounds, id block size).
        id_mask: optional (H, W) uint16 array, filled in place with the annotation id of the
            object visible at each pixel (0 elsewhere).

    Returns:
        Annotation dicts with ids from the image's block, in paint order, each with the extra
        fields ``visible_fraction``, ``occluded_fraction`` and ``truncated``.
    """
    width, height = recipe.width, recipe.height
    positions = [(item.x_px, item.y_px) for item in recipe.items]
    visible = visible_masks(layers, positions, width, height)
    bounds = config.annotation
    next_id = first_annotation_id(recipe.index, config)
    annotations = []
    for item, layer, seen, (x, y) in zip(recipe.items, layers, visible, positions):
        if item.kind != "object" or seen is None:
            continue
        rows, cols, mask = seen
        visible_px = int(np.count_nonzero(mask))
        footprint = layer.footprint
        whole_px = int(np.count_nonzero(footprint))
        if visible_px < bounds.min_visible_px or visible_px < bounds.min_visible_fraction * whole_px:
            continue
        inside_px = inside_count(footprint, x, y, width, height)
        full = np.zeros((height, width), bool)
        full[rows, cols] = mask
        annotations.append(annotation_from_mask(
            full, annotation_id=next_id, image_id=recipe.index + 1, category_id=item.category_id,
            mask_format=config.mask_format,
            visible_fraction=round(visible_px / whole_px, 4),
            occluded_fraction=round((inside_px - visible_px) / whole_px, 4),
            truncated=inside_px < whole_px))
        if id_mask is not None:
            id_mask[rows, cols][mask] = next_id
        next_id += 1
    return annotations
