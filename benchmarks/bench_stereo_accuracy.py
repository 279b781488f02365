"""Accuracy of the stereo pipeline against a tuned OpenCV SGBM, pair by pair.

The baseline is ``stereo.disparity.tuned_sgbm`` (issue 11): ``cv2.StereoSGBM_create(
minDisparity=0, numDisparities=N, blockSize=5, P1=8*3*5*5, P2=32*3*5*5, disp12MaxDiff=1,
uniquenessRatio=10, speckleWindowSize=100, speckleRange=2, mode=SGBM_3WAY)`` on the colour
images, N = the ground truth's largest disparity rounded up to 16, output / 16, negative =
missing. Ours: the ``fast`` and ``accurate`` presets, one parameter set for every pair, given
the same search range. Every figure is printed for every pair, then the mean over pairs.

1. Dense disparity. Real pairs (../shared/data/stereo, skipped when absent): Middlebury v2
   (tsukuba, venus, teddy, cones) and Middlebury 2005/06 at half size (Cloth3, Reindeer,
   Wood2). Outdoor, synthetic (no real outdoor pair is available here): KITTI-like street
   scenes ray-cast by ``stereo.synthetic.driving_scene`` (1242x375, f = 721 px, B = 0.54 m,
   a weakly textured slanted road, facades, cars, poles, a sky without ground truth, sensor
   noise, 4 % gain difference between the cameras). Figures over all ground-truth pixels, a
   missing estimate counting as an error (``stereo.evaluate``): bad-2 (error > 2 px), D1
   (KITTI's: > 3 px and > 5 %), EPE, density. Goals (tuned = 1): Middlebury bad-2 <= 0.7,
   driving D1 <= 0.6, density 100 %. The confidence map is checked too: bad-2 of the
   accurate map among the pixels of each confidence level, over the real pairs. The old
   comparison against ``cv2.StereoSGBM_create(numDisparities=N)`` with OpenCV's defaults (block
   3, P1 = P2 = 0: no smoothness term) is kept as one labelled mean; it is not the baseline.
2. Depth per object. On each pair, SLIC superpixels of about a trunk's size (side = image
   diagonal / 16) whose ground truth is one surface (>= 95 % known, a plane fits it to 0.5 px
   at the 95th percentile) are the detections' masks. The truth is the ground truth's plane at
   the mask's pixel centroid (what ``location_3d`` means; the figures against the mask's median
   ground truth are printed too); the relative depth error is |d_true / d - 1| (the depth
   error with doffs = 0: these pairs have no metric calibration). Baseline: the median of the
   tuned SGBM's disparities inside the mask. Ours: ``stereo.pipeline.process_pair`` on the pair
   with the masks as detections (what ``stereo localize`` runs), ``location_3d``'s Z. An
   object without any estimate counts as a 100 % error. Median and 90th percentile per pair
   and over all objects of a set; goals: median <= 0.7x and p90 <= 0.3x the baseline's, and no
   worse than the baseline on the outdoor scenes. The ground truth's own step (``gt_step_px``,
   read off its values): venus 1/8, teddy and cones 1/4, the 2005 half-size pairs 1/2 px, the
   street scenes exact; tsukuba's is 1 px, hand-labelled whole-pixel levels. There a region's
   truth is an integer, SGBM's pixel-locked sub-pixel values hit it exactly, and a correct
   sub-pixel estimate can be up to half a pixel off it (3.6-10 % of tsukuba's depths), so a
   pair with a whole-pixel truth is reported (with how many objects lie within its rounding)
   but not pooled into the goal figures; the pooled ratios with it are printed as well.
3. Trunks on stereo scenes (``synthgen generate --stereo``, else ``stereo.synthetic``): the
   visible ground-truth masks are the detections; median relative depth error of
   ``location_3d`` against ``depth_m`` for both presets, the tuned SGBM's mask median, and the
   thesis' one-pixel method (the disparity at the bottom-centre pixel of the box, an invalid
   pixel replaced by the nearest valid one in the box) on the accurate map.

``--leave-one-out`` instead checks the matcher's two chosen values against the development
pairs (for each pair held out, what the other pairs would choose; a few minutes).
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
from dataclasses import dataclass, replace
from pathlib import Path

import cv2
import numpy as np

from _common import figure_key, result
from stereo import synthetic
from stereo.completion import CONFIDENCE
from stereo.config import load_stereo_config
from stereo.disparity import PRESETS, compute_disparity, disparity_from_sgbm, num_disparities, tuned_sgbm
from stereo.evaluate import disparity_metrics
from stereo.io import detections_from_entries, read_calibration, read_disparity, read_pair
from stereo.pipeline import Detections, process_pair
from synthloc import coco
from synthloc.fileio import write_yaml_atomic

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT.parent / "shared" / "data" / "stereo"
METHODS = ("tuned", "fast", "accurate")
LABEL = {"tuned": "tuned SGBM", "fast": "fast", "accurate": "accurate"}
SCENES, SCENE_SIZE, FOCAL_PX, BASELINE_M = 12, (960, 600), 480.0, 0.12  # about 90 degrees of field of view
DRIVING, DRIVING_SIZE, DRIVING_FOCAL_PX, DRIVING_BASELINE_M = 6, (1242, 375), 721.0, 0.54  # KITTI's rig


@dataclass(frozen=True, eq=False)
class Pair:
    """A rectified pair with ground truth (disparity in pixels, NaN = unknown)."""

    name: str
    left: np.ndarray
    right: np.ndarray
    gt_px: np.ndarray

    @property
    def max_disparity_px(self) -> float:
        return float(np.nanmax(self.gt_px))

    @property
    def gt_step_px(self) -> float:
        """The ground truth's resolution: the smallest step between its distinct values."""
        levels = np.unique(self.gt_px[np.isfinite(self.gt_px)])
        return float(np.diff(levels).min()) if levels.size > 1 else 0.0

    @property
    def whole_pixel_truth(self) -> bool:
        """Ground truth in whole pixels (tsukuba's hand-labelled levels): the very grid SGBM's
        sub-pixel output locks to, so it cannot score a depth per object (see object_figures)."""
        return self.gt_step_px >= 1.0


