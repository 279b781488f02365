"""The inputs bench_sim2real makes in its --keep folder: synthgen's realism features (the table
to fix when synthgen's planned interface lands), and the stages (photo links, cutouts, fitted
layouts, synthetic sets), each made once and marked done by its ``params.json``."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import threading
from dataclasses import dataclass, field
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
SIZE = "240x432"  # synthetic portrait frames of the photos' aspect (0.56)

# The synthetic images: the hand-set layout (one to three trunks standing at the bottom of the
# frame, most of its height) where no fitted layout is used, and the other sections always.
LAYOUT = {"objects": {"min_count": 1, "max_count": 3, "negative_fraction": 0.05, "height_mode": "fraction",
                      "height_range": [0.5, 1.0]},
          "placement": {"mode": "ground", "ground_band": [0.8, 1.05]}}
FIT_JITTER = {"layout": {"size_jitter": 0.15, "position_jitter": 0.05}}
SYNTHGEN = {"distractors": {"min_count": 0, "max_count": 2}, "jpeg": {"probability": 0.8, "quality_range": [50, 95]}}


@dataclass(frozen=True)
class Feature:
    """One synthgen realism feature: how the benchmark turns it on (off is synthgen's default)."""

    what: str
    available: bool  # False until synthgen has it: the feature stays off and its ablation row is skipped
    cutouts: tuple[str, ...] = ()  # extra `synthgen cutouts` arguments ({occluders} = the occluder folder)
    generate: tuple[str, ...] = ()  # extra `synthgen generate` arguments
    config: dict = field(default_factory=dict)  # synthgen config changes


# synthgen's realism features (issue 18), each with how the benchmark turns it on; off is
# synthgen's default, so an ablation row leaves the feature's flags out. "fit" also runs
# `synthgen fit --coco PHOTOS.json --config base.yaml --out fitted.yaml`, whose empirical layout
# replaces LAYOUT's hand-set ranges. {occluders} and {context} are folders of the cutouts stage.
BRANCHES = ("--{kind}-color", "0,128,0", "--{kind}-color", "0,0,128")  # branches and limbs (RGB)
FEATURES = {
    "fit": Feature("layout fitted to the labelled photos", True),
    "inpaint": Feature("whole-photo backgrounds, objects inpainted", True, cutouts=("--backgrounds-mode", "inpaint")),
    "context": Feature("whole-tree cutouts (branches attached to each trunk)", True,
                       cutouts=("--context-out", "{context}/trunk", *(a.format(kind="context") for a in BRANCHES),
                                "--context-matte"),
                       generate=("--foreground-context", "{context}")),
    "occluders": Feature("branch and limb occluders", True,
                         cutouts=("--occluders-out", "{occluders}", *(a.format(kind="occluder") for a in BRANCHES)),
                         generate=("--occluders", "{occluders}"),
                         config={"occluders": {"probability": 0.7, "count_range": [1, 3], "size_range": [0.7, 1.3],
                                               "rotation_deg": 180.0, "flip_probability": 0.5}}),
    "color": Feature("colour matched to the background", True,
                     config={"colour_match": {"probability": 0.5, "strength_range": [0.2, 0.5]}}),
    "distractors": Feature("distractors", True),
    "jpeg": Feature("JPEG round trip", True),
    "blend": Feature("blend mix (not hard paste only)", True),
}
CUTOUT_FEATURES = tuple(k for k, f in FEATURES.items() if f.cutouts)  # features that change the cutouts stage
OFF = {"distractors": {"distractors": {"min_count": 0, "max_count": 0}}, "jpeg": {"jpeg": {"probability": 0.0}},
       "blend": {"blending": {"hard": 1.0, "gaussian": 0.0, "poisson": 0.0, "motion": 0.0}}}
ABLATIONS = {f"no{name}": name for name in FEATURES}  # ablation -> the feature it turns off

def run(argv: list[str], log: Path, cpu_file: Path | None = None) -> float:
    """Run one synthloc command (``python -m``, one CPU thread), its output into ``log``; returns
    its CPU seconds (of that process alone, so that parallel trainings are told apart), which are
    also added to ``cpu_file`` whether it succeeds or not (a stopped training's part counts)."""
    env = dict(os.environ, OMP_NUM_THREADS="1", PYTHONPATH=str(ROOT))
    with log.open("a") as out:
        out.write("$ " + " ".join(argv) + "\n")
        out.flush()
        process = subprocess.Popen([sys.executable, "-m", *argv], stdout=out, stderr=subprocess.STDOUT, cwd=ROOT,
                                   env=env)
        _, status, usage = os.wait4(process.pid, 0)
        process.returncode = os.waitstatus_to_exitcode(status)
    if cpu_file is not None:
        with cpu_file.open("a") as out:
            out.write(f"{usage.ru_utime + usage.ru_stime:.2f}\n")
    if process.returncode != 0:
        raise SystemExit(f"bench_sim2real: {' '.join(argv[:2])} failed (exit {process.returncode}); see {log}")
    return usage.ru_utime + usage.ru_stime


def merged(base: dict, changes: dict) -> dict:
    out = json.loads(json.dumps(base))
    for section, values in changes.items():
        out.setdefault(section, {}).update(values)
    return out


def reuse(path: Path, params: dict) -> bool:
    """Whether ``path`` (a stage's ``params.json`` or a row file) holds what ``params`` make.

    Raises:
        SystemExit: it was made with other parameters (a --keep folder of another configuration).
    """
    if not path.is_file():
        return False
    saved = json.loads(path.read_text())
    saved = saved.get("params", saved)
    if saved != json.loads(json.dumps(params)):
        changed = sorted(k for k in set(saved) | set(params) if saved.get(k) != params.get(k))
        raise SystemExit(f"bench_sim2real: {path} was made with other parameters ({', '.join(changed)}: "
                         f"{[saved.get(k) for k in changed]}, now {[params.get(k) for k in changed]}): this --keep "
                         "folder holds another configuration; give a new --keep folder")
    return True


class Bench:
    """The --keep folder: stages made once (each marked done by its ``params.json``) and rows."""

    def __init__(self, work: Path, args: argparse.Namespace, photos: dict[str, Path]) -> None:
        self.work, self.args, self.photos = work, args, photos
        self.log = work / "commands.log"
        self.locks: dict[str, threading.Lock] = {}
        self.guard = threading.Lock()
        self.train_stems = sorted(p.stem for p in photos["train_images"].iterdir())

    def stage(self, name: str, params: dict, make) -> Path:
        """``work/name`` made by ``make(folder)`` once; a stopped make is started again."""
        with self.guard:
            lock = self.locks.setdefault(name, threading.Lock())
        with lock:
            folder = self.work / name
            if reuse(folder / "params.json", params):
                return folder
            if folder.exists():
                shutil.rmtree(folder)  # what a stopped run left of this stage (only this benchmark writes here)
            folder.mkdir(parents=True)
            make(folder)
            (folder / "params.json").write_text(json.dumps(params))
            return folder

    def links(self, folder: Path, stems: list[str], kinds=("images", "masks")) -> None:
        for kind in kinds:
            (folder / kind).mkdir()
            source = self.photos[f"train_{kind}"]
            by_stem = {p.stem: p for p in source.iterdir()}
            for stem in stems:
                (folder / kind / by_stem[stem].name).symlink_to(by_stem[stem].resolve())

    def cutouts(self, images: Path, masks: Path, out: Path, *extra: str) -> None:
        run(["synthgen", "cutouts", "--images", str(images), "--masks", str(masks), "--mask-color",
             self.args.mask_color, "--keep-together", "--out", str(out), "--quiet", *extra], self.log)

    def test_set(self) -> Path:
        """The test photos as a COCO set (``test/annotations.json``)."""
        def make(folder):
            self.cutouts(self.photos["test_images"], self.photos["test_masks"], folder / "cutouts" / "trunk",
                         "--coco-out", str(folder / "annotations.json"))
        return self.stage("test", {"images": str(self.photos["test_images"])}, make) / "annotations.json"

    def real(self, n: int) -> Path:
        """The first N training photos as a COCO set."""
        def make(folder):
            self.links(folder, self.train_stems[:n])
            self.cutouts(folder / "images", folder / "masks", folder / "cutouts" / "trunk", "--coco-out",
                         str(folder / "annotations.json"))
        return self.stage(f"real_n{n}", {"stems": self.train_stems[:n]}, make) / "annotations.json"

    def unlabelled(self, n: int) -> Path | None:
        """The training photos beyond N, images only (None when there are none)."""
        stems = self.train_stems[n:]
        if not stems:
            return None
        return self.stage(f"unlabelled_n{n}", {"stems": stems}, lambda f: self.links(f, stems, ("images",)))

    def synthetic(self, row: Row, num_images: int) -> Path:
        """The synthetic set of a row's N photos, features and seed."""
        features = row.features()
        real = self.real(row.n)
        cut_key = f"cut_n{row.n}" + "".join(f"_{k}" for k in CUTOUT_FEATURES if features[k])

        def folders(arg: str, folder: Path) -> str:
            return arg.replace("{occluders}", str(folder / "occluders")).replace("{context}", str(folder / "context"))

        def make_cutouts(folder):
            extra = [folders(a, folder) for k in CUTOUT_FEATURES if features[k] for a in FEATURES[k].cutouts]
            self.cutouts(real.parent / "images", real.parent / "masks", folder / "foregrounds" / "trunk",
                         "--backgrounds-out", str(folder / "backgrounds"), *extra)
        cut = self.stage(cut_key, {"n": row.n, **{k: features[k] for k in CUTOUT_FEATURES}}, make_cutouts)
        assets = self.stage("assets", {"seed": 0}, lambda f: run(["synthgen", "assets", "--out", str(f), "--seed", "0"],
                                                                 self.log))
        layout = LAYOUT
        if features["fit"]:
            def make_fit(folder):
                (folder / "base.yaml").write_text(yaml.safe_dump(LAYOUT, sort_keys=False))
                run(["synthgen", "fit", "--coco", str(real), "--config", str(folder / "base.yaml"), "--out",
                     str(folder / "fitted.yaml"), "--quiet"], self.log)
            fit = self.stage(f"fit_n{row.n}", {"n": row.n, "base": LAYOUT}, make_fit)
            # A few photos give a few rows: jitter them more than synthgen's default so that N = 10
            # photos do not fix ten exact frames.
            layout = merged(yaml.safe_load((fit / "fitted.yaml").read_text()), FIT_JITTER)
        config = merged(layout, SYNTHGEN)
        for name, on in features.items():
            config = merged(config, FEATURES[name].config if on else OFF.get(name, {}))
        off = "".join(f"_no{k}" for k, on in features.items() if not on and FEATURES[k].available)
        extra = [folders(a, cut) for k, on in features.items() if on for a in FEATURES[k].generate]

        def make(folder):
            (folder / "synthgen.yaml").write_text(yaml.safe_dump(config, sort_keys=False))
            run(["synthgen", "generate", "--foregrounds", str(cut / "foregrounds"), "--backgrounds",
                 str(cut / "backgrounds"), "--distractors", str(assets / "distractors"), "--config",
                 str(folder / "synthgen.yaml"), "--out", str(folder / "data"), "--num-images", str(num_images),
                 "--size", SIZE, "--seed", str(row.seed), "--workers", "2", "--quiet", *extra], self.log)
        params = {"n": row.n, "seed": row.seed, "num_images": num_images, "config": config, "extra": extra}
        return self.stage(f"syn_n{row.n}{off}_s{row.seed}_{num_images}", params, make) / "data" / "annotations.json"
