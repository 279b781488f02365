"""Items of the mono placement modes (``placement.mode: ground`` or ``uniform``), in paint order.

Each item draws its source, then (ground mode) its base row and the perspective factor that
row gives, then its layer's size, rotation, flip, appearance and blend; in ground mode items
are painted far (high in the frame) to near. Each layer is then shrunk until it fits the image
(``fit_layer``) and placed within the truncation and occlusion bounds (``placement.place``).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from .compose import Layer, prepare_layer
from .config import GenerateConfig, PasteConfig
from .draws import MAX_FITS, canvas_factor, sample_appearance, sample_blend, sample_source
from .footprint import footprint_box
from .foreground_context import place_context
from .layout import LayoutDraw, sample_row
from .occluders import sample_occluders
from .placement import Occupancy, perspective_factor, place, sample_bottom_row
from .recipe import ItemRecipe, LayerRecipe
from .sources import Cutout, Sources
from .splits import Pool


@dataclass(frozen=True)
class _MonoDraft:
    """An item's random choices before it is fitted and placed."""

    kind: Literal["object", "distractor"]
    category_id: int
    source: Cutout
    layer: LayerRecipe
    bottom_row: int | None  # ground mode's base row
    layout: LayoutDraw | None = None  # an object's row of an empirical layout


def _sample_layer(rng: np.random.Generator, source: Cutout, index: int, paste: PasteConfig,
                  config: GenerateConfig, size_factor: float, layout: LayoutDraw | None = None) -> LayerRecipe:
    h0, w0 = source.premultiplied_bgra.shape[:2]
    if layout is None:
        value = float(rng.uniform(*paste.height_range))
        height_px = (value * config.height if paste.height_mode == "fraction" else value) * size_factor
    else:
        height_px = layout.height_px
    jitter = math.log1p(paste.aspect_jitter)
    aspect = math.exp(rng.uniform(-jitter, jitter))
    width_px = height_px * (w0 / h0) * aspect
    if layout is not None and layout.aspect is not None:
        width_px = height_px * layout.aspect
    rotation = float(rng.uniform(-paste.rotation_deg, paste.rotation_deg))
    flip = bool(rng.random() < paste.flip_probability)
    appearance = sample_appearance(rng, config.appearance)
    blend = sample_blend(rng, config.blending)
    factor = canvas_factor(width_px, height_px, rotation, config.width, config.height)
    width_px, height_px = width_px * factor, height_px * factor
    return LayerRecipe(index, max(1, round(width_px)), max(2, round(height_px)), flip, rotation, appearance, blend)


@dataclass(frozen=True)
class FittedLayer:
    """A layer shrunk until it fits (``fit_layer``).

    Attributes:
        recipe: the layer's recipe at its final size (it always describes ``layer``).
        layer: the prepared layer, or None when nothing of it is left above the threshold.
        bottom_row: ground mode's base row, moved up when the layer would leave the frame
            below by more than half of ``max_truncation``; None in uniform mode.
    """

    recipe: LayerRecipe
    layer: Layer | None
    bottom_row: int | None


def fit_layer(source: Cutout, layer: LayerRecipe, config: GenerateConfig, bottom_row: int | None) -> FittedLayer:
    """Prepare a layer, shrinking it until it fits the image (and the ground band's bounds).

    Returns:
        the fitted layer (its ``layer`` None when nothing is left above the threshold).
    """
    width, height, t = config.width, config.height, config.placement.max_truncation
    for attempt in range(MAX_FITS):
        prepared = prepare_layer(source.pyramid, layer)
        footprint = prepared.footprint
        if not footprint.any():
            return FittedLayer(layer, None, bottom_row)
        row0, row1, col0, col1 = footprint_box(footprint)
        box_h, box_w = row1 - row0 + 1, col1 - col0 + 1
        factor = min(1.0, width / box_w, height / box_h)
        if bottom_row is not None:
            # At most half the allowed truncation below the frame; shrink for the part above it.
            bottom_row = min(bottom_row, height - 1 + int(0.5 * t * box_h))
            y = bottom_row - row1
            profile = footprint.sum(axis=1)
            outside = profile[: max(0, -y)].sum() + profile[max(0, height - y):].sum()
            if outside > t * profile.sum():
                factor = min(factor, 0.97 * (bottom_row + 1) / ((1.0 - t) * box_h))
        if factor >= 1.0 or attempt == MAX_FITS - 1:
            return FittedLayer(layer, prepared, bottom_row)  # the recipe describes the layer
        layer = dataclasses.replace(layer, width_px=max(1, math.floor(layer.width_px * factor)),
                                    height_px=max(2, math.floor(layer.height_px * factor)))
    raise AssertionError("unreachable")


def sample_mono_items(rng: np.random.Generator, kinds: list[str], config: GenerateConfig, sources: Sources,
                      pool: Pool, category_p: np.ndarray, width: int, height: int
                      ) -> tuple[list[ItemRecipe], list[Layer]]:
    """The items of one image in ground or uniform mode, in paint order, and their layers."""
    placement = config.placement
    ground = placement.mode == "ground"
    drafts = []
    for kind in kinds:
        category_id, source_index, source, paste_config = sample_source(rng, kind, config, sources, pool, category_p)
        if kind == "object" and config.layout.active:  # the fitted row carries size and position
            drawn = sample_row(rng, config.layout, width, height)
            layer = _sample_layer(rng, source, source_index, paste_config, config, 1.0, drawn)
            drafts.append(_MonoDraft(kind, category_id, source, layer, drawn.bottom_row, drawn))
            continue
        bottom_row = sample_bottom_row(rng, placement, height) if ground else None
        factor = perspective_factor(bottom_row, placement, height) if ground else 1.0
        layer = _sample_layer(rng, source, source_index, paste_config, config, factor)
        drafts.append(_MonoDraft(kind, category_id, source, layer, bottom_row))
    if ground:  # far (high in the frame) first, near last, as a camera sees the ground
        drafts.sort(key=lambda d: d.bottom_row)

    occupancy = Occupancy(width, height)
    items, layers = [], []
    for draft in drafts:
        fitted = fit_layer(draft.source, draft.layer, config, draft.bottom_row)
        if fitted.layer is None:
            continue
        footprint = fitted.layer.footprint
        drawn = draft.layout
        position = place(rng, footprint, occupancy, placement, fitted.bottom_row,
                         None if drawn is None else drawn.x_center_px, 0.0 if drawn is None else drawn.x_spread_px)
        if position is None:
            continue
        occupancy.add(footprint, *position)
        item = ItemRecipe(draft.kind, draft.category_id, fitted.recipe, *position)
        items.append(item)
        layers.append(fitted.layer)
        if draft.kind == "object" and sources.contexts and sources.contexts[item.layer.source] is not None:
            pair = place_context(item, fitted.layer, sources.contexts[item.layer.source],
                                 draft.source.premultiplied_bgra.shape[1::-1])
            if pair is not None:  # just in front of its object (--foreground-context)
                items.append(pair[0])
                layers.append(pair[1])
        if draft.kind == "object":  # occluders cross it, in front of it (none without --occluders)
            for occluder, layer in sample_occluders(rng, item, fitted.layer, config, sources, width, height):
                items.append(occluder)
                layers.append(layer)
    return items, layers
