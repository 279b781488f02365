"""``make demo``: the whole synthloc flow on the embedded default assets, CPU only, in minutes.

assets -> a mono training set with a validation split -> a ``--stereo`` test set -> a Mask R-CNN
on the ImageNet-pretrained EfficientNet-Lite0 (its weights come in a wheel: no download)
fine-tuned for a fixed short budget -> ``detect eval`` on the validation
split -> ``stereo localize --checkpoint`` on the stereo test pairs -> ``stereo eval-localization``
against their ground truth, then a summary of the figures this run measured, written as
``OUT/summary.json`` (``summary`` below says what it holds) and printed from that file's data.

Each step is the real command a user would type (printed before it runs), so the demo is also a
worked example. Both datasets come from the same virtual camera (``placement.mode: camera``) and
the model works at half the stereo pairs' width, the training images' own size, so the detector
trains on trunks of the sizes it meets in the pairs. The budget is fixed in images and epochs,
not in seconds, so what the demo learns does not depend on the machine's speed, only its
duration does; the summary says what this run got.

It composes all three tools, so it lives outside them (as torchvision's ``references/`` live
outside the library): it runs each command in a subprocess and imports only ``synthloc``.

Usage: ``python examples/demo.py --out demo_out`` (``make demo``; ``--help`` for the knobs).
"""

from __future__ import annotations

import argparse
import json
import math
import shlex
import subprocess
import sys
import time
from pathlib import Path

import yaml

from synthloc.fileio import write_json_atomic, write_text_atomic

# The synthgen config both datasets share (on top of configs/synthgen/default.yaml's defaults):
# trunks placed by a 60 degree camera at 2.5-7 m, a few per image.
SYNTHGEN_CONFIG = {
    "objects": {"min_count": 1, "max_count": 4, "negative_fraction": 0.05},
    "distractors": {"min_count": 0, "max_count": 2},
    "placement": {"mode": "camera"},
    "camera": {"hfov_deg": 60.0},
    "scene": {"depth_range_m": [2.5, 7.0]},
}

# detect train: the CPU recipe of configs/detect/maskrcnn_lite0.yaml (Mask R-CNN on the pretrained
# EfficientNet-Lite0, FPN 128, tall anchors, AdamW with a cosine decay) at the training images'
# size; the images hold at most 4 trunks.
RECIPE = Path(__file__).resolve().parents[1] / "configs" / "detect" / "maskrcnn_lite0.yaml"
TRAIN_SIZE = "320x200"  # mono training images (the model works at their longer side); the pairs are twice as large
TRAIN_SETTINGS = ["model.detections_per_image=20"]


def step(title: str, argv: list[str]) -> float:
    """Run one synthloc command in a subprocess, echoing it; stop the demo if it fails."""
    shown = " ".join(shlex.quote(a) for a in argv)
    print(f"\n== {title}\n$ {shown}", flush=True)
    start = time.perf_counter()
    result = subprocess.run([sys.executable, "-m", *argv])
    if result.returncode != 0:
        raise SystemExit(f"demo: step '{title}' failed with exit code {result.returncode}")
    seconds = time.perf_counter() - start
    print(f"   ({seconds:.1f} s)", flush=True)
    return seconds


def _fmt(value: float | None, scale: float = 1.0, digits: int = 3, unit: str = "") -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "n/a"
    return f"{value * scale:.{digits}f}{unit}"


def summary(ap: dict, loc: dict, args: argparse.Namespace, seconds: float, training_seconds: float) -> dict:
    """The demo's figures as data (``OUT/summary.json``): COCO AP on the validation split (``segm``
    and ``bbox``: ``AP``, ``AP50``), and from ``stereo eval-localization``: objects ``matched`` of
    ``objects`` in ``num_pairs`` stereo pairs, median depth and diameter errors (metres, and
    relative: fractions, not percent); ``seconds`` of the whole demo and of its training step.
    A figure the run could not measure is null."""
    figures = {"seconds": round(seconds, 1), "training_seconds": round(training_seconds, 1),
               "num_images": args.num_images, "num_pairs": args.num_pairs, "epochs": args.epochs,
               "score_threshold": args.score_threshold}
    for kind in ("segm", "bbox"):
        if kind in ap:
            figures[kind] = {"AP": ap[kind]["AP"], "AP50": ap[kind]["AP50"]}
    figures.update({
        "matched": loc["matched"], "objects": loc["matched"] + loc["missed"],
        "median_abs_depth_error_m": loc["median_abs_depth_error_m"],
        "median_rel_depth_error": loc["median_rel_depth_error"],
        "median_abs_diameter_error_m": loc.get("median_abs_diameter_error_m"),
        "median_rel_diameter_error": loc.get("median_rel_diameter_error")})
    return figures


def print_summary(figures: dict) -> None:
    """The summary as the terminal shows it, from ``summary``'s data."""
    print(f"\n== demo summary (figures measured by this run; {figures['seconds']:.0f} s, "
          f"training {figures['training_seconds']:.0f} s; also in {figures['outputs']['summary']})")
    for kind in ("segm", "bbox"):
        if kind in figures:
            print(f"  {kind:4s} AP {_fmt(figures[kind]['AP'])}  AP50 {_fmt(figures[kind]['AP50'])}"
                  f"   (validation split, {figures['epochs']} epochs from ImageNet-pretrained EfficientNet-Lite0)")
    print(f"  matched objects     {figures['matched']} of {figures['objects']} in {figures['num_pairs']} stereo pairs"
          " (mask IoU >= 0.5)")
    print(f"  depth error         median {_fmt(figures['median_abs_depth_error_m'], digits=3, unit=' m')}"
          f" ({_fmt(figures['median_rel_depth_error'], 100, 2, ' %')})")
    print(f"  diameter error      median {_fmt(figures['median_abs_diameter_error_m'], 100, 1, ' cm')}"
          f" ({_fmt(figures['median_rel_diameter_error'], 100, 1, ' %')})")
    paths = figures["outputs"]
    print(f"  dataset + preview   {paths['dataset']}, {paths['preview']}")
    print(f"  model + curves      {paths['model']}, {paths['curves']}, {paths['val_metrics']}")
    print(f"  3D results          {paths['results']}, {paths['localization']}")
    print(f"  overlays            {paths['overlays']}/")