def middlebury_pairs() -> list[Pair]:
    """Middlebury v2 and 2005/06 half-size pairs from ../shared/data (empty when absent)."""
    pairs = []
    for folder in sorted((DATA / "middlebury-v2").glob("*/info.txt"), key=lambda p: ["tsukuba", "venus", "teddy",
                                                                                       "cones"].index(p.parent.name)):
        scale = float(folder.read_text().split()[0])
        left, right = read_pair(folder.parent / "imL.png", folder.parent / "imR.png")
        pairs.append(Pair(folder.parent.name, left, right, read_disparity(folder.parent / "groundtruth.png", scale)))
    for folder in sorted(p.parent for p in (DATA / "middlebury-2005-half").glob("*/disp1.png")):
        left, right = read_pair(folder / "view1.png", folder / "view5.png")
        pairs.append(Pair(folder.name, left, right, read_disparity(folder / "disp1.png", 2.0)))
    return pairs


def driving_pairs() -> list[Pair]:
    """KITTI-like street scenes from ``stereo.synthetic`` (fixed seeds), sky without ground truth."""
    rig = synthetic.rectified_rig(DRIVING_SIZE, DRIVING_FOCAL_PX, DRIVING_BASELINE_M)
    fb = rig.calibration.rectified_geometry().fb
    pairs = []
    for index in range(DRIVING):
        left, right = synthetic.render_pair(synthetic.driving_scene(np.random.default_rng(100 + index)), rig)
        noise = np.random.default_rng(200 + index)
        left, right = synthetic.add_sky(left, noise), synthetic.add_sky(right, noise, gain=1.04)
        with np.errstate(divide="ignore"):
            gt = np.where(np.isfinite(left.depth_m), fb / left.depth_m, np.nan).astype(np.float32)
        pairs.append(Pair(f"street {index}", left.image, right.image, gt))
    return pairs


