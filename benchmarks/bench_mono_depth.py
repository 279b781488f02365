"""Depth from one camera: the depth head, the ground plane and ``stereo localize --depth auto``,
against stereo on the same objects (issue 14).

Data (``synthgen --stereo``, ``--size`` 320x240, a 60-degree camera 1.6 m above flat ground,
objects at 2-15 m, default assets otherwise):

- training: ``--train-images`` scenes (seed 1); depth labels from their exact disparity
  (``stereo depth-labels --disparity``);
- test: ``--test-images`` scenes of an unseen seed (2);
- "the user's rig": the same camera on other assets (``synthgen assets --seed 5``: other
  backgrounds, trunks and distractors), ``--user-pairs`` unlabelled pairs (seed 3) whose
  pseudo-labels come from ``stereo depth-labels --left --right`` (the accurate preset's confident
  matches), and ``--test-images`` held-out pairs (seed 4) with ground truth, to score on.

Three trainings of one fixed budget each (``--epochs`` over the training scenes, the same seed,
``--model``/``--backbone``/``--weights``/``--fpn-channels``, default Mask R-CNN on the ImageNet
EfficientNet-Lite0 with a 128-channel FPN, batch 2, SGD, no scale jitter: a crop moves the
horizon, the ground's depth cue): ``joint`` (inverse-depth head on the synthetic labels plus, each
step, a batch of the user's pairs with their pseudo-labels, ``--depth-images``), ``synthetic``
(the same without the user's pairs) and ``detector`` (no depth head). Their CPU time, and the
whole benchmark's, are reported (budget: 15 CPU minutes).

Figures:
- dense depth on the test scenes (``stereo eval-depth``'s figures, means over the images, true
  depth 2-15 m), over all those pixels and over the objects' pixels only (the ground dominates
  the pixel count); stereo's own map (accurate preset, ``stereo disparity``) on the same pixels,
  and a baseline without learning: per image row, the training labels' median depth;
- on the user's held-out pairs: the same, ``synthetic`` against ``joint`` (what the pseudo-labels
  bring), and what the pseudo-labels themselves get right;
- per object (the ground-truth masks serve as detections, so that the figures measure depth and
  not the detector): ``depth_mono_m`` (median of the map over the eroded mask) and
  ``depth_ground_m``, median relative error, with the rig's plane (``stereo ground`` on the
  user's pairs: what a user would fit once), synthgen's exact camera plane (an upper bound: the
  objects stand exactly on it) and a plane fitted to each test pair; stereo (accurate preset) on
  the same objects; the model's own detections (score >= 0.5) matched by mask IoU >= 0.5, with
  their ``depth_mono_m`` and ``depth_ground_m``;
- ``--depth auto``: every other test pair gets a fogged right view (blur sigma 8 px and 10 %
  contrast: stereo finds no match), ``stereo localize --depth auto --ground ground.yaml`` (the
  rig's plane) on the ground-truth masks with the joint model's ``depth_mono_m``: of the objects
  stereo leaves without depth there (auto's stereo keeps confident matches only), the share that
  get one, and its median error (``stereo eval-localization``'s ``fallback``), with the default
  fallback order (ground, then mono) and with mono alone;
- detection: box and mask AP (COCO, score threshold 0.05) on the test scenes of ``detector``
  against ``synthetic`` and ``joint`` (margin: at most 0.03 AP lower with the head), and the
  head's inference overhead: the joint model with and without its head (same weights), CPU time
  per image (8 test images) at score threshold 0.5, the fastest of three alternating passes.

Goals (issue 14): dense AbsRel <= 0.10 and delta1 >= 0.90; per-detection mono <= 8 %, ground
<= 5 %; auto recovers >= 90 % with a median error <= 10 %; inference overhead <= 15 %.

Usage: ``python benchmarks/bench_mono_depth.py [--epochs E] [--train-images N] [--keep DIR]``.
"""

from __future__ import annotations

import argparse
import json
import logging
import resource
import shutil
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np
import torch
import yaml

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent))

from _common import result  # noqa: E402

