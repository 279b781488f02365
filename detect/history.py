"""A run's per-epoch record as files: ``metrics.csv``, ``metrics.json`` and ``curves.png``.

Each epoch is one flat row: ``epoch``, ``lr``, ``time_s``, ``loss`` and the model's loss
components (``loss_classifier``, ``loss_mask``, ... or ``classification``, ``bbox_regression``),
then validation figures as ``bbox_AP``, ``bbox_AP50``, ..., ``segm_AP``, ... (null when there is
no validation set or COCOeval has nothing to average). All three files are rewritten atomically
after every epoch. ``curves.png`` needs matplotlib (the ``plots`` extra); without it the plot is
skipped with a warning and the other files are still written.
"""

from __future__ import annotations

import csv
import io
import logging
import os
from collections.abc import Sequence
from pathlib import Path

from synthloc.fileio import atomic_path, write_json_atomic, write_text_atomic

log = logging.getLogger(__name__)

_warned_no_matplotlib = False


def flatten_metrics(metrics: dict | None) -> dict[str, float | None]:
    """``{"bbox": {"AP": ..}}`` -> ``{"bbox_AP": ..}`` (per-category values left out)."""
    if not metrics:
        return {}
    return {f"{iou_type}_{k}": v for iou_type, values in metrics.items() if iou_type != "per_category"
            for k, v in values.items()}


def columns(rows: Sequence[dict]) -> list[str]:
    """Every key of the rows, in first-seen order."""
    seen: dict[str, None] = {}
    for row in rows:
        for key in row:
            seen.setdefault(key, None)
    return list(seen)


def write_history(run_dir: str | os.PathLike, rows: Sequence[dict]) -> None:
    """Write ``metrics.csv``, ``metrics.json`` and ``curves.png`` for the epochs so far."""
    run_dir = Path(run_dir)
    names = columns(rows)
    text = io.StringIO()
    writer = csv.DictWriter(text, fieldnames=names, lineterminator="\n")
    writer.writeheader()
    for row in rows:
        writer.writerow({k: "" if row.get(k) is None else row[k] for k in names})
    write_text_atomic(run_dir / "metrics.csv", text.getvalue())
    write_json_atomic(run_dir / "metrics.json", {"epochs": list(rows)}, indent=1)
    plot_curves(run_dir / "curves.png", rows)


def plot_curves(path: str | os.PathLike, rows: Sequence[dict]) -> bool:
    """Loss (left) and validation AP (right) per epoch; returns False without matplotlib."""
    global _warned_no_matplotlib
    try:
        # The object API with the Agg canvas: no pyplot (a second of import and a global figure
        # registry), no display needed, safe in any thread.
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure
    except ImportError:
        if not _warned_no_matplotlib:
            log.warning("matplotlib is not installed: no curves.png (pip install 'synthloc[plots]')")
            _warned_no_matplotlib = True
        return False
    epochs = [row["epoch"] for row in rows]
    fig = Figure(figsize=(10, 4))
    FigureCanvasAgg(fig)
    ax_loss, ax_ap = fig.subplots(1, 2)
    loss_keys = [k for k in columns(rows) if k == "loss" or k.startswith("loss_")
                 or k in ("classification", "bbox_regression")]
    for key in loss_keys:
        ax_loss.plot(epochs, [row.get(key) for row in rows], marker="o", label=key,
                     linewidth=2.5 if key == "loss" else 1.2)
    ax_loss.set(xlabel="epoch", ylabel="training loss", title="loss")
    ax_loss.legend(fontsize=8)
    ap_keys = [k for k in columns(rows) if k.endswith(("_AP", "_AP50"))]
    for key in ap_keys:
        values = [row.get(key) for row in rows]
        ax_ap.plot(epochs, [float("nan") if v is None else v for v in values], marker="o", label=key)
    ax_ap.set(xlabel="epoch", ylabel="COCO AP", title="validation", ylim=(0, 1))
    if ap_keys:
        ax_ap.legend(fontsize=8)
    else:
        ax_ap.text(0.5, 0.5, "no validation set", ha="center", va="center", transform=ax_ap.transAxes)
    for ax in (ax_loss, ax_ap):
        ax.grid(alpha=0.3)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=100, format="png")
    return True