def estimates(pair: Pair) -> dict:
    """Each method's disparity map (and, for ours, the DisparityMap with its confidence)."""
    out = {"tuned": tuned_sgbm(pair.left, pair.right, pair.max_disparity_px)}
    for name in ("fast", "accurate"):
        out[name] = compute_disparity(pair.left, pair.right, PRESETS[name], pair.max_disparity_px)
    return out


def _values(estimate) -> np.ndarray:
    return estimate if isinstance(estimate, np.ndarray) else estimate.disparity_px


# ------------------------------------------------------------------------- dense disparity
def disparity_figures(label: str, key: str, pairs: list[Pair], maps: list[dict], goal_key: str, goal: float) -> None:
    """Per pair and mean: bad-2, D1, EPE, density of each method; ours / tuned on ``goal_key``."""
    table: dict[str, dict[str, list[float]]] = {m: {"bad2": [], "d1": [], "epe": [], "density": []} for m in METHODS}
    for pair, found in zip(pairs, maps):
        for method in METHODS:
            figures = disparity_metrics(_values(found[method]), pair.gt_px)
            row = {"bad2": figures["all"]["bad2"], "d1": figures["all"]["d1"], "epe": figures["all"]["epe"],
                   "density": figures["density"]}
            for name, value in row.items():
                table[method][name].append(value)
            result(f"{label} {pair.name} {LABEL[method]}: bad-2 % / D1 % / EPE px / density %",
                   f"{100 * row['bad2']:.2f} / {100 * row['d1']:.2f} / {row['epe']:.2f} / {100 * row['density']:.1f}")
        for method in ("fast", "accurate"):
            ratio = table[method][goal_key][-1] / max(table["tuned"][goal_key][-1], 1e-12)
            result(f"{label} {pair.name} {method} / tuned SGBM {GOAL_NAME[goal_key]}", ratio, "x", fmt=".2f")
    for method in METHODS:
        means = {name: float(np.mean(values)) for name, values in table[method].items()}
        result(f"{label} mean of {len(pairs)} pairs {LABEL[method]}: bad-2 % / D1 % / EPE px / density %",
               f"{100 * means['bad2']:.2f} / {100 * means['d1']:.2f} / {means['epe']:.2f} / {100 * means['density']:.1f}",
               key=f"{key}_mean_{method}")
        result(f"{label} mean of {len(pairs)} pairs {LABEL[method]}: {GOAL_NAME[goal_key]} (all pixels)",
               100 * means[goal_key], "%", fmt=".2f", key=f"{key}_mean_{goal_key}_{method}")
    for method in ("fast", "accurate"):
        ours, tuned = np.asarray(table[method][goal_key]), np.asarray(table["tuned"][goal_key])
        result(f"{label} mean {GOAL_NAME[goal_key]} {method} / tuned SGBM (goal <= {goal:g})",
               float(ours.mean() / tuned.mean()), "x", fmt=".2f", key=f"{key}_mean_{goal_key}_{method}_over_tuned")
        result(f"{label} pairs where {method} beats tuned SGBM on {GOAL_NAME[goal_key]}",
               f"{int(np.sum(ours < tuned))} of {len(ours)}")


GOAL_NAME = {"bad2": "bad-2", "d1": "D1"}


def defaults_figure(pairs: list[Pair]) -> None:
    """The old comparison, kept for continuity and labelled for what it is: not the baseline."""
    bad2 = []
    for pair in pairs:
        n = num_disparities(pair.max_disparity_px)
        raw = cv2.StereoSGBM_create(numDisparities=n).compute(pair.left, pair.right)
        bad2.append(disparity_metrics(disparity_from_sgbm(raw, 0, n), pair.gt_px)["all"]["bad2"])
    result(f"middlebury mean of {len(pairs)} pairs bad-2, OpenCV defaults (block 3, P1 = P2 = 0; not the baseline)",
           100 * float(np.mean(bad2)), "%", fmt=".2f", key="middlebury_mean_bad2_defaults")


