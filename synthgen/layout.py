"""The layout of annotated objects in a frame: measured on a COCO set, and drawn from a fitted one.

One home for what "layout" means (``synthgen fit`` measures it, ``synthgen stats --compare``
compares it, ``layout.mode: empirical`` draws from it). Per annotation, from its ``bbox``
``[x, y, w, h]`` in an image of ``W x H`` pixels:

- ``height_frac = h / H`` and ``width_frac = w / W`` (the box in the frame);
- ``aspect = w / h`` (pixels: independent of the image size);
- ``x_center_frac = (x + w / 2) / W``; ``base_frac = (y + h) / H`` (the bottom row, where a
  trunk meets the ground).

Per image: ``count``, its annotations. Pure functions; no file IO.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from .config import LayoutConfig

QUANTITIES = ("height_frac", "width_frac", "aspect", "x_center_frac", "base_frac")


@dataclass(frozen=True)
class MeasuredLayout:
    """The layout of a COCO set.

    Attributes:
        counts: (n_images,) int, annotations per image (0 for negatives).
        rows: quantity name -> (n_annotations,) float64, in ``QUANTITIES``.
        image_aspects: (n_images,) float64, width / height of each image.
    """

    counts: np.ndarray
    rows: dict[str, np.ndarray]
    image_aspects: np.ndarray


def category_ids(dataset: Mapping, names: Sequence[str] = ()) -> set[int]:
    """The ids of the categories named (all when ``names`` is empty).

    Raises:
        ValueError: a name that is no category of the dataset.
    """
    by_name = {c["name"]: c["id"] for c in dataset["categories"]}
    unknown = [n for n in names if n not in by_name]
    if unknown:
        raise ValueError(f"--category {unknown[0]!r}: no such category (categories: {', '.join(sorted(by_name))})")
    return {by_name[n] for n in names} if names else set(by_name.values())


def measure_layout(dataset: Mapping, categories: set[int] | None = None) -> MeasuredLayout:
    """Counts per image and the per-annotation quantities of ``QUANTITIES``.

    Args:
        dataset: a structurally valid COCO dict (``synthloc.coco.load_dataset``).
        categories: category ids to measure (None: all).
    """
    sizes = {image["id"]: (float(image["width"]), float(image["height"])) for image in dataset["images"]}
    counts = {image_id: 0 for image_id in sizes}
    values: dict[str, list[float]] = {q: [] for q in QUANTITIES}
    for ann in dataset["annotations"]:
        if categories is not None and ann["category_id"] not in categories:
            continue
        x, y, w, h = (float(v) for v in ann["bbox"])
        if ann["image_id"] not in sizes or w <= 0 or h <= 0:
            continue
        width, height = sizes[ann["image_id"]]
        counts[ann["image_id"]] += 1
        for name, value in zip(QUANTITIES, (h / height, w / width, w / h, (x + w / 2) / width, (y + h) / height)):
            values[name].append(value)
    return MeasuredLayout(np.array(list(counts.values()), np.int64),
                          {q: np.array(v, np.float64) for q, v in values.items()},
                          np.array([w / h for w, h in sizes.values()], np.float64))


# ------------------------------------------------------------------------------ drawing
def sample_count(rng: np.random.Generator, layout: LayoutConfig, max_count: int) -> int:
    """Objects in an image that is not a drawn negative: one observed count (maybe 0), at most ``max_count``."""
    return min(max_count, int(layout.counts[int(rng.integers(len(layout.counts)))]))


@dataclass(frozen=True)
class LayoutDraw:
    """One object's drawn layout, in pixels of the image it is placed on.

    Attributes:
        height_px: the layer's height (before rotation).
        aspect: the box's width / height (``width: observed``), or None to keep the cutout's.
        x_center_px: column of the box centre.
        bottom_row: row of the box's lowest pixel (may lie outside the frame).
        x_spread_px: how far later tries (after an occlusion) may move the centre.
    """

    height_px: float
    aspect: float | None
    x_center_px: float
    bottom_row: int
    x_spread_px: float


def sample_row(rng: np.random.Generator, layout: LayoutConfig, width: int, height: int) -> LayoutDraw:
    """One observed row of ``layout.objects``, jittered, for a ``width x height`` image."""
    h_frac, aspect, x_frac, base_frac = layout.objects[int(rng.integers(len(layout.objects)))]
    jitter = math.log1p(layout.size_jitter)
    h_frac *= math.exp(rng.uniform(-jitter, jitter))
    p = layout.position_jitter
    x_frac += rng.uniform(-p, p)
    base_frac += rng.uniform(-p, p)
    bottom_row = int(math.floor(base_frac * height - 1e-9))
    return LayoutDraw(h_frac * height, aspect if layout.width == "observed" else None, x_frac * width,
                      bottom_row, max(1.0, p * width))
