"""The embedded default asset set, made procedurally: trunk cutouts, forest backgrounds, distractors.

Nothing is downloaded: every asset is drawn from a seed, so ``synthgen assets --seed S`` writes
byte-identical files on every run. Each asset follows docs/architecture.md's split: a ``sample_*`` function
draws every random choice into a frozen recipe, and a ``render_*`` function turns the recipe
into an array deterministically (noise fields come from the recipe's ``texture_seed``).

Modules, one per kind of asset, over the shared drawing primitives of ``texture`` (noise,
colours, cylinder shading, BGRA cropping):

- ``trunks`` (``sample_trunk``, ``render_trunk``): (H, W, 4) uint8 BGRA upright trunks with
  four barks, knots, moss and ragged, sawn or forked tops.
- ``forest`` (``sample_forest``, ``render_forest``): (H, W, 3) uint8 BGR forest backgrounds of
  varied sizes (``BACKGROUND_SIZES``).
- ``distractors`` (``sample_distractor``, ``render_distractor``): BGRA trunk-like objects that
  must not be annotated (``DISTRACTOR_KINDS``).

This package keeps the set itself: ``asset_rng`` (one generator per ``(seed, kind, index)``),
``asset_set`` (every asset as a relative path and an array), ``DEFAULT_COUNTS`` and ``FOLDERS``;
``write.write_assets`` writes it into a folder (``synthgen assets``).
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from .distractors import DISTRACTOR_KINDS, render_distractor, sample_distractor
from .forest import render_forest, sample_forest
from .trunks import render_trunk, sample_trunk

DEFAULT_COUNTS = {"trunks": 24, "backgrounds": 12, "distractors": 10}
FOLDERS = {"trunks": "foregrounds/trunk", "backgrounds": "backgrounds", "distractors": "distractors"}

# Streams of the seed sequence, so that trunk k is the same whatever the other counts are.
_STREAM = {"trunk": 1, "background": 2, "distractor": 3}


def asset_rng(seed: int, kind: str, index: int) -> np.random.Generator:
    """The generator of one asset, derived from ``(seed, kind, index)`` alone."""
    return np.random.default_rng([int(seed), _STREAM[kind], int(index)])


def asset_set(seed: int = 0, trunks: int = DEFAULT_COUNTS["trunks"],
              backgrounds: int = DEFAULT_COUNTS["backgrounds"],
              distractors: int = DEFAULT_COUNTS["distractors"]) -> Iterator[tuple[str, np.ndarray]]:
    """Every asset of the default set as (relative path, image array), in a fixed order.

    Paths: ``foregrounds/trunk/trunk_NNN.png`` (BGRA), ``backgrounds/forest_NNN.jpg`` (BGR),
    ``distractors/<kind>_NNN.png`` (BGRA), in the ``FOLDERS`` of their kind. Asset k of a kind
    depends only on ``(seed, k)``.

    Raises:
        ValueError: a negative seed or count.
    """
    if int(seed) < 0:
        raise ValueError(f"seed {seed}: expected an integer >= 0")
    for name, n in (("trunks", trunks), ("backgrounds", backgrounds), ("distractors", distractors)):
        if n < 0:
            raise ValueError(f"number of {name} {n}: expected >= 0")
    return _render_set(seed, trunks, backgrounds, distractors)


def _render_set(seed: int, trunks: int, backgrounds: int, distractors: int) -> Iterator[tuple[str, np.ndarray]]:
    for k in range(trunks):
        yield f"foregrounds/trunk/trunk_{k:03d}.png", render_trunk(sample_trunk(asset_rng(seed, "trunk", k)))
    for k in range(backgrounds):
        recipe = sample_forest(asset_rng(seed, "background", k))
        yield f"backgrounds/forest_{k:03d}.jpg", render_forest(recipe)
    for k in range(distractors):
        kind = DISTRACTOR_KINDS[k % len(DISTRACTOR_KINDS)]
        recipe = sample_distractor(asset_rng(seed, "distractor", k), kind)
        yield f"distractors/{kind}_{k:03d}.png", render_distractor(recipe)