def confidence_figures(label: str, pairs: list[Pair], maps: list[dict]) -> None:
    """bad-2 of the accurate map among the ground-truth pixels of each confidence level."""
    bad = {value: [0, 0] for value in CONFIDENCE.values()}
    for pair, found in zip(pairs, maps):
        dm = found["accurate"]
        known = np.isfinite(pair.gt_px)
        wrong = ~(np.abs(dm.disparity_px - pair.gt_px) <= 2.0)
        for value in bad:
            at = known & (dm.confidence == value)
            bad[value][0] += int(np.count_nonzero(wrong & at))
            bad[value][1] += int(np.count_nonzero(at))
    total = sum(n for _, n in bad.values())
    for name, value in CONFIDENCE.items():
        wrong, count = bad[value]
        result(f"{label} accurate, confidence {value:g} ({name}): share of GT pixels % / bad-2 among them %",
               f"{100 * count / max(total, 1):.1f} / {100 * wrong / max(count, 1):.1f}")


# -------------------------------------------------------------------------- depth per object
def surface_regions(left: np.ndarray, gt_px: np.ndarray) -> list[np.ndarray]:
    """Trunk-sized SLIC superpixels whose ground truth is one plane (masks, (H, W) bool)."""
    h, w = gt_px.shape
    side = max(8, int(round(np.hypot(h, w) / 16)))
    slic = cv2.ximgproc.createSuperpixelSLIC(cv2.cvtColor(left, cv2.COLOR_BGR2Lab), cv2.ximgproc.SLIC, side)
    slic.iterate(10)
    slic.enforceLabelConnectivity(50)
    labels = slic.getLabels()
    ys, xs = np.mgrid[0:h, 0:w]
    regions = []
    for k in range(int(labels.max()) + 1):
        mask = labels == k
        known = mask & np.isfinite(gt_px)
        n = int(np.count_nonzero(known))
        if np.count_nonzero(mask) < 0.3 * side * side or n < 0.95 * np.count_nonzero(mask):
            continue
        basis = np.stack([np.ones(n), xs[known], ys[known]], 1)
        coef, *_ = np.linalg.lstsq(basis, gt_px[known], rcond=None)
        residual = np.abs(basis @ coef - gt_px[known])
        if np.percentile(residual, 95) <= 0.5 and residual.max() <= 1.0:
            regions.append(mask)
    return regions


def _relative(d_px: np.ndarray, truth_px: np.ndarray) -> np.ndarray:
    with np.errstate(divide="ignore", invalid="ignore"):
        error = np.abs(truth_px / d_px - 1.0)
    return np.where(np.isfinite(error) & (d_px > 0), error, 1.0)  # no estimate: a 100 % error


def centroid_truth(mask: np.ndarray, gt_px: np.ndarray) -> tuple[float, float]:
    """The ground-truth plane's disparity at the mask's pixel centroid, and the mask's median."""
    known = mask & np.isfinite(gt_px)
    ys, xs = np.nonzero(known)
    coef, *_ = np.linalg.lstsq(np.stack([np.ones(len(xs)), xs, ys], 1), gt_px[known], rcond=None)
    ys, xs = np.nonzero(mask)
    return float(coef @ [1.0, xs.mean(), ys.mean()]), float(np.median(gt_px[known]))


UNREFINED = "accurate unrefined"  # the accurate map's pixels as localize picks them, without the refinement