from detect.data import load_coco_images  # noqa: E402
from detect.depth_head import detection_depths  # noqa: E402
from detect.evaluate import evaluate_predictor  # noqa: E402
from detect.models import build_model  # noqa: E402
from detect.predict import Predictor, coco_results  # noqa: E402
from detect.train import train  # noqa: E402
from stereo.cli import main as stereo  # noqa: E402
from stereo.evaluate import depth_map_metrics, mean_depth_metrics  # noqa: E402
from stereo.io import read_calibration  # noqa: E402
from stereo.rectify import rectification  # noqa: E402
from synthgen.cli import main as synthgen  # noqa: E402
from synthloc import coco  # noqa: E402
from synthloc.boxes import boxes_xywh_to_xyxy  # noqa: E402
from synthloc.config import from_dict  # noqa: E402
from synthloc.fileio import read_pfm, write_json_atomic  # noqa: E402
from synthloc.masks import decode_segmentation  # noqa: E402

SCENE = {"camera": {"hfov_deg": 60.0, "height_m": 1.6, "pitch_deg": 0.0},
         "scene": {"depth_range_m": [2.0, 15.0]},
         "objects": {"max_count": 5, "negative_fraction": 0.0},
         "blending": {"poisson": 0.0}}
DEPTH_RANGE = (2.0, 15.0)
KEYS = ("abs_rel", "sq_rel", "rmse_m", "rmse_log", "log10", "delta1", "delta2", "delta3")


def cpu_seconds() -> float:
    """CPU seconds of this process and its finished children (DataLoader workers, if any)."""
    return sum(u.ru_utime + u.ru_stime for u in (resource.getrusage(resource.RUSAGE_SELF),
                                                  resource.getrusage(resource.RUSAGE_CHILDREN)))


def generate(assets: Path, out: Path, n: int, seed: int, size: str, config: Path) -> Path:
    assert synthgen(["generate", "--foregrounds", str(assets / "foregrounds"), "--backgrounds",
                     str(assets / "backgrounds"), "--distractors", str(assets / "distractors"), "--out", str(out),
                     "--num-images", str(n), "--size", size, "--seed", str(seed), "--stereo", "--config", str(config),
                     "--quiet", "--overwrite"]) == 0
    return out


def train_run(out: Path, args, data: Path, depth_head: str, labels: Path | None = None,
              user: tuple[Path, Path] | None = None) -> tuple[Path, float]:
    """One training; ``labels``: the training scenes' depth labels, ``user``: (stereo set, its
    pseudo-labels), whose left views are trained on as ``--depth-images``."""
    from detect.config import DetectConfig

    model = {"name": args.model, "backbone": args.backbone, "weights": args.weights, "image_size": args.image_size,
             "depth_head": depth_head, "proposals_train": 300, "proposals_test": 100, "roi_samples_per_image": 64}
    if args.fpn_channels:
        model["fpn_channels"] = args.fpn_channels
    cfg = from_dict(DetectConfig, {
        "model": model,
        "data": {"batch_size": 2, "workers": 0, "augment": {"scale_range": [1.0, 1.0]}},
        "optim": {"name": args.optim, "lr": args.lr, "warmup_iters": 20, "schedule": "cosine"},
        "train": {"epochs": args.epochs, "device": "cpu", "seed": 0},
    })
    started = cpu_seconds()
    train(cfg, train_path=data / "annotations.json", out_dir=out, quiet=True,
          depth_labels=labels if user is None else [labels, user[1]],
          depth_images=None if user is None else user[0] / "images")
    return out / "last.pt", cpu_seconds() - started


def make_labels(train_set: Path, user_set: Path, work: Path) -> tuple[Path, Path]:
    """The training scenes' exact depth labels and the user's pairs' pseudo-labels, each in its own
    folder (``stereo depth-labels``); (labels, pseudo-labels)."""
    labels, pseudo = work / "labels", work / "pseudo_labels"
    assert stereo(["depth-labels", "--calib", str(train_set / "calib.yaml"), "--disparity",
                   str(train_set / "disparity"), "--out", str(labels), "--quiet"]) == 0
    assert stereo(["depth-labels", "--calib", str(user_set / "calib.yaml"), "--left", str(user_set / "images"),
                   "--right", str(user_set / "right"), "--out", str(pseudo), "--quiet"]) == 0
    return labels, pseudo


def true_depth(folder: Path, image: dict, geometry) -> np.ndarray:
    return geometry.depth_from_disparity(read_pfm(folder / "disparity" / image["disparity_file_name"]))


