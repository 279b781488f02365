"""Colour and brightness of pasted items matched partly to the background around them.

``colour_match`` config section (see ``config.ColourMatchConfig``). A pasted cutout keeps the
light of the photo it was cut from; one against a bright sky or a dark hedge stands out by its
brightness and tint alone, which a detector learns instead of the shape. Each matched item
moves its CIELAB mean and std per channel the fraction ``strength`` toward those of the
rendered background in a ring around it. Only colour changes: the layer's alpha (hence the
masks, boxes and annotations) is the same array.

``sample_strengths`` draws the per-item strengths (recipe first, from the image's generator);
``match_layers`` applies them (pure, deterministic).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import cv2
import numpy as np

from .compose import Layer
from .config import ALPHA_THRESHOLD, ColourMatchConfig
from .recipe import ItemRecipe

_SIGMA_RATIO = (1 / 3, 3.0)  # bound on the std ratio: a flat cutout is not blown up into noise


def sample_strengths(rng: np.random.Generator, config: ColourMatchConfig,
                     items: Sequence[ItemRecipe]) -> tuple[ItemRecipe, ...]:
    """The items with their ``colour_match`` strength drawn (0 = unmatched); draws nothing when
    ``probability`` is 0, so that turning the feature off changes no other draw."""
    if config.probability <= 0:
        return tuple(items)
    out = []
    for item in items:
        if item.kind == "context":  # matched as its object, just before it (``foreground_context``)
            out.append(dataclasses.replace(item, colour_match=out[-1].colour_match))
            continue
        matched = rng.random() < config.probability
        strength = float(rng.uniform(*config.strength_range))
        out.append(dataclasses.replace(item, colour_match=strength if matched else 0.0))
    return tuple(out)


def _lab(bgr: np.ndarray) -> np.ndarray:
    return cv2.cvtColor(np.ascontiguousarray(bgr, np.float32) * np.float32(1 / 255), cv2.COLOR_BGR2LAB)


def match_layer(background_bgr: np.ndarray, layer: Layer, x: int, y: int, strength: float,
                context: float) -> Layer:
    """The layer with its colour's LAB statistics moved ``strength`` toward the background's.

    Args:
        background_bgr: (H, W, 3) uint8, the rendered background the layer is pasted on.
        layer: from ``compose.prepare_layer``.
        x, y: the layer's top-left in the image.
        strength: 0..1 (0 returns the layer itself).
        context: the ring is the layer's box grown by ``context`` times its width and height.

    Returns:
        A layer with the same alpha array and new premultiplied colour.
    """
    h, w = layer.shape
    height, width = background_bgr.shape[:2]
    gx, gy = math.ceil(context * w), math.ceil(context * h)
    x0, x1, y0, y1 = max(0, x - gx), min(width, x + w + gx), max(0, y - gy), min(height, y + h + gy)
    if strength <= 0 or x1 <= x0 or y1 <= y0:
        return layer
    ring = np.ones((y1 - y0, x1 - x0), bool)
    lx0, ly0 = max(0, x0 - x), max(0, y0 - y)  # the layer's part inside the window
    lx1, ly1 = min(w, x1 - x), min(h, y1 - y)
    if lx1 > lx0 and ly1 > ly0:
        ring[ly0 + y - y0:ly1 + y - y0, lx0 + x - x0:lx1 + x - x0] &= layer.alpha[ly0:ly1, lx0:lx1] <= 0
    object_px = layer.alpha > ALPHA_THRESHOLD
    if ring.sum() < 16 or object_px.sum() < 4:
        return layer
    background = _lab(background_bgr[y0:y1, x0:x1])[ring]
    alpha = layer.alpha
    colour = np.divide(layer.premultiplied_bgr, alpha[:, :, None], out=np.zeros_like(layer.premultiplied_bgr),
                       where=alpha[:, :, None] > 0)
    lab = _lab(np.clip(colour, 0, 255))
    mu_o, sd_o = lab[object_px].mean(axis=0), lab[object_px].std(axis=0)
    mu_b, sd_b = background.mean(axis=0), background.std(axis=0)
    ratio = np.clip(sd_b / np.maximum(sd_o, 1e-3), *_SIGMA_RATIO)
    s = np.float32(strength)
    gain = ((1 - s) + s * ratio).astype(np.float32)
    target = (mu_o + s * (mu_b - mu_o)).astype(np.float32)
    lab = (lab - mu_o.astype(np.float32)) * gain + target
    bgr = np.clip(cv2.cvtColor(lab, cv2.COLOR_LAB2BGR) * np.float32(255), 0, 255)
    premultiplied = cv2.multiply(bgr, cv2.merge([alpha, alpha, alpha]))
    return Layer(premultiplied, alpha, layer.poisson)


def match_layers(background_bgr: np.ndarray, layers: Sequence[Layer], items: Sequence[ItemRecipe],
                 context: float) -> list[Layer]:
    """``match_layer`` for each item with a strength above 0 (the others unchanged)."""
    return [match_layer(background_bgr, layer, item.x_px, item.y_px, item.colour_match, context)
            if item.colour_match > 0 else layer for layer, item in zip(layers, items)]