def object_errors(pair: Pair, found: dict) -> tuple[dict[str, np.ndarray], ...]:
    """Relative depth error per surface region for each method, against the truth at the mask's
    centroid (what ``location_3d`` means) and, second, against the mask's median ground truth;
    third, each method's disparity error in pixels against the first truth (inf: no estimate)."""
    masks = surface_regions(pair.left, pair.gt_px)
    if not masks:
        return ({m: np.zeros(0) for m in METHODS}, {m: np.zeros(0) for m in METHODS},
                {m: np.zeros(0) for m in METHODS})
    truth, median_truth = np.array([centroid_truth(m, pair.gt_px) for m in masks]).T
    tuned = found["tuned"]
    with np.errstate(all="ignore"):
        medians = np.array([np.nanmedian(tuned[m]) if np.isfinite(tuned[m]).any() else np.nan for m in masks])
    estimated = {"tuned": medians}
    h, w = pair.gt_px.shape
    rig = synthetic.rectified_rig((w, h), 1000.0, 0.1)  # any f, B: relative errors do not depend on them
    n = len(masks)
    boxes = np.array([[xs.min(), ys.min(), xs.max() + 1, ys.max() + 1] for ys, xs in (np.nonzero(m) for m in masks)],
                     np.float64)
    detections = Detections(boxes, np.stack(masks), np.ones(n, bool), np.ones(n), np.ones(n, np.int64),
                            ("surface",) * n, (None,) * n)
    for name in ("fast", "accurate", UNREFINED):
        config = load_stereo_config(preset_name=name.split()[0], max_disparity_px=pair.max_disparity_px)
        if name == UNREFINED:
            config = replace(config, localize=replace(config.localize, refine=False))
        z = process_pair(pair.left, pair.right, rig.calibration, config, detections).localization.location_3d[:, 2]
        estimated[name] = rig.calibration.rectified_geometry().fb / z
    return ({m: _relative(d, truth) for m, d in estimated.items()},
            {m: _relative(d, median_truth) for m, d in estimated.items()},
            {m: np.where(np.isfinite(d), np.abs(d - truth), np.inf) for m, d in estimated.items()})


