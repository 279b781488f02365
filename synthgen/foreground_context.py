"""Each object's context (branches and limbs of its photo) pasted with it (``--foreground-context``).

``generate --foreground-context DIR`` reads, for an object cutout ``<category>/<name>.png`` of
``--foregrounds``, the context ``DIR/<category>/<name>.png`` when there is one (objects without
one are pasted alone): an RGBA image of the same size as the object's PNG, registered to it pixel
for pixel (``cutouts --context-out``, ``synthgen.context_cutouts``). The context is never a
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
import os
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from synthloc.fileio import IMAGE_EXTENSIONS, read_image

from .compose import Layer, prepare_layer
from .config import GenerateConfig
from .recipe import ItemRecipe, LayerRecipe


@dataclass(frozen=True)
class Context:
    """One object's context, cropped to its alpha > 0 box.

    Attributes:
        pyramid: as ``sources.Cutout.pyramid``, at the scale of the object's cutout.
        offset_xy: the context's top-left relative to its object's (both cropped to alpha > 0),
            in pixels of the object cutout's full-resolution level.
    """

    pyramid: tuple[np.ndarray, ...]
    offset_xy: tuple[float, float]


def _alpha_box(alpha: np.ndarray) -> tuple[int, int, int, int]:
    x, y, w, h = cv2.boundingRect((alpha > 0).view(np.uint8))
    return x, y, w, h


def load_contexts(folder: str | os.PathLike, foregrounds: str | os.PathLike, cutouts: tuple
                  ) -> tuple[tuple[Context | None, ...], list[Path]]:
    """The context of each object cutout (None where it has none), and the files read.

    Args:
        folder: ``--foreground-context``, ``<category>/<name>.png`` like the foregrounds.
        foregrounds: the ``--foregrounds`` folder the cutouts were read from.
        cutouts: ``Sources.cutouts`` (their names and loaded sizes).

    Raises:
        FileNotFoundError: the folder does not exist.
        ValueError: no context file, a context file with no object of its name, of another size than its
            object's, without alpha or fully transparent.
    """
    from .sources import premultiply, pyramid

    root = Path(folder)
    if not root.is_dir():
        raise FileNotFoundError(f"--foreground-context folder {root} does not exist or is not a folder")
    files = sorted(p for p in root.rglob("*") if p.is_file() and p.suffix.lower() in IMAGE_EXTENSIONS
                   and not any(part.startswith(".") for part in p.relative_to(root).parts))
    if not files:
        raise ValueError(f"--foreground-context folder {root} holds no image: expected <category>/<name>.png "
                         "contexts of --foregrounds cutouts (cutouts --context-out)")
    index = {cutout.name: k for k, cutout in enumerate(cutouts)}
    contexts: list[Context | None] = [None] * len(cutouts)
    for path in files:
        name = path.relative_to(root).as_posix()
        if name not in index:
            raise ValueError(f"context {path} has no foreground cutout {name}: expected "
                             f"--foreground-context to hold <category>/<name>.png of --foregrounds cutouts")
        k = index[name]
        raw = read_image(Path(foregrounds) / name, cv2.IMREAD_UNCHANGED)
        image = read_image(path, cv2.IMREAD_UNCHANGED)
        if image.ndim != 3 or image.shape[2] != 4 or image.dtype != np.uint8:
            raise ValueError(f"context {path} is not an 8-bit RGBA image: expected the RGBA PNG of cutouts --context-out")
        if image.shape[:2] != raw.shape[:2]:
            raise ValueError(f"context {path} is {image.shape[1]}x{image.shape[0]} but its cutout {name} is "
                             f"{raw.shape[1]}x{raw.shape[0]}: expected the same size "
                             "(registered pixel for pixel)")
        if not image[:, :, 3].any():
            raise ValueError(f"context {path} is fully transparent: expected context pixels with alpha > 0")
        ox, oy, ow, _ = _alpha_box(raw[:, :, 3])
        cx, cy, cw, ch = _alpha_box(image[:, :, 3])
        crop = premultiply(image[cy:cy + ch, cx:cx + cw])
        s = cutouts[k].premultiplied_bgra.shape[1] / ow  # load_cutout's shrink of large cutouts
        if s != 1.0:
            crop = cv2.resize(crop, (max(1, round(cw * s)), max(1, round(ch * s))), interpolation=cv2.INTER_AREA)
        contexts[k] = Context(pyramid(crop), ((cx - ox) * s, (cy - oy) * s))
    return tuple(contexts), files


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
