"""Drawing an image's recipe: every random choice of image ``index``, first, rendered afterwards.

``sample_recipe`` draws from ``np.random.default_rng([seed, index])`` alone (``image_rng``), so
an image is the same whichever worker or shard makes it: the background, its zoom, crop and
flip, the number of objects and distractors, then the items of the placement mode
(``sample_mono`` for ground and uniform, ``sample_camera`` for camera mode and ``--stereo``),
then the JPEG round trip, and last the colour-match strengths (``colour_match``).
Sampling needs the layers too (placement checks their footprints), so it returns them
alongside the recipe instead of making the renderer prepare them again.
"""

from __future__ import annotations

import numpy as np

from .camera import Rig
from .compose import Layer
from .magnify import capped_zoom
from .config import GenerateConfig
from .recipe import BackgroundRecipe, ImageRecipe
from .colour_match import sample_strengths
from .layout import sample_count
from .sample_camera import sample_camera_items, sample_stereo
from .sample_mono import sample_mono_items
from .sources import Sources
from .splits import Pool, split_of


def image_rng(seed: int, index: int) -> np.random.Generator:
    """The generator of image ``index``: depends on ``(seed, index)`` only."""
    return np.random.default_rng([int(seed), int(index)])


def sample_recipe(index: int, config: GenerateConfig, sources: Sources, pools: dict[str | None, Pool],
                  category_p: np.ndarray, rig: Rig | None = None) -> tuple[ImageRecipe, list[Layer]]:
    """Draw image ``index``'s recipe and prepare its layers.

    Args:
        index: 0-based image index.
        config: the resolved run config.
        sources: loaded inputs.
        pools: the input files each split may use (``splits.make_pools``).
        category_p: ``category_probabilities(sources, config)``.
        rig: the camera model's grid and geometry; needed (and used) in camera mode only.

    Returns:
        ``(recipe, layers)``, layers in the recipe's paint order.
    """
    rng = image_rng(config.seed, index)
    width, height = (rig.width, rig.height) if config.uses_camera else (config.width, config.height)
    split = split_of(index, config.splits.fractions)
    pool = pools[split]
    bg = config.background
    source = int(pool.backgrounds[rng.integers(len(pool.backgrounds))])
    zoom = float(rng.uniform(*bg.zoom_range))
    if bg.max_magnification is not None:
        zoom = capped_zoom(zoom, sources.background_sizes[source], width, height, bg.max_magnification)
    background = BackgroundRecipe(source=source, zoom=zoom, crop_x=float(rng.random()), crop_y=float(rng.random()),
                                  flip=bool(rng.random() < bg.flip_probability))
    negative = rng.random() < config.objects.negative_fraction
    if negative:
        n_objects = 0
    elif config.layout.active:  # an observed count of a fitted layout
        n_objects = sample_count(rng, config.layout, config.objects.max_count)
    else:
        n_objects = int(rng.integers(config.objects.min_count, config.objects.max_count + 1))
    n_distractors = 0
    if pool.distractors:
        n_distractors = int(rng.integers(config.distractors.min_count, config.distractors.max_count + 1))
    kinds = ["object"] * n_objects + ["distractor"] * n_distractors
    kinds = [kinds[i] for i in rng.permutation(len(kinds))]
    if config.uses_camera:
        assert rig is not None, "camera mode samples on a rig"
        items, layers = sample_camera_items(rng, kinds, config, sources, pool, category_p, rig)
        stereo = sample_stereo(rng, config) if config.stereo else None
        quality = sample_jpeg_quality(rng, config)
        return ImageRecipe(index, width, height, split, background, sample_strengths(rng, config.colour_match, items),
                           stereo, quality), layers

    items, layers = sample_mono_items(rng, kinds, config, sources, pool, category_p, width, height)
    quality = sample_jpeg_quality(rng, config)
    recipe = ImageRecipe(index, width, height, split, background,
                         sample_strengths(rng, config.colour_match, items), jpeg_quality=quality)
    return recipe, layers


def sample_jpeg_quality(rng: np.random.Generator, config: GenerateConfig) -> int | None:
    """The JPEG quality of one image, or None; drawn last, and not at all when it is off, so
    that turning it on changes nothing else about an image."""
    jpeg = config.jpeg
    if jpeg.probability <= 0 or rng.random() >= jpeg.probability:
        return None
    return int(rng.integers(jpeg.quality_range[0], jpeg.quality_range[1] + 1))