def object_figures(label: str, key: str, pairs: list[Pair], maps: list[dict]) -> None:
    """Median and p90 relative depth error per pair and over all objects; ours / tuned.

    A pair whose ground truth is in whole pixels (``Pair.whole_pixel_truth``: tsukuba) is
    reported but not scored: its truth per object is an integer, SGBM's sub-pixel values lock to
    integers (its mask median is that integer exactly), and half a step is 3.6-10 % of tsukuba's
    depths, ten times the errors measured. For such a pair the share of objects within the
    ground truth's rounding (|d - truth| <= step / 2) is what it can say; the pooled goal figures
    are over the other pairs, and printed with it too.
    """
    pooled: dict[str, list[np.ndarray]] = {m: [] for m in METHODS}
    pooled_median: dict[str, list[np.ndarray]] = {m: [] for m in METHODS}
    unscored: dict[str, list[np.ndarray]] = {m: [] for m in METHODS}
    no_worse: dict[str, list[bool]] = {"fast": [], "accurate": []}
    pooled_unrefined: list[np.ndarray] = []
    for pair, found in zip(pairs, maps):
        errors, against_median, errors_px = object_errors(pair, found)
        if errors["tuned"].size == 0:
            print(f"  {pair.name}: no region of one surface")
            continue
        whole = pair.whole_pixel_truth
        note = ", truth in whole pixels: not scored" if whole else ""
        if not whole:
            pooled_unrefined.append(errors[UNREFINED])
        for method in METHODS:
            (unscored if whole else pooled)[method].append(errors[method])
            if not whole:
                pooled_median[method].append(against_median[method])
            e = errors[method]
            result(f"{label} {pair.name} objects ({e.size}{note}) {LABEL[method]}: median % / p90 % relative depth "
                   f"error", f"{100 * np.median(e):.2f} / {100 * np.percentile(e, 90):.2f}",
                   key=f"{figure_key(label)}_{figure_key(pair.name)}_objects_{method}")
        if whole:
            for method in METHODS:
                within = errors_px[method] <= 0.5 * pair.gt_step_px
                result(f"{label} {pair.name} objects {LABEL[method]}: within the ground truth's rounding "
                       f"(+-{0.5 * pair.gt_step_px:g} px)", f"{int(within.sum())} of {within.size}",
                       key=f"{figure_key(label)}_{figure_key(pair.name)}_objects_{method}_within_rounding")
            continue
        base = errors["tuned"]
        for method in ("fast", "accurate"):
            e = errors[method]
            median, p90 = np.median(e) / np.median(base), np.percentile(e, 90) / np.percentile(base, 90)
            result(f"{label} {pair.name} objects {method} / tuned SGBM: median x / p90 x", f"{median:.2f} / {p90:.2f}")
            no_worse[method].append(median <= 1.0 and p90 <= 1.0)
    if not pooled["tuned"]:
        return
    all_errors = {m: np.concatenate(v) for m, v in pooled.items()}
    base_median, base_p90 = np.median(all_errors["tuned"]), np.percentile(all_errors["tuned"], 90)
    scored = "" if not unscored["tuned"] else " (sub-pixel ground truth)"
    for method in METHODS:
        e = all_errors[method]
        result(f"{label} all {e.size} objects{scored} {LABEL[method]}: median % / p90 % relative depth error",
               f"{100 * np.median(e):.3f} / {100 * np.percentile(e, 90):.2f}", key=f"{key}_objects_{method}")
    for method in METHODS:  # the same objects, the truth taken as the mask's median instead
        e = np.concatenate(pooled_median[method])
        result(f"{label} all {e.size} objects{scored} {LABEL[method]}, truth = the mask's median GT: median % / p90 %",
               f"{100 * np.median(e):.3f} / {100 * np.percentile(e, 90):.2f}",
               key=f"{key}_objects_{method}_median_truth")
    for method in ("fast", "accurate"):
        e = all_errors[method]
        result(f"{label} objects{scored} {method} / tuned SGBM median (goal <= 0.7)",
               float(np.median(e) / base_median), "x", fmt=".2f", key=f"{key}_objects_{method}_over_tuned_median")
        result(f"{label} objects{scored} {method} / tuned SGBM p90 (goal <= 0.3)",
               float(np.percentile(e, 90) / base_p90), "x", fmt=".2f", key=f"{key}_objects_{method}_over_tuned_p90")
        result(f"{label} pairs where {method}'s objects are no worse than tuned SGBM's (median and p90)",
               f"{sum(no_worse[method])} of {len(no_worse[method])}", key=f"{key}_objects_{method}_no_worse_pairs")
    e = np.concatenate(pooled_unrefined)
    result(f"{label} all {e.size} objects{scored} accurate without the photometric refinement (localize.refine "
           "false): median % / p90 %", f"{100 * np.median(e):.3f} / {100 * np.percentile(e, 90):.2f}",
           key=f"{key}_objects_accurate_unrefined")
    if unscored["tuned"]:  # the same goal figures with the whole-pixel pairs' objects in the pool
        with_all = {m: np.concatenate(pooled[m] + unscored[m]) for m in METHODS}
        base_median, base_p90 = np.median(with_all["tuned"]), np.percentile(with_all["tuned"], 90)
        for method in ("fast", "accurate"):
            e = with_all[method]
            result(f"{label} all {e.size} objects, whole-pixel truth included, {method} / tuned SGBM: median x / p90 x",
                   f"{np.median(e) / base_median:.2f} / {np.percentile(e, 90) / base_p90:.2f}",
                   key=f"{key}_objects_all_{method}_over_tuned")


# ------------------------------------------------------------------------ trunks in scenes
def synthgen_scenes(out: Path) -> Path | None:
    """``synthgen generate --stereo`` output, or None (with the reason printed) when it fails."""
    assets = out / "assets"
    commands = [
        [sys.executable, "-m", "synthgen", "assets", "--out", str(assets), "--quiet"],
        [sys.executable, "-m", "synthgen", "generate", "--foregrounds", str(assets / "foregrounds"),
         "--backgrounds", str(assets / "backgrounds"), "--out", str(out / "synthgen"), "--num-images", str(SCENES),
         "--size", f"{SCENE_SIZE[0]}x{SCENE_SIZE[1]}", "--stereo", "--seed", "0", "--quiet"],
    ]
    for command in commands:
        done = subprocess.run(command, cwd=ROOT, capture_output=True, text=True)
        if done.returncode != 0:
            reason = (done.stderr.strip().splitlines() or ["no message"])[-1]
            print(f"synthgen --stereo scenes unavailable ({reason}); using stereo.synthetic scenes")
            return None
    return out / "synthgen"