def row_prior(labels: Path, folder: Path) -> np.ndarray:
    """The baseline: per image row, the median depth label of the training scenes, (H,) metres."""
    names = [Path(im["file_name"]).stem for im in coco.load_dataset(folder / "annotations.json")["images"]]
    return np.nanmedian(np.stack([read_pfm(labels / f"{name}.pfm") for name in names]), axis=(0, 2))


def dense(predict, folder: Path) -> tuple[dict, dict, dict]:
    """Depth maps of a stereo set's left views; (all-pixel figures, object-pixel figures, maps).

    Args:
        predict: a Predictor, or an (H,) row prior (the baseline).
    """
    dataset = coco.load_dataset(folder / "annotations.json")
    geometry = rectification(read_calibration(folder / "calib.yaml")).geometry
    by_image = coco.annotations_by_image(dataset)
    everything, objects, maps = [], [], {}
    for image in dataset["images"]:
        if isinstance(predict, np.ndarray):
            maps[image["id"]] = np.repeat(predict[:, None], image["width"], axis=1).astype(np.float32)
        else:
            maps[image["id"]] = predict(cv2.imread(str(folder / "images" / image["file_name"]))).depth_map_m
        depth_map = maps[image["id"]]
        truth = true_depth(folder, image, geometry)
        everything.append(depth_map_metrics(depth_map, truth, min_depth_m=DEPTH_RANGE[0], max_depth_m=DEPTH_RANGE[1]))
        annotations = by_image[image["id"]]
        if annotations:
            mask = np.any([decode_segmentation(a["segmentation"], image["height"], image["width"])
                           for a in annotations], axis=0)
            objects.append(depth_map_metrics(depth_map, truth, mask, min_depth_m=DEPTH_RANGE[0],
                                             max_depth_m=DEPTH_RANGE[1]))
    return mean_depth_metrics(everything), mean_depth_metrics(objects), maps


def object_errors(folder: Path, maps: dict) -> list[float]:
    """Relative errors of depth_mono_m on the ground-truth masks (objects at 2-15 m)."""
    dataset = coco.load_dataset(folder / "annotations.json")
    errors = []
    for image in dataset["images"]:
        annotations = [a for a in coco.annotations_by_image(dataset)[image["id"]]
                       if DEPTH_RANGE[0] <= a["depth_m"] <= DEPTH_RANGE[1]]
        if not annotations:
            continue
        masks = np.stack([decode_segmentation(a["segmentation"], image["height"], image["width"])
                          for a in annotations]).astype(bool)
        boxes = boxes_xywh_to_xyxy(np.array([a["bbox"] for a in annotations], np.float64))
        depth = detection_depths(maps[image["id"]], boxes, masks)
        truth = np.array([a["depth_m"] for a in annotations])
        errors += list(np.abs(depth - truth) / truth)
    return errors


def own_detections(predictor: Predictor, folder: Path, out: Path) -> Path:
    """The model's own detections on a stereo set's left views, as ``detect predict`` writes them."""
    entries = []
    for image in coco.load_dataset(folder / "annotations.json")["images"]:
        dets = predictor(cv2.imread(str(folder / "images" / image["file_name"])))
        entries += coco_results(dets, file_name=image["file_name"])
    write_json_atomic(out, entries)
    return out


def gt_detections(folder: Path, out: Path, maps: dict | None = None) -> Path:
    """The ground-truth masks as a detections file, with the model's depth_mono_m when given."""
    dataset = coco.load_dataset(folder / "annotations.json")
    entries = []
    for image in dataset["images"]:
        annotations = coco.annotations_by_image(dataset)[image["id"]]
        depth = None
        if maps is not None and annotations:
            masks = np.stack([decode_segmentation(a["segmentation"], image["height"], image["width"])
                              for a in annotations]).astype(bool)
            boxes = boxes_xywh_to_xyxy(np.array([a["bbox"] for a in annotations], np.float64))
            depth = detection_depths(maps[image["id"]], boxes, masks)
        for k, a in enumerate(annotations):
            entry = {"file_name": image["file_name"], "category_id": a["category_id"], "bbox": a["bbox"],
                     "score": 1.0, "segmentation": a["segmentation"]}
            if depth is not None and np.isfinite(depth[k]):
                entry["depth_mono_m"] = round(float(depth[k]), 4)
            entries.append(entry)
    write_json_atomic(out, entries)
    return out


