"""Label efficiency on real photos: how many hand-labelled photos does synthgen save?

Photos: ``--train-images/--train-masks`` and ``--test-images/--test-masks`` (masks carry the
photo's stem; the object is ``--mask-color``), by default the shared cherry blocks: photos 0..39
train, 40..79 test (neighbouring indices show the same tree, so the split is by blocks). For N
labelled photos (the first N training photos), everything is made with the commands a user
would type: ``synthgen cutouts`` of the N photos (trunk cutouts, backgrounds, the N photos as a
COCO set), ``synthgen generate`` (synthetic portrait images), ``detect train``, ``detect
pseudo-label``, ``detect predict`` and ``detect eval`` on the test photos, which are never used
for anything else. Recipes (every one at the same total steps of the same batch size):

* ``a`` synthetic only; ``b`` real only (the N photos);
* ``c`` synthetic + real at once, the photos kept at half of every batch (``--train-share``);
* ``ptft`` synthetic pre-training for half the steps, then fine-tuning on the N photos for the
  other half (``detect train --pretrain``);
* ``best`` ptft's pre-trained model fine-tuned on a mix: the N photos (``BEST_SHARES``), the
  synthetic images, and the training photos beyond N as unlabelled ones, pseudo-labelled by
  ptft's model (``detect pseudo-label``; their masks are never read).

Rows are named ``<recipe>_n<N>`` (``<recipe>`` alone for N = all the training photos, so that
synthetic-only keys start with ``a_`` and real-only ones with ``b_``), ``_<ablation>`` for the
synthgen variants (``ABLATIONS``), ``_s<k>`` for seed k > 0 and ``_<S>steps`` for learning-curve
budgets. Every training writes ``rows/<row>.json`` as it ends. ``--keep DIR`` keeps everything;
run again with the same DIR, a stopped run resumes: finished rows and inputs whose parameters
match are reused, a training that was stopped continues from its ``last.pt``, and a DIR made
with other parameters is refused. Without the data it prints why and records nothing.
Scores: ``sim2real_score`` (AP50s, main trunk found, and the diagnostics); inputs:
``sim2real_inputs``. docs/benchmarks.md, "Sim-to-real on real photos", gives the commands of the
headline table, the seeds, curves and ablations.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shlex
import sys
import tempfile
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(HERE))

from _common import result  # noqa: E402
from sim2real_inputs import ABLATIONS, FEATURES, Bench, reuse, run  # noqa: E402
from sim2real_score import diagnostics, main_trunk_rate, spread  # noqa: E402,F401 (main_trunk_rate: for tests)

CHERRY = ROOT.parent / "shared" / "data" / "trunks" / "cherry"
RECIPE = ROOT / "configs" / "detect" / "maskrcnn_lite0.yaml"
TRUNK_RGB = "128,0,0"  # the trunk's colour in the cherry masks (BGR (0, 0, 128) as OpenCV reads it)

RECIPES = {"a": "synthetic only", "b": "real only", "c": "synthetic + real, real share 0.5",
           "ptft": "synthetic pre-training + real fine-tuning", "best": "ptft + mix with pseudo-labels"}
BEST_SHARES = {"real": 0.6, "synthetic": 0.2, "pseudo": 0.2}  # normalised over the files a row has
PSEUDO_MIN_SCORE = 0.5
HEADLINE = ("a", "b", "ptft", "best")
MIN_STEPS_PER_EPOCH = 10  # a small real set is listed several times, so that an epoch has this many steps


@dataclass(frozen=True)
class Row:
    """One training of the plan."""

    recipe: str
    n: int
    steps: int
    seed: int = 0
    ablation: str = ""

    def name(self, all_photos: int, default_steps: int) -> str:
        parts = [self.recipe if self.n == all_photos else f"{self.recipe}_n{self.n}"]
        parts += [self.ablation] if self.ablation else []
        parts += [f"s{self.seed}"] if self.seed else []
        parts += [f"{self.steps}steps"] if self.steps != default_steps else []
        return "_".join(parts)

    def features(self) -> dict[str, bool]:
        """Which synthgen features this row's synthetic images use."""
        return {name: f.available and ABLATIONS.get(self.ablation) != name for name, f in FEATURES.items()}

    def teacher(self) -> Row:
        return Row("ptft", self.n, self.steps, self.seed, self.ablation)


