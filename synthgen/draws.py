"""The random draws every placement mode shares: an item's source, appearance and blend, the
category probabilities, and the bound on how large a layer is first drawn.

Each function takes the image's generator and draws in a fixed order, so that the same
``(seed, index)`` gives the same recipe whichever module asks (``sample_mono``,
``sample_camera``).
"""

from __future__ import annotations

import math

import numpy as np

from .config import BLEND_MODES, AppearanceConfig, BlendingConfig, GenerateConfig, PasteConfig
from .recipe import AppearanceRecipe, BlendRecipe
from .sources import Cutout, Sources
from .splits import Pool

MAX_FITS = 8  # rounds of shrinking (mono) or moving farther (camera) a layer that is too large
# A layer is first drawn at most this many times the canvas (its rotated box, each way); the
# rounds of shrinking then fit it exactly. Without the bound a 30:1 log would be drawn tens of
# thousands of pixels long before being shrunk (or exhaust memory).
_MAX_DRAWN = 2.0


def sample_appearance(rng: np.random.Generator, config: AppearanceConfig) -> AppearanceRecipe:
    def factor(v: float) -> float:
        return float(rng.uniform(1.0 - v, 1.0 + v))

    brightness, contrast, saturation = factor(config.brightness), factor(config.contrast), factor(config.saturation)
    hue = float(rng.uniform(-config.hue_deg, config.hue_deg))
    blur = float(rng.uniform(*config.blur_sigma_range)) if rng.random() < config.blur_probability else 0.0
    noise = float(rng.uniform(*config.noise_sigma_range)) if rng.random() < config.noise_probability else 0.0
    return AppearanceRecipe(brightness, contrast, saturation, hue, blur, noise, int(rng.integers(2**63)))


def sample_blend(rng: np.random.Generator, config: BlendingConfig) -> BlendRecipe:
    weights = np.array([config.weights()[m] for m in BLEND_MODES], dtype=np.float64)
    mode = BLEND_MODES[int(rng.choice(len(BLEND_MODES), p=weights / weights.sum()))]
    sigma = float(rng.uniform(*config.feather_sigma_range))
    length = int(rng.integers(config.motion_length_range[0], config.motion_length_range[1] + 1))
    angle = float(rng.uniform(0.0, 180.0))
    if mode == "gaussian":
        return BlendRecipe(mode, feather_sigma=sigma)
    if mode == "motion":
        return BlendRecipe(mode, motion_length_px=length, motion_angle_deg=angle)
    return BlendRecipe(mode)


def category_probabilities(sources: Sources, config: GenerateConfig) -> np.ndarray:
    """Sampling probability of each category id - 1, from ``objects.category_weights``.

    Raises:
        ValueError: a weight names no category, or every weight is 0.
    """
    weights = config.objects.category_weights
    unknown = sorted(set(weights) - set(sources.categories))
    if unknown:
        raise ValueError(f"objects.category_weights names {unknown[0]!r}, which is no category "
                         f"(categories: {', '.join(sources.categories)})")
    w = np.array([weights.get(name, 1.0) for name in sources.categories], dtype=np.float64)
    if w.sum() <= 0:
        raise ValueError("objects.category_weights gives every category weight 0: expected one above 0")
    return w / w.sum()


def check_category_sizes(sources: Sources, config: GenerateConfig) -> None:
    """Raises ValueError when ``objects.category_size_m`` names no category."""
    unknown = sorted(set(config.objects.category_size_m) - set(sources.categories))
    if unknown:
        raise ValueError(f"objects.category_size_m names {unknown[0]!r}, which is no category "
                         f"(categories: {', '.join(sources.categories)})")


def sample_source(rng: np.random.Generator, kind: str, config: GenerateConfig, sources: Sources, pool: Pool,
                   category_p: np.ndarray) -> tuple[int, int, Cutout, PasteConfig]:
    """An item's category id (0 for a distractor), source index, cutout and paste config."""
    if kind == "object":
        category_id = int(rng.choice(len(category_p), p=category_p)) + 1
        members = pool.cutouts_by_category[category_id - 1]
        source_index = int(members[rng.integers(len(members))])
        return category_id, source_index, sources.cutouts[source_index], config.objects
    source_index = int(pool.distractors[rng.integers(len(pool.distractors))])
    return 0, source_index, sources.distractors[source_index], config.distractors


def canvas_factor(width_px: float, height_px: float, rotation_deg: float, width: int, height: int) -> float:
    """Scale factor (<= 1) that keeps a layer's rotated box within ``_MAX_DRAWN`` times the canvas.

    Args:
        width_px, height_px: the layer's size before rotation (pixels).
        rotation_deg: its rotation.
        width, height: the canvas (image or camera grid) in pixels.
    """
    c, s = abs(math.cos(math.radians(rotation_deg))), abs(math.sin(math.radians(rotation_deg)))
    box_w, box_h = width_px * c + height_px * s, width_px * s + height_px * c
    return min(1.0, _MAX_DRAWN * width / box_w, _MAX_DRAWN * height / box_h)