def localize(folder: Path, detections: Path, out: Path, right: Path | None = None, *extra: str) -> dict:
    """stereo localize on the ground-truth masks, then eval-localization; the figures."""
    assert stereo(["localize", "--calib", str(folder / "calib.yaml"), "--left", str(folder / "images"), "--right",
                   str(right or folder / "right"), "--detections", str(detections), "--out", str(out),
                   "--quiet", *extra]) == 0
    figures = out.with_suffix(".eval.json")
    assert stereo(["eval-localization", "--results", str(out), "--gt", str(folder / "annotations.json"), "--json",
                   str(figures), "--quiet"]) == 0
    return json.loads(figures.read_text())


def fog(folder: Path, out: Path) -> Path:
    """The right views, every other one fogged over (blur and 10 % contrast): stereo fails there."""
    out.mkdir(parents=True, exist_ok=True)
    for k, path in enumerate(sorted((folder / "right").iterdir())):
        image = cv2.imread(str(path))
        if k % 2 == 0:
            blurred = cv2.GaussianBlur(image, (0, 0), 8).astype(np.float32)
            image = np.clip(128 + 0.1 * (blurred - 128), 0, 255).astype(np.uint8)
        cv2.imwrite(str(out / path.name), image)
    return out


def detection_ap(checkpoint: Path, folder: Path) -> dict:
    """COCO box and mask AP of a checkpoint on a stereo set's left views (score threshold 0.05)."""
    predictor = Predictor.from_checkpoint(checkpoint, device="cpu", score_threshold=0.05)
    metrics = evaluate_predictor(predictor, load_coco_images(folder / "annotations.json"))
    return {iou: metrics[iou]["AP"] for iou in ("bbox", "segm") if iou in metrics}


def stereo_dense(folder: Path, out: Path) -> dict:
    """``stereo disparity`` (accurate preset) on a stereo set, scored as depth by ``stereo eval-depth``."""
    assert stereo(["disparity", "--calib", str(folder / "calib.yaml"), "--left", str(folder / "images"), "--right",
                   str(folder / "right"), "--out", str(out), "--quiet"]) == 0
    figures = out.with_suffix(".json")
    assert stereo(["eval-depth", "--pred-disparity", str(out), "--gt-disparity", str(folder / "disparity"), "--calib",
                   str(folder / "calib.yaml"), "--min-depth", str(DEPTH_RANGE[0]), "--max-depth", str(DEPTH_RANGE[1]),
                   "--json", str(figures), "--quiet"]) == 0
    return json.loads(figures.read_text())


def overhead(checkpoint: Path, folder: Path) -> tuple[float, float]:
    """CPU ms per image of the joint model with and without its depth head (same weights)."""
    with_head = Predictor.from_checkpoint(checkpoint, device="cpu", score_threshold=0.5)
    spec = with_head.spec.replace(depth_head="none")
    bare = build_model(spec)
    bare.load_state_dict({k: v for k, v in with_head.model.state_dict().items() if not k.startswith("depth_head.")})
    categories = [{"id": i, "name": name} for i, name in with_head.categories.items()]
    without = Predictor(bare, spec, categories, device="cpu", score_threshold=0.5)
    images = [cv2.imread(str(p)) for p in sorted((folder / "images").iterdir())[:8]]
    times = {"with": [], "without": []}
    torch.set_num_threads(1)
    for _ in range(3):
        for name, predictor in (("without", without), ("with", with_head)):
            predictor(images[0])  # warm up
            start = cpu_seconds()
            for image in images:
                predictor(image)
            times[name].append(1000.0 * (cpu_seconds() - start) / len(images))
    return min(times["with"]), min(times["without"])


def report_dense(label: str, figures: dict, key_prefix: str) -> None:
    for key in KEYS:
        value = figures[key]
        percent = key.startswith("delta")
        result(f"{label}: {key}", 100 * value if percent else value, "%" if percent else ("m" if key == "rmse_m" else ""),
               fmt=".1f" if percent else ".3f", key=f"{key_prefix}_{key}")