def _size(text: str) -> tuple[int, int]:
    """``WxH`` as two positive whole numbers (argparse reports anything else as bad input)."""
    width, _, height = text.partition("x")
    if not (width.isdigit() and height.isdigit() and int(width) > 0 and int(height) > 0):
        raise argparse.ArgumentTypeError(f"{text!r}: expected WIDTHxHEIGHT in pixels, e.g. {TRAIN_SIZE}")
    return int(width), int(height)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", default="demo_out", help="folder for everything the demo writes")
    parser.add_argument("--num-images", type=int, default=200, help="synthetic mono images (85%% train, 15%% val)")
    parser.add_argument("--num-pairs", type=int, default=12, help="synthetic stereo test pairs")
    parser.add_argument("--epochs", type=int, default=4, help="training epochs over the training split")
    parser.add_argument("--score-threshold", type=float, default=0.5, help="detections kept for 3D")
    parser.add_argument("--size", type=_size, default=_size(TRAIN_SIZE), metavar="WxH",
                        help=f"mono training images' size (default {TRAIN_SIZE}); the stereo pairs are twice as large")
    args = parser.parse_args(argv)
    out = Path(args.out)
    assets, train, test, run = out / "assets", out / "train", out / "test", out / "run"
    out.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()

    config = out / "synthgen_demo.yaml"
    write_text_atomic(config, "# synthloc demo: overrides of configs/synthgen/default.yaml\n"
                      + yaml.safe_dump(SYNTHGEN_CONFIG, sort_keys=False))
    sources = ["--foregrounds", str(assets / "foregrounds"), "--backgrounds", str(assets / "backgrounds"),
               "--distractors", str(assets / "distractors"), "--config", str(config)]

    step("write the embedded default assets", ["synthgen", "assets", "--out", str(assets), "--seed", "0", "--overwrite"])
    step("generate a mono training set with a validation split", [
        "synthgen", "generate", *sources, "--out", str(train), "--num-images", str(args.num_images),
        "--size", "x".join(map(str, args.size)), "--split", "train=0.85,val=0.15", "--workers", "2", "--seed", "0",
        "--overwrite"])
    step("check it against the COCO conventions", ["synthgen", "validate", str(train / "annotations.json")])
    step("draw a preview grid", ["synthgen", "preview", str(train), "--num", "16", "--out", str(train / "preview.png")])
    step("render stereo test pairs with ground-truth disparity and 3D", [
        "synthgen", "generate", *sources, "--stereo", "--out", str(test), "--num-images", str(args.num_pairs),
        "--size", "x".join(str(2 * v) for v in args.size), "--workers", "2", "--seed", "1", "--overwrite"])
    train_s = step("fine-tune Mask R-CNN on the pretrained EfficientNet-Lite0 (CPU, fixed short budget)", [
        "detect", "train", "--train", str(train / "annotations_train.json"), "--out", str(run),
        "--config", str(RECIPE), "--weights", "DEFAULT", "--image-size", str(max(args.size)),
        "--epochs", str(args.epochs), "--batch-size", "4", "--workers", "0", "--device", "cpu",
        *[a for s in TRAIN_SETTINGS for a in ("--set", s)]])
    step("score it on the validation split (COCO AP)", [
        "detect", "eval", "--checkpoint", str(run / "best.pt"), "--data", str(train / "annotations_val.json"),
        "--out", str(run / "val_metrics.json"), "--device", "cpu", "--workers", "0"])
    step("detect trunks in the stereo test pairs and attach 3D", [
        "stereo", "localize", "--calib", str(test / "calib.yaml"), "--left", str(test / "images"),
        "--right", str(test / "right"), "--checkpoint", str(run / "best.pt"), "--device", "cpu",
        "--score-threshold", str(args.score_threshold), "--out", str(out / "results.json"),
        "--overlay", str(out / "overlays")])
    step("score the 3D positions against the ground truth", [
        "stereo", "eval-localization", "--results", str(out / "results.json"),
        "--gt", str(test / "annotations.json"), "--json", str(out / "localization.json")])

    figures = summary(json.loads((run / "val_metrics.json").read_text()),
                      json.loads((out / "localization.json").read_text()), args,
                      seconds=time.perf_counter() - started, training_seconds=train_s)
    figures["outputs"] = {
        "dataset": str(train / "annotations.json"), "preview": str(train / "preview.png"),
        "model": str(run / "best.pt"),
        "curves": str(run / "curves.png" if (run / "curves.png").exists() else run / "metrics.csv"),  # no matplotlib
        "val_metrics": str(run / "val_metrics.json"), "results": str(out / "results.json"),
        "localization": str(out / "localization.json"), "overlays": str(out / "overlays"),
        "summary": str(out / "summary.json")}
    write_json_atomic(out / "summary.json", figures, indent=1)
    print_summary(figures)
    return 0


if __name__ == "__main__":
    sys.exit(main())
