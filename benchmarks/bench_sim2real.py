"""Sim-to-real on real photos: does a detector trained on synthgen images find real trunks?

The real data is ``shared/data/trunks/cherry``: 80 photos of single cherry trees with the main
trunk labelled (indices 0..79; neighbouring indices show the same tree, so the split is by
blocks). Photos 0..39 are what a user would label by hand; photos 40..79 are the real test set
and are never used for anything else. Everything is made with the commands a user would type:

1. ``synthgen cutouts`` on the training block: trunk cutouts (``--keep-together``: a branch
   crossing the trunk splits its mask), the photos as a real COCO set (``--coco-out``) and the
   parts of the photos away from the labelled trunks as backgrounds (``--backgrounds-out``);
   the same command on the test block gives the real test set;
2. ``synthgen assets`` for trunk-like distractors (posts, poles, rocks);
3. ``synthgen generate``: portrait images like the photos, for each synthetic variant;
4. ``detect train`` (one model, one recipe and one budget for every training: the same number of
   optimiser steps of the same batch size), ``detect eval`` and ``detect predict`` on the test block.

Trainings: (a) synthetic only, (b) real only (the 40 training photos), (c) synthetic + real (the
photos listed as often as makes them half of the samples: ``detect train --train`` samples each
listed file in turn);
ablations on (a): from scratch instead of ImageNet-pretrained (every backbone stage trained), hard
paste only instead of the
blend mix, no distractors, and no JPEG round trip (synthgen's ``jpeg`` realism feature).
Scores on the 40 test photos: bbox and segm AP50 (COCOeval), and the "main trunk found" rate:
the top-scoring detection's mask has IoU >= 0.5 with the labelled trunk. Other trees in these
photos are not labelled, so AP counts detections of them as false positives; the rate does not.

The model and recipe are ``configs/detect/maskrcnn_lite0.yaml`` (Mask R-CNN on EfficientNet-Lite0,
ImageNet weights from the wheel). Budget: ``--steps`` optimiser steps of ``--batch-size`` images
for every training, one CPU thread each, ``--jobs`` trainings at a time (the CPU time each took is
recorded). Usage: ``python benchmarks/bench_sim2real.py [--steps N] [--jobs J] [--keep DIR]
[--only a b ...]`` (under ``make bench``: the defaults, and ``$BENCH_SIM2REAL_KEEP`` for --keep);
``--collect DIR`` reports the trainings that finished in the --keep folder of a run that was
stopped (each finished training leaves ``row_<name>.json`` there). Without the shared data it prints why and records nothing.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import yaml
from pycocotools import mask as mask_utils

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(HERE))

from _common import result  # noqa: E402

CHERRY = ROOT.parent / "shared" / "data" / "trunks" / "cherry"
RECIPE = ROOT / "configs" / "detect" / "maskrcnn_lite0.yaml"
TRAIN_BLOCK, TEST_BLOCK = range(0, 40), range(40, 80)
TRUNK_RGB = "128,0,0"  # the trunk's colour in the masks (BGR (0, 0, 128) as OpenCV reads it)

# The synthetic images: portrait frames like the photos, one to three trunks standing at the
# bottom of the frame, most of the frame's height, on backgrounds from the training photos.
SIZE = "192x432"
SYNTHGEN = {
    "objects": {"min_count": 1, "max_count": 3, "negative_fraction": 0.05, "height_mode": "fraction",
                "height_range": [0.5, 1.0]},
    "distractors": {"min_count": 0, "max_count": 2},
    "placement": {"mode": "ground", "ground_band": [0.8, 1.05]},
    "jpeg": {"probability": 0.8, "quality_range": [50, 95]},
}
VARIANTS = {  # synthetic set -> changes to SYNTHGEN
    "base": {},
    "hard": {"blending": {"hard": 1.0, "gaussian": 0.0, "poisson": 0.0, "motion": 0.0}},
    "nodistract": {"distractors": {"min_count": 0, "max_count": 0}},
    "nojpeg": {"jpeg": {"probability": 0.0}},
}
# training -> (synthetic variant or None, with the real photos, pretrained)
TRAININGS = {
    "a": ("base", False, True),
    "b": (None, True, True),
    "c": ("base", True, True),
    "scratch": ("base", False, False),
    "hard": ("hard", False, True),
    "nodistract": ("nodistract", False, True),
    "nojpeg": ("nojpeg", False, True),
}
NAMES = {
    "a": "synthetic only", "b": "real only", "c": "synthetic + real", "scratch": "synthetic only, from scratch",
    "hard": "synthetic only, hard paste", "nodistract": "synthetic only, no distractors",
    "nojpeg": "synthetic only, no JPEG round trip",
}


def run(argv: list[str], log: Path) -> float:
    """Run one synthloc command (``python -m``, one CPU thread), its output into ``log``; returns
    its CPU seconds (of that process alone, so that parallel trainings are told apart)."""
    env = dict(os.environ, OMP_NUM_THREADS="1", PYTHONPATH=str(ROOT))
    with log.open("a") as out:
        out.write("$ " + " ".join(argv) + "\n")
        out.flush()
        process = subprocess.Popen([sys.executable, "-m", *argv], stdout=out, stderr=subprocess.STDOUT, cwd=ROOT,
                                   env=env)
        _, status, usage = os.wait4(process.pid, 0)
        process.returncode = os.waitstatus_to_exitcode(status)
    if process.returncode != 0:
        raise SystemExit(f"bench_sim2real: {' '.join(argv[:2])} failed (exit {process.returncode}); see {log}")
    return usage.ru_utime + usage.ru_stime


def merged(base: dict, changes: dict) -> dict:
    out = json.loads(json.dumps(base))
    for section, values in changes.items():
        out.setdefault(section, {}).update(values)
    return out


def block(folder: Path, indices: range) -> Path:
    """A folder of links to the photos and masks of one block of indices."""
    for kind in ("images", "masks"):
        (folder / kind).mkdir(parents=True, exist_ok=True)
    for i in indices:
        for kind, ext in (("images", "jpg"), ("masks", "png")):
            (folder / kind / f"cherry_{i}.{ext}").symlink_to(CHERRY / kind / f"cherry_{i}.{ext}")
    return folder


def main_trunk_rate(predictions: list[dict], truth: dict) -> float:
    """Share of test photos whose top-scoring detection's mask has IoU >= 0.5 with the trunk."""
    by_name: dict[str, list[dict]] = {}
    for p in predictions:
        by_name.setdefault(Path(p["file_name"]).name, []).append(p)
    anns = {a["image_id"]: a for a in truth["annotations"]}
    found = 0
    for image in truth["images"]:
        dets = by_name.get(Path(image["file_name"]).name, [])
        if not dets:
            continue
        top = max(dets, key=lambda d: d["score"])
        gt = anns[image["id"]]["segmentation"]
        if isinstance(gt, list):  # polygons
            gt = mask_utils.merge(mask_utils.frPyObjects(gt, image["height"], image["width"]))
        elif isinstance(gt["counts"], list):  # uncompressed RLE
            gt = mask_utils.frPyObjects(gt, image["height"], image["width"])
        iou = mask_utils.iou([top["segmentation"]], [gt], [0])[0][0]
        found += iou >= 0.5
    return found / len(truth["images"])


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=150, help="optimiser steps of every training")
    parser.add_argument("--batch-size", type=int, default=4)
    parser.add_argument("--num-images", type=int,
                        help="synthetic images per variant (default: steps x batch size / 2, so that every "
                             "training takes the same number of steps)")
    parser.add_argument("--jobs", type=int, default=2, help="trainings run at a time (one CPU thread each)")
    parser.add_argument("--only", nargs="*", choices=sorted(TRAININGS), help="trainings to run (default all)")
    parser.add_argument("--collect", metavar="DIR",
                        help="only report the trainings that finished in a --keep folder of an earlier run")
    parser.add_argument("--keep", default=os.environ.get("BENCH_SIM2REAL_KEEP"),
                        help="new folder for everything written, to look at afterwards (default: "
                             "$BENCH_SIM2REAL_KEEP, else a temporary one)")
    args = parser.parse_args()
    if args.num_images is None:
        args.num_images = args.steps * args.batch_size // 2
    if args.collect:
        report(collect(Path(args.collect), args.batch_size, args.steps), args.batch_size)
        return 0
    if not CHERRY.is_dir():
        print(f"bench_sim2real: {CHERRY} is absent: nothing measured")
        return 0
    trainings = args.only or list(TRAININGS)
    with tempfile.TemporaryDirectory(prefix="bench_sim2real_") as tmp:
        work = Path(args.keep) if args.keep else Path(tmp)
        if args.keep and work.exists() and any(work.iterdir()):
            raise SystemExit(f"bench_sim2real: --keep {work} is not empty: expected a new or empty folder")
        work.mkdir(parents=True, exist_ok=True)
        log = work / "commands.log"
        train_photos, test_photos = block(work / "photos_train", TRAIN_BLOCK), block(work / "photos_test", TEST_BLOCK)
        run(["synthgen", "cutouts", "--images", str(train_photos / "images"), "--masks", str(train_photos / "masks"),
             "--mask-color", TRUNK_RGB, "--keep-together", "--out", str(work / "foregrounds" / "trunk"),
             "--coco-out", str(train_photos / "annotations.json"), "--backgrounds-out", str(work / "backgrounds"),
             "--quiet"], log)
        run(["synthgen", "cutouts", "--images", str(test_photos / "images"), "--masks", str(test_photos / "masks"),
             "--mask-color", TRUNK_RGB, "--keep-together", "--out", str(work / "test_cutouts" / "trunk"),
             "--coco-out", str(test_photos / "annotations.json"), "--quiet"], log)
        run(["synthgen", "assets", "--out", str(work / "assets"), "--seed", "0"], log)
        real_train, real_test = train_photos / "annotations.json", test_photos / "annotations.json"
        truth = json.loads(real_test.read_text())
        for variant in sorted({TRAININGS[name][0] for name in trainings} - {None}):
            config = work / f"synthgen_{variant}.yaml"
            config.write_text(yaml.safe_dump(merged(SYNTHGEN, VARIANTS[variant]), sort_keys=False))
            run(["synthgen", "generate", "--foregrounds", str(work / "foregrounds"),
                 "--backgrounds", str(work / "backgrounds"), "--distractors", str(work / "assets" / "distractors"),
                 "--config", str(config), "--out", str(work / f"synthetic_{variant}"),
                 "--num-images", str(args.num_images), "--size", SIZE, "--seed", "0", "--workers", "2", "--quiet"],
                log)
        real_photos = len(truth["images"])  # the training block has as many as the test block

        def train_and_score(name: str) -> dict:
            variant, with_real, pretrained = TRAININGS[name]
            train_files = [work / f"synthetic_{variant}" / "annotations.json"] if variant is not None else []
            if with_real:  # half of the samples real when mixed
                repeat = max(1, args.num_images // real_photos) if train_files else 1
                train_files += [real_train] * repeat
            images = sum(len(json.loads(p.read_text())["images"]) for p in train_files)
            epochs = max(1, round(args.steps / math.ceil(images / args.batch_size)))
            run_dir, own_log = work / f"run_{name}", work / f"commands_{name}.log"
            cpu = run(["detect", "train", "--train", *map(str, train_files), "--out", str(run_dir),
                       "--config", str(RECIPE), "--weights", "DEFAULT" if pretrained else "none",
                       # from scratch every stage learns (frozen random filters would be a strawman)
                       *([] if pretrained else ["--set", "model.trainable_backbone_layers=8"]),
                       "--epochs", str(epochs), "--batch-size", str(args.batch_size), "--workers", "0",
                       "--device", "cpu", "--quiet"], own_log)
            preds_file, metrics_file = work / f"predictions_{name}.json", work / f"metrics_{name}.json"
            run(["detect", "predict", "--checkpoint", str(run_dir / "last.pt"), "--images", str(test_photos / "images"),
                 "--data", str(real_test), "--out", str(preds_file), "--score-threshold", "0.05",
                 "--device", "cpu", "--workers", "0", "--quiet"], own_log)
            run(["detect", "eval", "--predictions", str(preds_file), "--data", str(real_test),
                 "--images", str(test_photos / "images"), "--out", str(metrics_file), "--quiet"], own_log)
            row = scored(work, name, truth) | {"cpu": cpu, "steps": epochs * math.ceil(images / args.batch_size),
                                                "images": images}
            (work / f"row_{name}.json").write_text(json.dumps(row))
            return row

        with ThreadPoolExecutor(max_workers=args.jobs) as pool:
            rows = dict(zip(trainings, pool.map(train_and_score, trainings)))
        report(rows, args.batch_size)
    return 0


def scored(work: Path, name: str, truth: dict) -> dict:
    """AP50s and the main-trunk rate of training ``name`` from its files in ``work``."""
    metrics = json.loads((work / f"metrics_{name}.json").read_text())
    predictions = json.loads((work / f"predictions_{name}.json").read_text())
    # No detection at all: eval cannot tell masks were expected, and scores bbox only.
    return {"bbox": metrics["bbox"]["AP50"], "segm": metrics.get("segm", {"AP50": 0.0})["AP50"],
            "rate": main_trunk_rate(predictions, truth)}


def collect(work: Path, batch_size: int, steps: int) -> dict:
    """The rows of the trainings that finished in a kept folder (``--collect``): for a run that was
    stopped before the last training ended; a row without its CPU time (written by an earlier
    version) reports the steps only."""
    truth = json.loads((work / "photos_test" / "annotations.json").read_text())
    rows = {}
    for name in TRAININGS:
        if (work / f"row_{name}.json").is_file():
            rows[name] = json.loads((work / f"row_{name}.json").read_text())
        elif (work / f"metrics_{name}.json").is_file() and (work / f"predictions_{name}.json").is_file():
            rows[name] = scored(work, name, truth) | {"cpu": None, "steps": steps, "images": None}
    return rows


def report(rows: dict, batch_size: int) -> None:
    """Print the figures of the trainings in ``rows`` (``result`` lines for run_all)."""
    for name, row in rows.items():
        what = NAMES[name]
        cpu = "" if row["cpu"] is None else f", {row['cpu'] / 60:.1f} CPU-min"
        print(f"{what}: bbox AP50 {row['bbox']:.3f}, segm AP50 {row['segm']:.3f}, main trunk found "
              f"{100 * row['rate']:.0f} %, {row['steps']} steps of {batch_size}{cpu}")
        result(f"sim2real {what}: bbox AP50 on the real test photos", row["bbox"], "", fmt=".3f",
               key=f"{name}_bbox_ap50")
        result(f"sim2real {what}: segm AP50 on the real test photos", row["segm"], "", fmt=".3f",
               key=f"{name}_segm_ap50")
        result(f"sim2real {what}: main trunk found (top detection's mask IoU >= 0.5)", 100 * row["rate"], "%",
               fmt=".0f", key=f"{name}_main_trunk_pct")
        if row["cpu"] is not None:
            result(f"sim2real {what}: training CPU time ({row['steps']} steps of {batch_size} images)",
                   row["cpu"] / 60.0, "min", key=f"{name}_train_cpu_min")
    for kind in ("bbox", "segm"):
        if "b" in rows and rows["b"][kind]:
            for name, goal in (("a", 0.9), ("c", 1.1)):
                if name in rows:
                    result(f"sim2real {NAMES[name]} / real only, {kind} AP50 (goal >= {goal})",
                           rows[name][kind] / rows["b"][kind], "x", fmt=".2f", key=f"{name}_over_b_{kind}")
    if "a" in rows and "scratch" in rows:
        for kind in ("bbox", "segm"):
            result(f"sim2real synthetic only, pretrained minus from scratch, {kind} AP50",
                   rows["a"][kind] - rows["scratch"][kind], "", fmt=".3f", key=f"pretrained_gain_{kind}_ap50")


if __name__ == "__main__":
    sys.exit(main())