def parse_ints(text: str, what: str) -> list[int]:
    try:
        values = [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        values = []
    if not values or min(values) < 1:
        raise SystemExit(f"bench_sim2real: {what} {text!r}: expected positive whole numbers, e.g. 150,600,1500")
    return values


def plan(args: argparse.Namespace, all_photos: int) -> dict[str, Row]:
    """The rows the options ask for, dependencies first (``best`` needs its ``ptft`` teacher)."""
    ns = sorted({min(n, all_photos) for n in parse_ints(args.n, "--n")})
    recipes = args.recipes.split(",")
    unknown = sorted(set(recipes) - set(RECIPES))
    if unknown:
        raise SystemExit(f"bench_sim2real: --recipes {args.recipes}: unknown {unknown}; expected some of "
                         f"{', '.join(RECIPES)}")
    seeded = set(args.seed_recipes.split(",")) if args.seed_recipes else set(recipes)
    seed_ns = {min(n, all_photos) for n in parse_ints(args.seed_n, "--seed-n")} if args.seed_n else set(ns)
    rows = [Row(r, n, args.steps, seed) for n in ns for r in recipes
            for seed in range(args.seeds if r in seeded and n in seed_ns else 1)]
    for steps in parse_ints(args.curve, "--curve") if args.curve else []:
        rows += [Row(r, all_photos, steps) for r in ("a", "b")]
    if args.ablations:
        for ablation, feature in ABLATIONS.items():
            if FEATURES[feature].available:
                rows.append(Row(args.ablation_recipe, min(args.ablation_n, all_photos), args.steps, 0, ablation))
            else:
                print(f"bench_sim2real: ablation {ablation} skipped: {FEATURES[feature].what} is not in synthgen yet "
                      "(its Feature is not available)")
    named = {row.name(all_photos, args.steps): row for row in rows}
    if args.only:
        missing = sorted(set(args.only) - set(named))
        if missing:
            raise SystemExit(f"bench_sim2real: --only {' '.join(missing)}: not in this plan; its rows are "
                             f"{' '.join(named)} (--n, --recipes, --seeds, --curve, --ablations make others)")
        named = {k: v for k, v in named.items() if k in args.only}
    for row in list(named.values()):
        if row.recipe == "best":
            named.setdefault(row.teacher().name(all_photos, args.steps), row.teacher())
    # best waits for its teacher; longer trainings start first, so that two jobs end together
    return dict(sorted(named.items(), key=lambda item: (item[1].recipe == "best", -item[1].steps)))


def sizes(files: list[Path]) -> list[int]:
    return [len(json.loads(p.read_text())["images"]) for p in files]


def epochs_for(images: int, steps: int, batch: int) -> tuple[int, int]:
    """Epochs of ``images`` images that come closest to ``steps`` steps, and the steps they are."""
    per_epoch = math.ceil(images / batch)
    epochs = max(1, round(steps / per_epoch))
    return epochs, epochs * per_epoch


def repeated(real: Path, steps: int, batch: int) -> list[Path]:
    """The real set listed often enough for ``MIN_STEPS_PER_EPOCH`` steps an epoch (fewer epochs,
    so fewer checkpoints, for the same samples)."""
    n = sizes([real])[0]
    return [real] * max(1, min(math.ceil(MIN_STEPS_PER_EPOCH * batch / n), steps * batch // max(n, 1)))


def train_row(bench: Bench, name: str, row: Row, rows: dict[str, Row]) -> dict:
    """Train, predict and score one row (reusing its finished row file); returns the row."""
    args = bench.args
    batch, half = args.batch_size, row.steps // 2
    num_images = args.num_images or row.steps * batch // 2
    params = {"recipe": row.recipe, "n": row.n, "steps": row.steps, "seed": row.seed, "ablation": row.ablation,
              "batch_size": batch, "num_images": num_images, "features": row.features(),
              **({"shares": BEST_SHARES} if row.recipe == "best" else {})}
    row_file = bench.work / "rows" / f"{name}.json"
    if reuse(row_file, params):
        return json.loads(row_file.read_text())
    real, test = bench.real(row.n), bench.test_set()
    run_dir, log = bench.work / "runs" / name, bench.work / "runs" / f"{name}.log"
    run_dir.parent.mkdir(exist_ok=True)
    common = ["--out", str(run_dir), "--config", str(RECIPE), "--batch-size", str(batch), "--workers", "0",
              "--device", "cpu", "--set", f"train.seed={row.seed}", "--quiet"]
    common += ["--resume"] if (run_dir / "last.pt").is_file() or (run_dir / "phases.yaml").is_file() else []
    cpu_file, steps = bench.work / "runs" / f"{name}.cpu", 0
    if row.recipe in ("a", "b", "c"):
        files = {"a": lambda: [bench.synthetic(row, num_images)], "b": lambda: repeated(real, row.steps, batch),
                 "c": lambda: [real, bench.synthetic(row, num_images)]}[row.recipe]()
        epochs, steps = epochs_for(sum(sizes(files)), row.steps, batch)
        share = ["--train-share", "0.5", "0.5"] if row.recipe == "c" else []
        run(["detect", "train", "--train", *map(str, files), *share, "--weights", "DEFAULT", "--epochs",
                    str(epochs), *common], log, cpu_file)
    elif row.recipe == "ptft":
        syn, reals = bench.synthetic(row, num_images), repeated(real, half, batch)
        (e1, s1), (e2, s2) = epochs_for(sizes([syn])[0], half, batch), epochs_for(sum(sizes(reals)), half, batch)
        steps = s1 + s2
        run(["detect", "train", "--pretrain", str(syn), "--pretrain-epochs", str(e1), "--train",
                    *map(str, reals), "--epochs", str(e2), "--weights", "DEFAULT", *common], log, cpu_file)
    else:  # best: ptft's pre-trained model, fine-tuned on real + synthetic + pseudo-labelled photos
        teacher_name = row.teacher().name(bench.photos["count"], args.steps)
        teacher = train_row(bench, teacher_name, rows[teacher_name], rows)
        teacher_dir = bench.work / "runs" / teacher_name
        files, shares = [real, bench.synthetic(row, num_images)], [BEST_SHARES["real"], BEST_SHARES["synthetic"]]
        unlabelled = bench.unlabelled(row.n)
        if unlabelled is not None:
            pseudo = unlabelled / f"pseudo_{name}.json"
            if not pseudo.is_file():
                try:
                    run(["detect", "pseudo-label", "--checkpoint", str(teacher_dir / "last.pt"), "--images",
                                str(unlabelled / "images"), "--out", str(pseudo), "--min-score",
                                str(PSEUDO_MIN_SCORE), "--device", "cpu", "--workers", "0", "--quiet"], log, cpu_file)
                except SystemExit:
                    if "no pseudo-labels written" not in log.read_text().splitlines()[-1]:
                        raise
                    print(f"bench_sim2real: {name}: the teacher {teacher_name} labels none of the unlabelled photos "
                          "confidently: fine-tuned without pseudo-labels", flush=True)
            if pseudo.is_file():
                files, shares = files + [pseudo], shares + [BEST_SHARES["pseudo"]]
        epochs, s2 = epochs_for(sum(sizes(files)), half, batch)
        steps = teacher["pretrain_steps"] + s2
        run(["detect", "train", "--train", *map(str, files), "--train-share", *map(str, shares), "--weights",
                    str(teacher_dir / "pretrain" / "last.pt"), "--epochs", str(epochs), *common], log, cpu_file)
    predictions, metrics = run_dir.parent / f"{name}_predictions.json", run_dir.parent / f"{name}_metrics.json"
    run(["detect", "predict", "--checkpoint", str(run_dir / "last.pt"), "--images", str(bench.photos["test_images"]),
         "--data", str(test), "--out", str(predictions), "--score-threshold", "0.05", "--device", "cpu", "--workers",
         "0", "--quiet"], log)
    run(["detect", "eval", "--predictions", str(predictions), "--data", str(test), "--images",
         str(bench.photos["test_images"]), "--out", str(metrics), "--quiet"], log)
    cpu = sum(float(line) for line in cpu_file.read_text().split())
    out = {"params": params, **scored(metrics, predictions, test), "cpu": cpu, "steps": steps,
           "pretrain_steps": s1 if row.recipe == "ptft" else 0}
    row_file.parent.mkdir(exist_ok=True)
    tmp = row_file.with_suffix(".tmp")
    tmp.write_text(json.dumps(out))
    tmp.replace(row_file)
    print(f"bench_sim2real: {name} done", flush=True)
    return out


def scored(metrics_file: Path, predictions_file: Path, truth_file: Path) -> dict:
    """AP50s and the diagnostics of one training from its files."""
    metrics = json.loads(metrics_file.read_text())
    # No detection at all: eval cannot tell masks were expected, and scores bbox only.
    return {"bbox": metrics["bbox"]["AP50"], "segm": metrics.get("segm", {"AP50": 0.0})["AP50"],
            **diagnostics(json.loads(predictions_file.read_text()), json.loads(truth_file.read_text()))}


def photo_folders(args: argparse.Namespace) -> dict | None:
    """The four photo folders (the cherry blocks by default, linked into ``work``), or None."""
    given = [args.train_images, args.train_masks, args.test_images, args.test_masks]
    if any(given) and not all(given):
        raise SystemExit("bench_sim2real: --train-images, --train-masks, --test-images and --test-masks go together")
    if all(given):
        folders = dict(zip(("train_images", "train_masks", "test_images", "test_masks"), map(Path, given)))
        for option, folder in folders.items():
            if not folder.is_dir():
                raise SystemExit(f"bench_sim2real: --{option.replace('_', '-')} {folder}: no such folder")
        return folders
    return None if not CHERRY.is_dir() else {"cherry": CHERRY}


def cherry_blocks(work: Path) -> dict:
    """Links to the cherry photos: 0..39 train, 40..79 test (numbered, so that the first N are 0..N-1)."""
    folders = {}
    for split, indices in (("train", range(0, 40)), ("test", range(40, 80))):
        for kind, ext in (("images", "jpg"), ("masks", "png")):
            folder = work / "photos" / f"{split}_{kind}"
            folder.mkdir(parents=True, exist_ok=True)
            for i in indices:
                link = folder / f"cherry_{i:02d}.{ext}"
                if not link.is_symlink():
                    link.symlink_to(CHERRY / kind / f"cherry_{i}.{ext}")
            folders[f"{split}_{kind}"] = folder
    return folders


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    folders = photo_folders(args)
    if folders is None:
        print(f"bench_sim2real: {CHERRY} is absent: nothing measured")
        return 0
    with tempfile.TemporaryDirectory(prefix="bench_sim2real_") as tmp:
        work = Path(args.keep) if args.keep else Path(tmp)
        work.mkdir(parents=True, exist_ok=True)
        config = {"photos": {k: str(v.resolve()) for k, v in folders.items()}, "mask_color": args.mask_color,
                  "batch_size": args.batch_size}
        if not reuse(work / "bench.json", config):
            if any(work.iterdir()):
                raise SystemExit(f"bench_sim2real: --keep {work} holds files but no bench.json: expected a new or "
                                 "empty folder, or one of an earlier bench_sim2real run")
            (work / "bench.json").write_text(json.dumps(config))
        if "cherry" in folders:
            folders = cherry_blocks(work)
        folders["count"] = len(list(folders["train_images"].iterdir()))
        rows = plan(args, folders["count"])
        bench = Bench(work, args, folders)
        if args.collect:
            done = {name: json.loads((work / "rows" / f"{name}.json").read_text()) for name in rows
                    if (work / "rows" / f"{name}.json").is_file()}
            report(done, rows, args.batch_size)
            return 0
        waves = [[n for n, r in rows.items() if r.recipe != "best"], [n for n, r in rows.items() if r.recipe == "best"]]
        done = {}
        with ThreadPoolExecutor(max_workers=args.jobs) as pool:
            for wave in waves:
                done.update(zip(wave, pool.map(lambda name: train_row(bench, name, rows[name], rows), wave)))
        report(done, rows, args.batch_size)
    return 0


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    for option in ("--train-images", "--train-masks", "--test-images", "--test-masks"):
        parser.add_argument(option, metavar="DIR", help="your photos and masks (default: the shared cherry blocks)")
    parser.add_argument("--mask-color", default=TRUNK_RGB, metavar="R,G,B", help=f"the object in the masks ({TRUNK_RGB})")
    parser.add_argument("--steps", type=int, default=150, help="optimiser steps of every training (default 150)")
    parser.add_argument("--batch-size", type=int, default=4)
    parser.add_argument("--num-images", type=int,
                        help="synthetic images per set (default: steps x batch size / 2: each seen twice by a)")
    parser.add_argument("--jobs", type=int, default=2, help="trainings run at a time (one CPU thread each)")
    parser.add_argument("--n", default="10,40", help="labelled photo counts N (default 10,40; the issue's: 5,10,40)")
    parser.add_argument("--recipes", default=",".join(HEADLINE),
                        help=f"recipes at each N (default {','.join(HEADLINE)}; all: {','.join(RECIPES)})")
    parser.add_argument("--seeds", type=int, default=3,
                        help="seeds of the --seed-recipes rows at --seed-n (mean and spread; default 3)")
    parser.add_argument("--seed-recipes", default="a,b", metavar="R,R",
                        help="recipes whose rows get --seeds seeds (default a,b; empty: all --recipes)")
    parser.add_argument("--seed-n", default="10", metavar="N,N",
                        help="N of the seeded rows (default 10: few labels, where spreads matter most; empty: all --n)")
    parser.add_argument("--curve", metavar="S,S,...", default="600",
                        help="also synthetic only and real only on all the training photos at these step budgets "
                             "(default 600; e.g. 150,600,1500; empty: none)")
    parser.add_argument("--ablations", action=argparse.BooleanOptionalAction, default=True,
                        help="also --ablation-recipe with each synthgen feature off, at --ablation-n photos (default on)")
    parser.add_argument("--ablation-recipe", default="a", choices=sorted(RECIPES),
                        help="the recipe the ablations change (default a: synthetic only, the one the features "
                             "make; it was the best at the default budget)")
    parser.add_argument("--headline", action="store_true",
                        help="the headline table only (N = 10 and 40 x a, b, ptft, best, one seed): no extra seeds, "
                             "curve or ablations")
    parser.add_argument("--ablation-n", type=int, default=10, help="N of the ablation rows (default 10)")
    parser.add_argument("--only", nargs="+", metavar="ROW", help="only these rows of the plan (and best's teacher)")
    parser.add_argument("--collect", action="store_true", help="report the finished rows of --keep; train nothing")
    parser.add_argument("--keep", default=os.environ.get("BENCH_SIM2REAL_KEEP"),
                        help="folder for everything written; an earlier run's folder resumes it (default: "
                             "$BENCH_SIM2REAL_KEEP, else a temporary one)")
    if argv is None:  # under make bench (run_all passes no arguments): $BENCH_SIM2REAL_ARGS, e.g. --collect
        argv = sys.argv[1:] + shlex.split(os.environ.get("BENCH_SIM2REAL_ARGS", ""))
    args = parser.parse_args(argv)
    if args.headline:
        args.seeds, args.curve, args.ablations = 1, "", False
    if args.collect and not args.keep:
        parser.error("--collect reports the rows of a --keep folder: give --keep")
    if args.steps < 2 or args.seeds < 1 or args.jobs < 1:
        parser.error("--steps >= 2, --seeds >= 1 and --jobs >= 1 expected")
    return args


def report(done: dict[str, dict], rows: dict[str, Row], batch_size: int) -> None:
    """Print the figures of the finished rows (``result`` lines for run_all), then the seeds' spreads."""
    for name, row in done.items():
        what = f"{RECIPES[rows[name].recipe]}, N={rows[name].n}" + (f", {rows[name].ablation}" if rows[name].ablation
                                                                      else "")
        what += f", seed {rows[name].seed}" if rows[name].seed else ""
        what += f", {rows[name].steps} steps" if name.endswith(f"_{rows[name].steps}steps") else ""
        print(f"{name} ({what}): bbox AP50 {row['bbox']:.3f}, segm AP50 {row['segm']:.3f}, main trunk found "
              f"{100 * row['rate']:.0f} %, top IoU {row['top_iou']:.2f}, {row['per_trunk']:.2f} detections per trunk, "
              f"{row['elsewhere']:.2f} elsewhere per photo, {row['steps']} steps of {batch_size}, "
              f"{row['cpu'] / 60:.1f} CPU-min")
        figures = (("bbox AP50", row["bbox"], "", ".3f", "bbox_ap50"), ("segm AP50", row["segm"], "", ".3f", "segm_ap50"),
                   ("top detection's mask IoU, median", row["top_iou"], "", ".2f", "top_iou"),
                   ("detections (score >= 0.5) per labelled trunk", row["per_trunk"], "", ".2f", "per_trunk"),
                   ("detections (score >= 0.5) off the labelled trunks per photo", row["elsewhere"], "", ".2f",
                    "elsewhere"),
                   (f"training CPU time ({row['steps']} steps of {batch_size})", row["cpu"] / 60, "min", ".3g",
                    "train_cpu_min"),
                   ("main trunk found (top detection's mask IoU >= 0.5)", 100 * row["rate"], "%", ".0f",
                    "main_trunk_pct"))
        for figure, value, unit, fmt, key in figures:
            result(f"sim2real {what}: {figure}", value, unit, fmt=fmt, key=f"{name}_{key}")
    for name, row in rows.items():  # each recipe over real only on the same photos, steps and seed
        base = Row("b", row.n, row.steps, row.seed)
        base_name = next((n for n, r in rows.items() if r == base), None)
        if row.recipe != "b" and not row.ablation and name in done and base_name in done:
            for kind in ("bbox", "segm"):
                if done[base_name][kind]:
                    result(f"sim2real {name} / {base_name}, {kind} AP50", done[name][kind] / done[base_name][kind],
                           "x", fmt=".2f", key=f"{name}_over_{base_name}_{kind}")
    seeded: dict[str, list[str]] = {}
    for name, row in rows.items():
        if row.seed == 0 and name in done:
            seeded[name] = [other for other, r in rows.items() if other in done and
                            (r.recipe, r.n, r.steps, r.ablation) == (row.recipe, row.n, row.steps, row.ablation)]
    for name, members in seeded.items():
        if len(members) > 1:
            for kind, key, scale in (("segm AP50", "segm", 1), ("main trunk found", "rate", 100)):
                mean, sd = spread([scale * done[m][key] for m in members])
                slug = "main_trunk_pct" if key == "rate" else "segm_ap50"
                unit, fmt = ("%", ".1f") if scale > 1 else ("", ".3f")
                result(f"sim2real {name}: {kind}, mean of {len(members)} seeds", mean, unit, fmt=fmt,
                       key=f"{name}_seeds_mean_{slug}")
                result(f"sim2real {name}: {kind}, standard deviation of {len(members)} seeds", sd, unit, fmt=fmt,
                       key=f"{name}_seeds_sd_{slug}")


if __name__ == "__main__":
    sys.exit(main())
