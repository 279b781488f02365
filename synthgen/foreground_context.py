"""Each object's context (branches and limbs of its photo) pasted with it (``--foreground-context``).

``generate --foreground-context DIR`` reads, for an object cutout ``<category>/<name>.png`` of
``--foregrounds``, the context ``DIR/<category>/<name>.png`` when there is one (objects without
one are pasted alone): an RGBA image of the same size as the object's PNG, registered to it pixel
for pixel (``cutouts --context-out``, ``synthgen.context_cutouts``; read by ``sources.load_contexts``). The context is never a
foreground or a background: it lives in its own folder and is read only through its object.

Each pasted object with a context gets a ``context`` item right after it (just in front of it,
behind what is painted later; before its occluders): the context drawn with exactly the object's
transform, i.e. the same scale per axis, flip, rotation about the object's centre, appearance,
blend and colour-match strength, placed where that transform takes it. The object's size and
position are drawn from the object's own extent as without a context. Contexts are not
annotated; like occluders (the one non-annotated-layer mechanism), they hide the object's pixels
they cover, and the object's visible mask, box and fractions come from the layers' alphas
(``annotate.layer_shares``), so they stay exact. Without the folder nothing is drawn and the
images are those of a run without it. The camera model (``placement.mode: camera``,
``--stereo``) does not place contexts: refused (``check_contexts``), as occluders are.
"""

from __future__ import annotations

import math

import numpy as np

from .compose import Layer, prepare_layer
from .config import GenerateConfig
from .recipe import ItemRecipe, LayerRecipe
from .sources import Context


def check_contexts(config: GenerateConfig, has_contexts: bool) -> None:
    """Raises ValueError when contexts are given where the camera model places the items."""
    if has_contexts and config.uses_camera:
        raise ValueError("--foreground-context with placement.mode camera (or --stereo): contexts are placed in "
                         "the ground and uniform modes only; expected no --foreground-context with --stereo or "
                         "camera placement")


def place_context(item: ItemRecipe, layer: Layer, context: Context, object_wh: tuple[int, int]
                  ) -> tuple[ItemRecipe, Layer] | None:
    """The context item of a placed object and its layer, with the object's transform.

    Args:
        item, layer: the placed object and its prepared layer (``layer.centre_xy`` set).
        context: the object's context.
        object_wh: the object cutout's full-resolution size (``premultiplied_bgra``'s width, height).

    Returns:
        ``(item, layer)`` (``kind`` ``"context"``, category 0, ``layer.source`` the object's
        cutout index), or None when nothing of the context is left at this scale.
    """
    w0, h0 = object_wh
    recipe = item.layer
    sx, sy = recipe.width_px / w0, recipe.height_px / h0
    ch, cw = context.pyramid[0].shape[:2]
    own = LayerRecipe(recipe.source, max(1, round(cw * sx)), max(2, round(ch * sy)), recipe.flip,
                      recipe.rotation_deg, recipe.appearance, recipe.blend)
    prepared = prepare_layer(context.pyramid, own)
    if prepared.centre_xy is None or layer.centre_xy is None:
        return None  # nothing left above alpha 0
    # The context's centre relative to the object's, scaled, mirrored, then turned as cv2 turns.
    dx = (context.offset_xy[0] + cw / 2.0 - w0 / 2.0) * sx
    dy = (context.offset_xy[1] + ch / 2.0 - h0 / 2.0) * sy
    if recipe.flip:
        dx = -dx
    a = math.radians(recipe.rotation_deg)
    rx, ry = math.cos(a) * dx + math.sin(a) * dy, -math.sin(a) * dx + math.cos(a) * dy
    x = round(item.x_px + layer.centre_xy[0] + rx - prepared.centre_xy[0])
    y = round(item.y_px + layer.centre_xy[1] + ry - prepared.centre_xy[1])
    return ItemRecipe("context", 0, own, x, y), prepared
