"""``synthgen stats OUT --compare PHOTOS.json``: a generated set's layout beside labelled photos'.

For the objects per image and each quantity of ``synthgen.layout.QUANTITIES``: quantiles of
both sets and the two-sample Kolmogorov-Smirnov statistic (the largest gap between their
empirical distribution functions: 0 = the same distribution, 1 = disjoint). ``compare_layouts``
and ``format_comparison`` are pure; ``compare_with_photos`` reads the photos' file;
``plot_comparison`` draws the histograms side by side
(matplotlib, Agg canvas, no pyplot).
"""

from __future__ import annotations

import os
from collections.abc import Mapping

import numpy as np

from synthloc import coco
from synthloc.fileio import atomic_path

from .layout import MeasuredLayout, measure_layout

QUANTILES = (0.05, 0.25, 0.5, 0.75, 0.95)
TITLES = {"count": "objects per image", "height_frac": "height / image height", "width_frac": "width / image width",
          "aspect": "aspect (box w / h)", "x_center_frac": "x centre / image width",
          "base_frac": "base line (bottom / image height)"}


def ks_statistic(a: np.ndarray, b: np.ndarray) -> float | None:
    """Two-sample Kolmogorov-Smirnov statistic of 1-D samples; None when one is empty."""
    if not len(a) or not len(b):
        return None
    a, b = np.sort(np.asarray(a, float)), np.sort(np.asarray(b, float))
    grid = np.concatenate([a, b])
    gap = np.searchsorted(a, grid, side="right") / len(a) - np.searchsorted(b, grid, side="right") / len(b)
    return float(np.max(np.abs(gap)))


def _summary(values: np.ndarray) -> dict:
    if not len(values):
        return {"n": 0, "mean": None, "quantiles": {f"q{round(100 * q):02d}": None for q in QUANTILES}}
    qs = np.quantile(values, QUANTILES)
    return {"n": int(len(values)), "mean": float(np.mean(values)),
            "quantiles": {f"q{round(100 * q):02d}": float(v) for q, v in zip(QUANTILES, qs)}}


def _samples(layout: MeasuredLayout) -> dict[str, np.ndarray]:
    return {"count": layout.counts.astype(np.float64), **layout.rows}


def compare_layouts(generated: MeasuredLayout, photos: MeasuredLayout) -> dict:
    """``{quantity: {"generated": summary, "photos": summary, "ks": D}}`` (JSON-ready), for
    ``count`` and every quantity of ``QUANTITIES``."""
    ours, theirs = _samples(generated), _samples(photos)
    return {q: {"generated": _summary(ours[q]), "photos": _summary(theirs[q]), "ks": ks_statistic(ours[q], theirs[q])}
            for q in ours}


def format_comparison(comparison: Mapping, title: str = "") -> str:
    """The comparison as a text table: one line per set and quantity, quantiles and KS."""
    names = [f"q{round(100 * q):02d}" for q in QUANTILES]
    lines = [title] if title else []
    lines.append(f"  {'quantity':<34} {'set':<9} {'n':>5}  " + "  ".join(f"{n:>6}" for n in names) + "      KS")
    for quantity, entry in comparison.items():
        for which in ("generated", "photos"):
            summary = entry[which]
            values = "  ".join("     -" if v is None else f"{v:6.3f}" for v in summary["quantiles"].values())
            ks = "" if which == "photos" else ("       -" if entry["ks"] is None else f"  {entry['ks']:6.3f}")
            label = TITLES[quantity] if which == "generated" else ""
            lines.append(f"  {label:<34} {which:<9} {summary['n']:>5}  {values}{ks}")
    return "\n".join(line.rstrip() for line in lines)


def plot_comparison(path: str | os.PathLike, generated: MeasuredLayout, photos: MeasuredLayout,
                    labels: tuple[str, str] = ("generated", "photos")) -> None:
    """Histograms of each quantity, the two sets side by side (each normalised to its total),
    written atomically as a PNG."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    ours, theirs = _samples(generated), _samples(photos)
    fig = Figure(figsize=(13, 7))
    FigureCanvasAgg(fig)
    axes = fig.subplots(2, 3).ravel()
    for ax, quantity in zip(axes, ours):
        a, b = ours[quantity], theirs[quantity]
        both = np.concatenate([a, b])
        if quantity == "count":
            top = int(both.max()) if len(both) else 1
            bins = np.arange(-0.5, top + 1.5)
        else:
            low, high = (float(both.min()), float(both.max())) if len(both) else (0.0, 1.0)
            bins = np.linspace(low, high if high > low else low + 1e-3, 16)
        data = [v for v in (a, b)]
        weights = [np.full(len(v), 1.0 / max(1, len(v))) for v in data]
        ax.hist(data, bins=bins, weights=weights, label=list(labels), color=["tab:orange", "tab:blue"])
        ks = ks_statistic(a, b)
        ax.set_title(TITLES[quantity] + ("" if ks is None else f"  (KS {ks:.2f})"), fontsize=10)
        ax.set_ylabel("share")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=9)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=90, format="png")


def compare_with_photos(dataset: Mapping, photos_path: str | os.PathLike,
                        plot: str | os.PathLike | None = None) -> tuple[dict, str]:
    """Compare a COCO dataset's layout with a photos' COCO file (and plot it when asked).

    Returns:
        ``(comparison, text)``: ``compare_layouts``'s dict and ``format_comparison``'s table.
    """
    generated, photos = measure_layout(dataset), measure_layout(coco.load_dataset(photos_path))
    comparison = compare_layouts(generated, photos)
    if plot is not None:
        plot_comparison(plot, generated, photos)
    title = f"layout against {photos_path} (KS: 0 = same distribution, 1 = disjoint)"
    return comparison, format_comparison(comparison, title=title)
