"""Statistics of a COCO dataset: what a user checks before training on it.

``dataset_stats`` (pure) returns a JSON-ready dict; ``format_stats`` renders it as a text table.
Histograms are ``{"bins": [e0, e1, ...], "counts": [...]}`` with count k for ``e_k <= v < e_k+1``
(the last bin closed); objects per image is ``{"counts": [...]}`` indexed by the object count.

- ``per_category``: annotations and images per category name.
- ``objects_per_image``, ``negatives`` (images without annotations).
- ``area_px`` (mask pixel count), ``height_px`` (box height), ``coco_size`` (COCO's small < 32²
  <= medium < 96² <= large, the split COCOeval's APs/APm/APl use).
- ``visible_fraction`` and ``occluded_fraction`` histograms, ``truncated`` and ``occluded``
  counts (``occluded_fraction`` > 0), when the annotations carry these synthgen fields.
- ``depth_m`` and ``width_m`` histograms (metres) of stereo datasets (``generate --stereo``).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

AREA_BINS_PX = (0, 64, 256, 1024, 4096, 16384, 65536, 262144, float("inf"))
HEIGHT_BINS_PX = (0, 16, 32, 64, 128, 256, 512, 1024, float("inf"))
FRACTION_BINS = tuple(round(0.1 * k, 1) for k in range(11))
DEPTH_BINS_M = (0, 2, 5, 10, 15, 20, 30, 50, float("inf"))  # holds eval-localization's 0/5/10/20 m edges
WIDTH_BINS_M = (0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.8, 1.0, float("inf"))
# Optional per-annotation fields with a histogram: key -> (bins, title in the text report, unit).
FIELD_HISTOGRAMS = {
    "visible_fraction": (FRACTION_BINS, "visible fraction", ""),
    "occluded_fraction": (FRACTION_BINS, "occluded fraction", ""),
    "depth_m": (DEPTH_BINS_M, "depth (stereo, m)", " m"),
    "width_m": (WIDTH_BINS_M, "true width (stereo, m)", " m"),
}
COCO_SMALL_PX, COCO_MEDIUM_PX = 32 ** 2, 96 ** 2


def histogram(values: Sequence[float], bins: Sequence[float]) -> dict:
    """``{"bins", "counts"}`` of ``values`` over the edges ``bins`` (last bin closed)."""
    counts, _ = np.histogram(np.asarray(values, float), bins=np.asarray(bins, float))
    return {"bins": [b if np.isfinite(b) else None for b in bins], "counts": [int(c) for c in counts]}


def _summary(values: Sequence[float]) -> dict:
    if not len(values):
        return {"min": None, "median": None, "mean": None, "max": None}
    a = np.asarray(values, float)
    return {"min": float(a.min()), "median": float(np.median(a)), "mean": float(a.mean()), "max": float(a.max())}


def dataset_stats(dataset: Mapping) -> dict:
    """Counts and histograms of a COCO dataset (see the module docstring for the keys).

    Args:
        dataset: a structurally valid COCO dict (``synthloc.coco.load_dataset``).

    Returns:
        A dict of plain ints, floats, lists and None (JSON-ready, no NaN).
    """
    images, annotations = dataset["images"], dataset["annotations"]
    names = {c["id"]: c["name"] for c in dataset["categories"]}
    per_image = {image["id"]: 0 for image in images}
    per_category = {name: {"annotations": 0, "images": 0} for name in sorted(names.values())}
    images_of = {name: set() for name in per_category}
    for ann in annotations:
        per_image[ann["image_id"]] = per_image.get(ann["image_id"], 0) + 1
        name = names.get(ann["category_id"], f"category {ann['category_id']}")
        entry = per_category.setdefault(name, {"annotations": 0, "images": 0})
        entry["annotations"] += 1
        images_of.setdefault(name, set()).add(ann["image_id"])
    for name, ids in images_of.items():
        per_category[name]["images"] = len(ids)
    objects = np.bincount(np.fromiter(per_image.values(), int, len(per_image)), minlength=1) if per_image else [0]

    areas = [float(a["area"]) for a in annotations]
    heights = [float(a["bbox"][3]) for a in annotations]
    stats = {
        "images": len(images),
        "annotations": len(annotations),
        "categories": len(names),
        "negatives": sum(1 for n in per_image.values() if n == 0),
        "per_category": per_category,
        "objects_per_image": {"counts": [int(c) for c in objects], **_summary(list(per_image.values()))},
        "area_px": {**histogram(areas, AREA_BINS_PX), **_summary(areas)},
        "height_px": {**histogram(heights, HEIGHT_BINS_PX), **_summary(heights)},
        "coco_size": {"small": sum(a < COCO_SMALL_PX for a in areas),
                      "medium": sum(COCO_SMALL_PX <= a < COCO_MEDIUM_PX for a in areas),
                      "large": sum(a >= COCO_MEDIUM_PX for a in areas)},
    }
    for key, (bins, _, _) in FIELD_HISTOGRAMS.items():
        values = [float(a[key]) for a in annotations
                  if isinstance(a.get(key), (int, float)) and not isinstance(a[key], bool)]
        if values:
            stats[key] = {**histogram(values, bins), **_summary(values)}
    if any("truncated" in a for a in annotations):
        stats["truncated"] = sum(1 for a in annotations if a.get("truncated") is True)
    if any("occluded_fraction" in a for a in annotations):
        stats["occluded"] = sum(1 for a in annotations if float(a.get("occluded_fraction") or 0) > 0)
    return stats


def _bar(count: int, largest: int, width: int = 40) -> str:
    return "#" * (int(round(width * count / largest)) if largest else 0) or ("." if count else "")


def _edge(value: float | None) -> str:
    if value is None:
        return "inf"
    return f"{value:g}"


def _histogram_lines(title: str, hist: Mapping, unit: str = "") -> list[str]:
    lines = [title]
    largest = max(hist["counts"], default=0)
    edges = hist["bins"]
    labels = [f"{_edge(edges[k])}-{_edge(edges[k + 1])}{unit}" for k in range(len(hist["counts"]))]
    width = max(len(label) for label in labels)
    for label, count in zip(labels, hist["counts"]):
        lines.append(f"  {label:>{width}}  {count:>7}  {_bar(count, largest)}")
    if hist.get("median") is not None:
        lines.append(f"  {'':>{width}}  median {hist['median']:g}, mean {hist['mean']:.4g}, "
                     f"min {hist['min']:g}, max {hist['max']:g}")
    return lines


def _percent(part: int, whole: int) -> str:
    return f"{100.0 * part / whole:.1f}%" if whole else "-"


def format_stats(stats: Mapping, title: str = "") -> str:
    """The statistics as a readable plain-text report (tables and # bars)."""
    n_ann = stats["annotations"]
    lines = [title] if title else []
    lines.append(f"images {stats['images']} (negatives {stats['negatives']}, "
                 f"{_percent(stats['negatives'], stats['images'])}), annotations {n_ann}, "
                 f"categories {stats['categories']}")
    lines.append("")
    width = max([len("category")] + [len(name) for name in stats["per_category"]])
    lines.append(f"  {'category':<{width}}  {'annotations':>11}  {'images':>7}  {'share':>6}")
    for name, entry in stats["per_category"].items():
        lines.append(f"  {name:<{width}}  {entry['annotations']:>11}  {entry['images']:>7}  "
                     f"{_percent(entry['annotations'], n_ann):>6}")
    lines.append("")
    counts = stats["objects_per_image"]["counts"]
    largest = max(counts, default=0)
    lines.append("objects per image")
    for k, count in enumerate(counts):
        lines.append(f"  {k:>4}  {count:>7}  {_bar(count, largest)}")
    lines.append("")
    lines += _histogram_lines("object area (mask pixels)", stats["area_px"])
    size = stats["coco_size"]
    lines.append(f"  COCO sizes: small {size['small']}, medium {size['medium']}, large {size['large']}")
    lines.append("")
    lines += _histogram_lines("object height (box, px)", stats["height_px"])
    for key, (_, title_text, unit) in FIELD_HISTOGRAMS.items():
        if key in stats:
            lines.append("")
            lines += _histogram_lines(title_text, stats[key], unit)
    extra = []
    if "truncated" in stats:
        extra.append(f"truncated {stats['truncated']} ({_percent(stats['truncated'], n_ann)})")
    if "occluded" in stats:
        extra.append(f"occluded {stats['occluded']} ({_percent(stats['occluded'], n_ann)})")
    if extra:
        lines += ["", ", ".join(extra)]
    return "\n".join(line.rstrip() for line in lines)