def median_percent(values: list[float]) -> float:
    return 100.0 * float(np.median(values)) if values else float("nan")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--train-images", type=int, default=96)
    parser.add_argument("--test-images", type=int, default=16)
    parser.add_argument("--user-pairs", type=int, default=24)
    parser.add_argument("--epochs", type=int, default=2)
    parser.add_argument("--size", default="320x240")
    parser.add_argument("--image-size", type=int, default=320)
    parser.add_argument("--model", default="maskrcnn")
    parser.add_argument("--backbone", default="efficientnet_lite0")
    parser.add_argument("--weights", default="DEFAULT")
    parser.add_argument("--fpn-channels", type=int, default=128, help="model.fpn_channels (0: the model's default)")
    parser.add_argument("--optim", default="sgd")
    parser.add_argument("--lr", type=float, default=0.01)
    parser.add_argument("--keep", help="keep the data and runs in this folder")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.WARNING)
    torch.set_num_threads(1)
    work = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="bench_mono_"))
    work.mkdir(parents=True, exist_ok=True)
    started = cpu_seconds()
    try:
        run(args, work)
        result("the whole benchmark's CPU time (budget 15 min)", (cpu_seconds() - started) / 60, "CPU min", fmt=".1f",
               key="cpu_total")
    finally:
        if not args.keep:
            shutil.rmtree(work, ignore_errors=True)
    return 0


