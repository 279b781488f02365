"""``synthgen fit``: a generate config whose object layout follows a set of labelled photos.

``fit_file`` reads the photos and the base config and writes the result; ``fit_config`` (pure)
turns the photos' measured layout (``synthgen.layout``) into config data:
the base config's keys, plus

- ``layout``: ``mode: empirical``, every photo's object count and every labelled object's
  ``[height_frac, aspect, x_center_frac, base_frac]`` (4 decimals);
- ``objects.max_count`` raised to the largest count, if the base's is smaller;
- ``size``: the photos' median aspect (width / height) with the base size's longer side, both
  rounded to multiples of 8 (a suggestion: the layout is in fractions and pixel aspects, so any
  ``--size`` works; a frame of the photos' aspect also reproduces their width fractions).
"""

from __future__ import annotations

import copy
import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from synthloc import coco, fileio
from synthloc.config import from_dict, load_config, read_config_file

from .config import GenerateConfig
from .layout import category_ids, measure_layout

DECIMALS = 4


def suggested_size(image_aspect: float, long_side: int) -> tuple[int, int]:
    """``[width, height]`` of aspect ``image_aspect`` (width / height), longer side ``long_side``."""
    def round8(v: float) -> int:
        return max(16, int(round(v / 8)) * 8)

    if image_aspect <= 1:
        return round8(long_side * image_aspect), round8(long_side)
    return round8(long_side), round8(long_side / image_aspect)


def fit_config(dataset: Mapping, base: Mapping, categories: Sequence[str] = (), where: str = "--coco") -> dict:
    """Config data (plain dicts) for ``synthgen generate --config``, fitted to ``dataset``.

    Args:
        dataset: a structurally valid COCO dict of labelled photos.
        base: the base config's data (``read_config_file``; ``{}`` for the defaults).
        categories: category names to fit (empty: all).
        where: how the dataset is named in errors.

    Raises:
        ValueError: an unknown category, or no annotation with a box to fit.
    """
    measured = measure_layout(dataset, category_ids(dataset, categories))
    if not len(measured.rows["height_frac"]):
        which = f" of category {', '.join(categories)}" if categories else ""
        raise ValueError(f"{where}: no annotation{which} with a non-empty bbox: expected labelled photos "
                         "(as synthgen cutouts --coco-out writes)")
    resolved = GenerateConfig()  # the defaults: size and max_count where the base has none
    data = copy.deepcopy(dict(base))
    rows = np.stack([measured.rows[q] for q in ("height_frac", "aspect", "x_center_frac", "base_frac")], axis=1)
    counts = [int(n) for n in measured.counts]
    layout = dict(data.get("layout") or {})
    layout.update(mode="empirical", counts=counts,
                  objects=[[round(float(v), DECIMALS) for v in row] for row in rows])
    data["layout"] = layout
    objects = dict(data.get("objects") or {})
    max_count = int(objects.get("max_count", resolved.objects.max_count))
    if max(counts) > max_count:
        objects["max_count"] = max(counts)
        data["objects"] = objects
    size = data.get("size", resolved.size)
    data["size"] = list(suggested_size(float(np.median(measured.image_aspects)), max(size)))
    return data


def fit_file(coco_path: str | os.PathLike, out: str | os.PathLike, base_path: str | os.PathLike | None = None,
             categories: Sequence[str] = (), overwrite: bool = False) -> GenerateConfig:
    """Read the photos' COCO file (and a base config), write the fitted config YAML atomically.

    Returns:
        the fitted config, resolved.

    Raises:
        FileNotFoundError, FileExistsError, ValueError: a missing or bad input, an existing
            ``out`` without ``overwrite``, an output name that is no YAML file.
    """
    out = Path(out)
    fileio.check_outputs_apart([("--coco", coco_path), ("--config", base_path)], outputs=[("--out", out)])
    if out.exists() and not overwrite:
        raise FileExistsError(f"--out {out} exists: pass --overwrite to replace it, or choose another file")
    if out.suffix.lower() not in (".yaml", ".yml"):
        raise ValueError(f"--out {out}: expected a .yaml or .yml file name")
    base = {}
    if base_path is not None:
        load_config(GenerateConfig, base_path)  # the base must be valid on its own
        base = read_config_file(base_path)
    data = fit_config(coco.load_dataset(coco_path), base, categories, where=str(coco_path))
    config = from_dict(GenerateConfig, data, "fitted config")
    fileio.write_yaml_atomic(out, data)
    return config