def synthetic_scenes(out: Path, round_trunks: bool) -> Path:
    """Ray-cast forest scenes written in synthgen's --stereo layout (images/, right/, calib.yaml)."""
    rig = synthetic.rectified_rig(SCENE_SIZE, FOCAL_PX, BASELINE_M)
    geometry = rig.calibration.rectified_geometry()
    dataset = coco.new_dataset(coco.categories_from_names(["trunk"]))
    for folder in ("images", "right"):
        (out / folder).mkdir(parents=True, exist_ok=True)
    for index in range(SCENES):
        scene = synthetic.forest_scene(np.random.default_rng(1000 + index), n_trunks=6, depth_range_m=(2.0, 15.0),
                                       focal_px=FOCAL_PX, round_trunks=round_trunks, lateral_spread=0.6)
        left, right = synthetic.render_pair(scene, rig)
        name = f"{index:06d}.png"
        cv2.imwrite(str(out / "images" / name), left.image)
        cv2.imwrite(str(out / "right" / name), right.image)
        dataset["images"].append({"id": index + 1, "file_name": name, "width": SCENE_SIZE[0],
                                  "height": SCENE_SIZE[1], "right_file_name": name})
        for trunk in scene.trunks:
            mask = left.object_id == trunk.object_index
            if mask.sum() < 100:
                continue
            ys, xs = np.nonzero(mask)
            dataset["annotations"].append(coco.annotation_from_mask(
                mask, annotation_id=len(dataset["annotations"]) + 1, image_id=index + 1, category_id=1,
                mask_format="rle", depth_m=trunk.depth_m,
                location_3d=geometry.backproject(xs.mean(), ys.mean(), trunk.depth_m).tolist(),
                base_3d=list(trunk.base_3d), width_m=trunk.width_m))
    (out / "annotations.json").write_text(json.dumps(dataset))
    write_yaml_atomic(out / "calib.yaml", rig.calibration.to_dict())
    return out


def one_pixel_depth(disparity_px: np.ndarray, bbox_xywh, geometry) -> float:
    """The thesis' method: the bottom-centre pixel of the box (nearest valid pixel if invalid)."""
    x, y, w, h = bbox_xywh
    px, py = int(x + w / 2), int(y + h - 1)
    d = disparity_px[py, px]
    if not np.isfinite(d):
        box = disparity_px[int(y):int(y + h), int(x):int(x + w)]
        ys, xs = np.nonzero(np.isfinite(box))
        if ys.size == 0:
            return float("nan")
        k = np.argmin((xs + int(x) - px) ** 2 + (ys + int(y) - py) ** 2)
        d = box[ys[k], xs[k]]
    return float(geometry.depth_from_disparity(d))


def scene_errors(folder: Path) -> dict[str, list[float]]:
    """Relative depth errors per trunk: each preset's location_3d, tuned SGBM, the one-pixel method."""
    calib = read_calibration(folder / "calib.yaml")
    dataset = coco.load_dataset(folder / "annotations.json")
    by_image = coco.annotations_by_image(dataset)
    configs = {name: load_stereo_config(preset_name=name, min_depth_m=1.0) for name in ("fast", "accurate")}
    errors: dict[str, list[float]] = {"tuned": [], "fast": [], "accurate": [], "one-pixel": []}
    for image in dataset["images"]:
        annotations = by_image[image["id"]]
        if not annotations:
            continue
        left, right = read_pair(coco.resolve_image_path(folder / "annotations.json", image["file_name"]),
                                folder / "right" / image["right_file_name"])
        entries = [{"file_name": image["file_name"], "bbox": a["bbox"], "category_id": a["category_id"],
                    "segmentation": a["segmentation"]} for a in annotations]
        detections = detections_from_entries(entries, image["width"], image["height"], image["file_name"])
        truth = np.array([a["depth_m"] for a in annotations])
        for name, config in configs.items():
            out = process_pair(left, right, calib, config, detections)
            errors[name] += list(_relative(truth, out.localization.location_3d[:, 2]))
            if name == "accurate":
                geometry = out.rectification.geometry
                z1 = np.array([one_pixel_depth(out.disparity.disparity_px, a["bbox"], geometry) for a in annotations])
                errors["one-pixel"] += list(_relative(truth, z1))
                tuned = tuned_sgbm(out.left, out.right, out.disparity.max_disparity_px)
                with np.errstate(all="ignore"):
                    d = np.array([np.nanmedian(tuned[m]) if np.isfinite(tuned[m]).any() else np.nan
                                  for m in detections.masks])
                errors["tuned"] += list(_relative(truth, geometry.depth_from_disparity(d)))
    return errors