def run(args, work: Path) -> None:
    config = work / "scene.yaml"
    config.write_text(yaml.safe_dump(SCENE))
    assets, user_assets = work / "assets", work / "assets_user"
    for folder, seed in ((assets, 0), (user_assets, 5)):
        if not (folder / "foregrounds").is_dir():
            assert synthgen(["assets", "--out", str(folder), "--seed", str(seed), "--quiet"]) == 0
    train_set = generate(assets, work / "train", args.train_images, 1, args.size, config)
    test_set = generate(assets, work / "test", args.test_images, 2, args.size, config)
    user_set = generate(user_assets, work / "user", args.user_pairs, 3, args.size, config)
    user_test = generate(user_assets, work / "user_test", args.test_images, 4, args.size, config)
    print(f"{args.model}/{args.backbone} (weights {args.weights}) at {args.image_size} px, {args.epochs} epochs of "
          f"{args.train_images} scenes {args.size}; {args.user_pairs} user pairs, {args.test_images} test scenes",
          flush=True)

    # One folder per source: both sets name their images 000000.png, ... (detect train refuses a
    # label folder that two images would share).
    labels, pseudo_labels = make_labels(train_set, user_set, work)
    geometry = rectification(read_calibration(user_set / "calib.yaml")).geometry
    pseudo = [depth_map_metrics(read_pfm(pseudo_labels / f"{Path(im['file_name']).stem}.pfm"),
                                true_depth(user_set, im, geometry),
                                min_depth_m=DEPTH_RANGE[0], max_depth_m=DEPTH_RANGE[1])
              for im in coco.load_dataset(user_set / "annotations.json")["images"]]
    pseudo = mean_depth_metrics(pseudo)
    result("pseudo-labels of the user's pairs: share of the pixels at 2-15 m labelled", 100 * pseudo["coverage"], "%",
           fmt=".1f", key="pseudo_coverage")
    result("pseudo-labels of the user's pairs: AbsRel where labelled (2-15 m)", pseudo["abs_rel"], fmt=".3f",
           key="pseudo_abs_rel")

    runs, cpu = {}, {}
    for name, head, user in (("joint", "inverse", (user_set, pseudo_labels)), ("synthetic", "inverse", None),
                             ("detector", "none", None)):
        runs[name], cpu[name] = train_run(work / f"run_{name}", args, train_set, head,
                                          labels if head != "none" else None, user)
        print(f"  trained {name} in {cpu[name]:.0f} CPU s", flush=True)
    result("training budget: CPU time of the joint run (synthetic + pseudo-labels)", cpu["joint"] / 60, "CPU min",
           fmt=".1f", key="cpu_joint")
    result("training budget: CPU time of the three runs", sum(cpu.values()) / 60, "CPU min", fmt=".1f",
           key="cpu_all")

    joint = Predictor.from_checkpoint(runs["joint"], device="cpu", score_threshold=0.5)
    synthetic = Predictor.from_checkpoint(runs["synthetic"], device="cpu", score_threshold=0.5)
    test_all, test_objects, test_maps = dense(joint, test_set)
    report_dense("test scenes, joint model, pixels at 2-15 m", test_all, "test")
    result("test scenes, joint model, object pixels: AbsRel", test_objects["abs_rel"], fmt=".3f",
           key="test_objects_abs_rel")
    result("test scenes, joint model, object pixels: delta1", 100 * test_objects["delta1"], "%", fmt=".1f",
           key="test_objects_delta1")
    prior_all, prior_objects, prior_maps = dense(row_prior(labels, train_set), test_set)
    result("baseline, the training labels' median depth per image row: AbsRel", prior_all["abs_rel"], fmt=".3f",
           key="prior_abs_rel")
    result("baseline, median depth per row: delta1", 100 * prior_all["delta1"], "%", fmt=".1f", key="prior_delta1")
    result("baseline, median depth per row: object pixels AbsRel", prior_objects["abs_rel"], fmt=".3f",
           key="prior_objects_abs_rel")
    result("baseline, median depth per row: per-object median error", median_percent(object_errors(test_set, prior_maps)),
           "%", fmt=".2f", key="prior_object")
    stereo_all = stereo_dense(test_set, work / "stereo_disparity")
    report_dense("test scenes, stereo (accurate preset), pixels at 2-15 m", stereo_all, "stereo")
    result("test scenes, stereo: share of the pixels at 2-15 m with a depth", 100 * stereo_all["coverage"], "%",
           fmt=".1f", key="stereo_coverage")
    synthetic_all, _, synthetic_maps = dense(synthetic, test_set)
    for label, figures, maps, key in (("synthetic labels only", synthetic_all, synthetic_maps, "synthetic"),):
        result(f"test scenes, {label}: AbsRel", figures["abs_rel"], fmt=".3f", key=f"test_{key}_abs_rel")
        result(f"test scenes, {label}: delta1", 100 * figures["delta1"], "%", fmt=".1f", key=f"test_{key}_delta1")
        result(f"test scenes, {label}: per-object depth_mono_m median error", median_percent(object_errors(test_set, maps)),
               "%", fmt=".2f", key=f"test_{key}_object")

    user_joint, user_joint_objects, user_maps = dense(joint, user_test)
    user_synth, user_synth_objects, user_synth_maps = dense(synthetic, user_test)
    for label, figures, key in (("synthetic only", user_synth, "user_synthetic"),
                                (f"+ pseudo-labels of {args.user_pairs} pairs", user_joint, "user_joint")):
        result(f"user's held-out pairs, {label}: AbsRel", figures["abs_rel"], fmt=".3f", key=f"{key}_abs_rel")
        result(f"user's held-out pairs, {label}: delta1", 100 * figures["delta1"], "%", fmt=".1f", key=f"{key}_delta1")
    result(f"user's held-out pairs, per-object depth_mono_m median error, synthetic only",
           median_percent(object_errors(user_test, user_synth_maps)), "%", fmt=".2f", key="user_synthetic_object")
    result(f"user's held-out pairs, per-object depth_mono_m median error, + pseudo-labels",
           median_percent(object_errors(user_test, user_maps)), "%", fmt=".2f", key="user_joint_object")

    mono_errors = object_errors(test_set, test_maps)
    result("per object (ground-truth masks), depth_mono_m median relative error, joint", median_percent(mono_errors),
           "%", fmt=".2f", key="mono_object")
    rig_ground = work / "ground.yaml"
    assert stereo(["ground", "--calib", str(user_set / "calib.yaml"), "--left", str(user_set / "images"), "--right",
                   str(user_set / "right"), "--out", str(rig_ground), "--quiet"]) == 0
    own = localize(test_set, own_detections(joint, test_set, work / "own_dets.json"), work / "own.json", None,
                   "--depth", "auto", "--ground", str(rig_ground))
    result(f"own detections (score >= 0.5, joint model) matched to the {own['objects']} test objects", own["matched"]
           + own["without_depth"], key="own_matched")
    for name, key in (("depth_mono_m", "own_mono"), ("depth_ground_m", "own_ground")):
        row = own["by_estimate"][name]
        value = row["median_rel_depth_error"]
        result(f"own detections: {name} median relative error ({row['matched']} objects)",
               float("nan") if value is None else 100 * value, "%", fmt=".2f", key=key)
    plain = gt_detections(test_set, work / "gt_dets.json")
    stereo_figures = localize(test_set, plain, work / "stereo.json")
    result("stereo (accurate) on the same objects: median relative depth error",
           100 * stereo_figures["median_rel_depth_error"], "%", fmt=".2f", key="stereo_object")
    result("stereo (accurate) on the same objects: without depth", stereo_figures["without_depth"], key="stereo_failed")
    for name, plane, key in (("the rig's plane (stereo ground on the user's pairs)", rig_ground, "ground_object"),
                             ("synthgen's exact camera plane", test_set / "config.yaml", "ground_exact_object"),
                             ("a plane fitted to each test pair", None, "ground_fitted_object")):
        extra = ("--depth", "ground") + (() if plane is None else ("--ground", str(plane)))
        estimate = localize(test_set, plain, work / f"{key}.json", None, *extra)["by_estimate"]["depth_ground_m"]
        result(f"depth_ground_m, {name}, where the base is seen: median relative error",
               100 * estimate["median_rel_depth_error"], "%", fmt=".2f", key=key)
        if plane == rig_ground:
            result("depth_ground_m: share of the objects with a ground depth (base seen, not occluded)",
                   100 * estimate["matched"] / max(1, estimate["objects"]), "%", fmt=".1f", key="ground_share")

    with_mono = gt_detections(test_set, work / "gt_dets_mono.json", test_maps)
    fogged = fog(test_set, work / "fogged_right")
    stereo_only = localize(test_set, with_mono, work / "fog_stereo.json", fogged)
    result("fogged right view on every other pair: objects plain stereo leaves without depth",
           stereo_only["without_depth"], key="fog_failed")
    result("fogged right view on every other pair: plain stereo's median relative error over all objects",
           100 * stereo_only["median_rel_depth_error"], "%", fmt=".2f", key="fog_stereo_error")
    mono_only = work / "mono_fallback.yaml"
    mono_only.write_text(yaml.safe_dump({"localize": {"fallback_order": ["mono"]}}))
    for label, extra, key in (("ground, then mono", (), "auto"), ("mono only", ("--config", str(mono_only)),
                                                                   "auto_mono")):
        auto = localize(test_set, with_mono, work / f"fog_{key}.json", fogged, "--depth", "auto", "--ground",
                        str(rig_ground), *extra)
        fallback = auto["fallback"]
        error = fallback["median_rel_depth_error"]
        result(f"--depth auto ({label}): objects stereo (matches only) leaves without depth", fallback["stereo_failed"],
               key=f"{key}_stereo_failed")
        result(f"--depth auto ({label}): share of those objects that get a depth (goal >= 90 %)",
               100 * (fallback["recovered_fraction"] or 0.0), "%", fmt=".1f", key=f"{key}_recovered")
        result(f"--depth auto ({label}): median relative error of the recovered objects (goal <= 10 %)",
               float("nan") if error is None else 100 * error, "%", fmt=".2f", key=f"{key}_error")
        for source in ("ground", "mono"):
            result(f"--depth auto ({label}): objects placed by {source}", auto["by_source"][source]["matched"],
                   key=f"{key}_{source}_count")

    ap = {name: detection_ap(runs[name], test_set) for name in ("detector", "synthetic", "joint")}
    for iou, what in (("bbox", "box"), ("segm", "mask")):
        if iou not in ap["detector"]:
            continue
        for name, label in (("detector", "without the depth head"), ("synthetic", "with the head, synthetic labels"),
                            ("joint", "with the head, + pseudo-labels")):
            result(f"test scenes, {what} AP {label}", ap[name][iou], fmt=".3f", key=f"ap_{iou}_{name}")
        result(f"{what} AP with the head (joint) minus without (margin: >= -0.03)",
               ap["joint"][iou] - ap["detector"][iou], fmt="+.3f", key=f"ap_{iou}_change")
    with_ms, without_ms = overhead(runs["joint"], test_set)
    result(f"inference {args.model}/{args.backbone} {args.size}, without the depth head", without_ms, "CPU ms/image",
           key="infer_plain")
    result(f"inference {args.model}/{args.backbone} {args.size}, with the depth head", with_ms, "CPU ms/image",
           key="infer_depth")
    result("depth head inference overhead (goal <= 15 %)", 100 * (with_ms - without_ms) / without_ms, "%", fmt=".1f",
           key="infer_overhead")


if __name__ == "__main__":
    sys.exit(main())
