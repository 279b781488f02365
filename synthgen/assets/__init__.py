"""The embedded default asset set, made procedurally: trunk cutouts, forest backgrounds, distractors.

Nothing is downloaded: every asset is drawn here from a seed, so ``synthgen assets --seed S``
writes byte-identical files on every run. Each asset follows STYLE's split: a ``sample_*``
function draws every random choice into a frozen recipe, and a ``render_*`` function turns the
recipe into an array deterministically (noise fields come from the recipe's ``texture_seed``).

- Trunks (``render_trunk``): (H, W, 4) uint8 BGRA, upright, base on the bottom row, alpha 0
  outside and anti-aliased at the edge. A tapered, slightly leaning and curved cylinder with
  root flare, lit from the side, wrapped in one of four barks (furrowed, smooth with
  horizontal lenticels like cherry, plated like pine, birch), knots, moss, and a ragged
  (broken), clean (sawn) or forked top.
- Backgrounds (``render_forest``): (H, W, 3) uint8 BGR forest scenes of varied sizes: sky,
  hazy tree line, distant blurred trunks, overhead canopy, grass/leaf-litter ground with
  perspective, dappled shadows, lighting and colour variation.
- Distractors (``render_distractor``): BGRA trunk-like objects that must not be annotated:
  tanks/barrels, wooden posts, metal poles, wood piles, rocks and bushes. Posts, poles and
  brown tanks are deliberately vertical and brownish, so that a detector has to learn bark,
  not "a vertical brown thing".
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