def trunk_scenes() -> None:
    with tempfile.TemporaryDirectory(prefix="bench_stereo_") as tmp:
        tmp = Path(tmp)
        found = synthgen_scenes(tmp)
        sets = [("synthgen", found)] if found is not None else [
            ("synthetic flat trunks", synthetic_scenes(tmp / "flat", round_trunks=False)),
            ("synthetic round trunks", synthetic_scenes(tmp / "round", round_trunks=True))]
        for label, folder in sets:
            print(f"{label} scenes ({SCENES} pairs):")
            errors = {name: np.asarray(values) for name, values in scene_errors(folder).items()}
            slug = figure_key(label)
            for name in ("tuned", "fast", "accurate"):
                result(f"{label} trunks ({errors[name].size}) {LABEL[name]}: median relative depth error % / share "
                       f"> 2 % off, %", f"{100 * np.median(errors[name]):.2f} / {100 * np.mean(errors[name] > 0.02):.1f}",
                       key=f"{slug}_trunks_{name}")
            result(f"{label} trunks: median relative depth error, one-pixel method (thesis)",
                   100 * float(np.median(errors["one-pixel"])), "%", fmt=".2f", key=f"{slug}_trunks_one_pixel")


def leave_one_out(pairs: list[Pair]) -> None:
    """Would the matcher's two chosen values (block 3, preFilterCap 15) be chosen without each pair?

    For every pair held out, the block size (3, 5, 7) and preFilterCap (15, 31, 63) with the
    lowest mean bad-2 / tuned on the other pairs, and the held-out pair's ratio under them.
    """
    import dataclasses
    import itertools

    grid = list(itertools.product((3, 5, 7), (15, 31, 63)))
    base = [disparity_metrics(tuned_sgbm(p.left, p.right, p.max_disparity_px), p.gt_px)["all"]["bad2"] for p in pairs]
    ratios = {}
    for block, cap in grid:
        config = dataclasses.replace(PRESETS["accurate"], block_size=block, pre_filter_cap=cap)
        ratios[block, cap] = np.array([disparity_metrics(compute_disparity(p.left, p.right, config, p.max_disparity_px)
                                                         .disparity_px, p.gt_px)["all"]["bad2"] / b
                                       for p, b in zip(pairs, base)])
        print(f"  block {block}, preFilterCap {cap}: bad-2 / tuned per pair {np.round(ratios[block, cap], 2)}")
    for k, pair in enumerate(pairs):
        others = [i for i in range(len(pairs)) if i != k]
        block, cap = min(grid, key=lambda g: ratios[g][others].mean())
        result(f"leave-one-out {pair.name}: chosen block / preFilterCap, held-out bad-2 / tuned",
               f"{block} / {cap}, {ratios[block, cap][k]:.2f}")


def main() -> int:
    if "--leave-one-out" in sys.argv[1:]:
        leave_one_out(middlebury_pairs())
        return 0
    real = middlebury_pairs()
    if real:
        maps = [estimates(pair) for pair in real]
        disparity_figures("middlebury", "middlebury", real, maps, "bad2", 0.7)
        defaults_figure(real)
        confidence_figures("middlebury", real, maps)
        object_figures("middlebury", "middlebury", real, maps)
    else:
        print(f"Middlebury data not found under {DATA}: real-pair figures skipped")
    street = driving_pairs()
    maps = [estimates(pair) for pair in street]
    disparity_figures("synthetic street", "street", street, maps, "d1", 0.6)
    object_figures("synthetic street", "street", street, maps)
    trunk_scenes()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
