"""Occluders: thin structures (branches, limbs, wires) pasted across annotated objects.

In a real orchard, branches cross the trunks in front of the camera; a pasted trunk that is
never crossed teaches a detector that a trunk is one unbroken shape, and it then fragments each
real trunk where a branch crosses it. With ``generate --occluders DIR`` (any folder of RGBA
cutouts, e.g. ``cutouts --occluders-out`` of the branch and limb classes of labelled photos),
each annotated object is crossed, with ``occluders.probability``, by a number of occluders drawn
in ``occluders.count_range``, each drawn at the scale its object's cutout was drawn at times a
factor in ``occluders.size_range`` (cutouts of one set of photos keep their relative sizes: a
branch stays as thick beside a trunk as it was in the photos), turned by up to
``occluders.rotation_deg`` and maybe mirrored, with the run's appearance jitter and blending. Each is placed so that a pixel of
its footprint, drawn at random, lies on a pixel of the object's footprint, drawn at random: it
crosses the object. Occluders are painted right after their object (in front of it, behind the
items painted later) and are never annotated; the objects' visible masks, boxes and fractions
come from the same alphas as every other layer (``annotate.layer_shares``), so they stay exact.

Drawn only when the run has occluders, so that a run without them is unchanged. The camera
model (``placement.mode: camera``, ``--stereo``) does not place occluders: there they are
refused (``check_occluders``).
"""

from __future__ import annotations

import numpy as np

from .compose import Layer, prepare_layer
from .config import GenerateConfig
from .draws import sample_appearance, sample_blend
from .footprint import paste_window
from .recipe import ItemRecipe, LayerRecipe
from .sources import Sources


def check_occluders(config: GenerateConfig, sources: Sources) -> None:
    """Raises ValueError when occluders are given where the camera model places the items."""
    if sources.occluders and config.uses_camera:
        raise ValueError("--occluders with placement.mode camera (or --stereo): occluders are placed in the "
                         "ground and uniform modes only; expected no --occluders with --stereo or camera placement")


def _footprint_pixel(rng: np.random.Generator, footprint: np.ndarray) -> tuple[int, int] | None:
    """(row, col) of a footprint pixel drawn uniformly, None for an empty footprint."""
    rows, cols = np.nonzero(footprint)
    if len(rows) == 0:
        return None
    k = int(rng.integers(len(rows)))
    return int(rows[k]), int(cols[k])


def sample_occluders(rng: np.random.Generator, item: ItemRecipe, layer: Layer, config: GenerateConfig,
                     sources: Sources, width: int, height: int) -> list[tuple[ItemRecipe, Layer]]:
    """The occluders crossing one placed object, in paint order, with their layers.

    Args:
        rng: the image's generator.
        item, layer: the placed object (top-left ``item.x_px, item.y_px``) and its layer.
        config: ``occluders``, ``appearance`` and ``blending`` are used.
        sources: ``sources.occluders`` are the cutouts drawn from (none: nothing is drawn).
        width, height: the image, whose pixels of the object an occluder is made to cross.

    Returns:
        ``(item, layer)`` per occluder (``kind`` ``"occluder"``, category 0); may be empty.
    """
    if not sources.occluders:
        return []
    settings = config.occluders
    if rng.random() >= settings.probability:
        return []
    count = int(rng.integers(settings.count_range[0], settings.count_range[1] + 1))
    window = paste_window(layer.shape, item.x_px, item.y_px, width, height)
    if window is None:
        return []
    (rows, cols), (lrows, lcols) = window
    seen = layer.footprint[lrows, lcols]  # the object's pixels inside the image
    object_scale = item.layer.height_px / sources.cutouts[item.layer.source].premultiplied_bgra.shape[0]
    out = []
    for _ in range(count):
        index = int(rng.integers(len(sources.occluders)))
        h0, w0 = sources.occluders[index].premultiplied_bgra.shape[:2]
        scale = float(rng.uniform(*settings.size_range)) * object_scale
        rotation = float(rng.uniform(-settings.rotation_deg, settings.rotation_deg))
        flip = bool(rng.random() < settings.flip_probability)
        recipe = LayerRecipe(index, max(1, round(w0 * scale)), max(2, round(h0 * scale)), flip, rotation,
                             sample_appearance(rng, config.appearance), sample_blend(rng, config.blending))
        target = _footprint_pixel(rng, seen)
        occluder = prepare_layer(sources.occluders[index].pyramid, recipe)
        anchor = _footprint_pixel(rng, occluder.footprint)
        if target is None or anchor is None:
            continue
        x = cols.start + target[1] - anchor[1]
        y = rows.start + target[0] - anchor[0]
        out.append((ItemRecipe("occluder", 0, recipe, x, y), occluder))
    return out
