"""Train/val/test splits: which images, and optionally which input files, belong to each split.

An image's split depends on its index alone (never on shards or workers): image ``i`` takes
the split whose cumulative-fraction interval holds ``frac(i * phi)``, phi the golden ratio's
conjugate. That Weyl sequence is equidistributed with very low discrepancy, so every split gets
its fraction of the images to within a few images, and the splits interleave along the index.

With ``disjoint_sources`` the cutouts of each category, the backgrounds and the distractors are
also partitioned between the splits (exact counts by largest remainder, at least one file each,
order shuffled by the seed), so that an image of split ``s`` uses only files of split ``s``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .config import SPLIT_NAME, SplitsConfig

_PHI_CONJUGATE = (math.sqrt(5.0) - 1.0) / 2.0
_PARTITION_STREAM = 0x5B117  # seed-sequence tag of the source partition's generator


def parse_split(text: str) -> dict[str, float]:
    """Parse ``--split train=0.8,val=0.1,test=0.1`` into ``{"train": 0.8, ...}``.

    Raises:
        ValueError: not ``NAME=FRACTION`` pairs, a repeated or badly formed name, a fraction
            outside (0, 1], or fractions not summing to 1.
    """
    example = "expected NAME=FRACTION pairs summing to 1, e.g. train=0.8,val=0.1,test=0.1"
    fractions: dict[str, float] = {}
    for part in text.split(","):
        name, sep, value = part.strip().partition("=")
        name = name.strip()
        try:
            fraction = float(value)
        except ValueError:
            fraction = math.nan
        if not sep or not SPLIT_NAME.match(name) or not 0 < fraction <= 1:
            raise ValueError(f"--split {text!r}: bad part {part.strip()!r}: {example}")
        if name in fractions:
            raise ValueError(f"--split {text!r}: split {name!r} given twice: {example}")
        fractions[name] = fraction
    total = sum(fractions.values())
    if abs(total - 1.0) > 1e-6:
        raise ValueError(f"--split {text!r}: fractions sum to {total:g}: {example}")
    return fractions


def split_of(index: int, fractions: dict[str, float]) -> str | None:
    """The split of image ``index`` (0-based); None when there are no splits."""
    if not fractions:
        return None
    u = (index * _PHI_CONJUGATE) % 1.0
    cumulative = 0.0
    names = list(fractions)
    for name in names:
        cumulative += fractions[name]
        if u < cumulative:
            return name
    return names[-1]  # u within rounding of 1


def partition_counts(n: int, fractions: dict[str, float], what: str) -> dict[str, int]:
    """Exact item counts per split (largest remainder), at least one item for every split.

    Raises:
        ValueError: fewer items than splits (the message names ``what``).
    """
    if n < len(fractions):
        raise ValueError(f"{what}: {n} file(s) cannot be shared disjointly among {len(fractions)} splits "
                         f"({', '.join(fractions)}): add files or set splits.disjoint_sources: false")
    raw = {name: n * f for name, f in fractions.items()}
    counts = {name: max(1, int(math.floor(v))) for name, v in raw.items()}
    while sum(counts.values()) > n:  # the minimum of one pushed the total over: take from the largest
        largest = max(counts, key=lambda k: (counts[k], k))
        counts[largest] -= 1
    by_remainder = sorted(raw, key=lambda k: (-(raw[k] - math.floor(raw[k])), list(raw).index(k)))
    i = 0
    while sum(counts.values()) < n:
        counts[by_remainder[i % len(by_remainder)]] += 1
        i += 1
    return counts


@dataclass(frozen=True)
class Pool:
    """The input files one split may use, as indices into ``Sources`` lists.

    Attributes:
        cutouts_by_category: for category id ``k`` (1-based), ``cutouts_by_category[k - 1]``
            are the indices of its cutouts in ``Sources.cutouts``.
        backgrounds: indices into ``Sources.backgrounds``.
        distractors: indices into ``Sources.distractors``.
    """

    cutouts_by_category: tuple[tuple[int, ...], ...]
    backgrounds: tuple[int, ...]
    distractors: tuple[int, ...]


def make_pools(cutout_category_ids: Sequence[int], category_names: Sequence[str], n_backgrounds: int,
               n_distractors: int, splits: SplitsConfig, seed: int) -> dict[str | None, Pool]:
    """The pool of every split (key None without splits, or for every split when shared).

    Args:
        cutout_category_ids: category id (1-based) of each cutout, in ``Sources.cutouts`` order.
        category_names: names of the categories, for error messages.
        n_backgrounds, n_distractors: number of background and distractor files.
        splits: the split fractions and whether sources are partitioned.
        seed: run seed; shuffles which files go to which split.
    """
    by_category = tuple(tuple(i for i, c in enumerate(cutout_category_ids) if c == k)
                        for k in range(1, len(category_names) + 1))
    shared = Pool(by_category, tuple(range(n_backgrounds)), tuple(range(n_distractors)))
    if not splits.fractions:
        return {None: shared}
    if not splits.disjoint_sources:
        return {name: shared for name in splits.fractions}
    rng = np.random.default_rng([seed, _PARTITION_STREAM])
    parts = [_partition(list(members), splits.fractions, rng, f"category {name!r}")
             for name, members in zip(category_names, by_category)]
    backgrounds = _partition(list(range(n_backgrounds)), splits.fractions, rng, "backgrounds")
    distractors = (_partition(list(range(n_distractors)), splits.fractions, rng, "distractors")
                   if n_distractors else {name: () for name in splits.fractions})
    return {name: Pool(tuple(p[name] for p in parts), backgrounds[name], distractors[name])
            for name in splits.fractions}


def _partition(items: list[int], fractions: dict[str, float], rng: np.random.Generator,
               what: str) -> dict[str, tuple[int, ...]]:
    counts = partition_counts(len(items), fractions, what)
    order = [items[i] for i in rng.permutation(len(items))]
    out, start = {}, 0
    for name in fractions:
        out[name] = tuple(sorted(order[start: start + counts[name]]))
        start += counts[name]
    return out
