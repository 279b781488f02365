"""Accuracy of the stereo pipeline: disparity on Middlebury, depth per object on stereo scenes.

1. Middlebury v2 (../shared/data/stereo/middlebury-v2; skipped when absent): bad-2 over all
   ground-truth pixels, a missing estimate counting as an error, of each preset and of
   ``cv2.StereoSGBM_create(numDisparities=N)`` with OpenCV's documented defaults otherwise
   (minDisparity 0, blockSize 3, P1 = P2 = 0, no uniqueness, speckle or left-right filtering,
   MODE_SGBM), N covering the scene's max disparity: the figures name it "OpenCV defaults (block 3,
   P1 = P2 = 0)", a baseline without any smoothness term, not a tuned SGBM. Goal: accurate <= 0.8x
   that.
2. Stereo scenes with ground truth: the visible ground-truth masks are the detections; the
   figure is the median relative depth error |Z - depth_m| / depth_m of ``location_3d``, next to
   the thesis' one-pixel method (the disparity at the bottom-centre pixel of the box, an invalid
   pixel replaced by the nearest valid one in the box) on the same ``accurate`` disparity map.
   Goals: <= 1 %, and at most half the one-pixel error; the share of objects off by more than
   2 % is printed too. The scenes come from
   ``synthgen generate --stereo`` when it works; until then (issue 3) from ``stereo.synthetic``
   (flat textured trunks on a ground plane, which is what synthgen's pasted cutouts are, and
   round trunks, whose surface lies in front of the axis depth the ground truth gives).
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
from pathlib import Path

import cv2
import numpy as np

from _common import result
from stereo import synthetic
from stereo.config import load_stereo_config
from stereo.disparity import PRESETS, compute_disparity, num_disparities
from stereo.evaluate import disparity_metrics
from stereo.io import detections_from_entries, read_calibration, read_disparity, read_pair
from stereo.pipeline import process_pair
from synthloc import coco
from synthloc.fileio import write_yaml_atomic

ROOT = Path(__file__).resolve().parents[1]
MIDDLEBURY = ROOT.parent / "shared" / "data" / "stereo" / "middlebury-v2"
SCENES, SCENE_SIZE, FOCAL_PX, BASELINE_M = 12, (960, 600), 480.0, 0.12  # about 90 degrees of field of view
# How the figures name each disparity method: the baseline with its parameters, as it is.
LABELS = {"defaults": "OpenCV defaults (block 3, P1 = P2 = 0)", "fast": "fast", "accurate": "accurate"}


# -------------------------------------------------------------------------------- Middlebury
def middlebury() -> None:
    if not MIDDLEBURY.is_dir():
        print(f"Middlebury data not found at {MIDDLEBURY}: disparity figures skipped")
        return
    ratios = []
    table = {"defaults": [], "fast": [], "accurate": []}
    for folder in sorted(p for p in MIDDLEBURY.iterdir() if (p / "info.txt").is_file()):
        scale, max_disparity = (int(v) for v in (folder / "info.txt").read_text().split()[:2])
        left, right = read_pair(folder / "imL.png", folder / "imR.png")
        gt = read_disparity(folder / "groundtruth.png", scale)
        raw = cv2.StereoSGBM_create(numDisparities=num_disparities(max_disparity)).compute(left, right)
        defaults = np.where(raw >= 0, raw / 16.0, np.nan)
        bad2 = {"defaults": disparity_metrics(defaults, gt)["all"]["bad2"]}
        for name in ("fast", "accurate"):
            estimate = compute_disparity(left, right, PRESETS[name], max_disparity).disparity_px
            bad2[name] = disparity_metrics(estimate, gt)["all"]["bad2"]
        for name, value in bad2.items():
            table[name].append(value)
            result(f"middlebury {folder.name} bad-2 (all pixels) {LABELS[name]}", 100 * value, "%", fmt=".2f",
                   key=f"middlebury_{folder.name}_bad2_{name}")
        ratios.append(bad2["accurate"] / bad2["defaults"])
        result(f"middlebury {folder.name} accurate / {LABELS['defaults']} bad-2 (goal <= 0.8)", ratios[-1], "x",
               fmt=".2f", key=f"middlebury_{folder.name}_bad2_accurate_over_defaults")
    for name, values in table.items():
        result(f"middlebury mean bad-2 (all pixels) {LABELS[name]}", 100 * float(np.mean(values)), "%", fmt=".2f",
               key=f"middlebury_mean_bad2_{name}")
    result(f"middlebury mean accurate / {LABELS['defaults']} bad-2 (goal <= 0.8)",
           float(np.mean(table["accurate"]) / np.mean(table["defaults"])), "x", fmt=".2f",
           key="middlebury_mean_bad2_accurate_over_defaults")


# ----------------------------------------------------------------------------- stereo scenes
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
    """Relative depth errors per object: each preset's location_3d and the one-pixel method."""
    calib = read_calibration(folder / "calib.yaml")
    dataset = coco.load_dataset(folder / "annotations.json")
    by_image = coco.annotations_by_image(dataset)
    configs = {name: load_stereo_config(preset_name=name, min_depth_m=1.0) for name in ("fast", "accurate")}
    errors: dict[str, list[float]] = {"fast": [], "accurate": [], "one-pixel": []}
    failures = {"fast": 0, "accurate": 0, "one-pixel": 0}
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
            z = out.localization.location_3d[:, 2]
            errors[name] += list(np.abs(z - truth)[np.isfinite(z)] / truth[np.isfinite(z)])
            failures[name] += int(np.sum(~np.isfinite(z)))
            if name == "accurate":
                z1 = np.array([one_pixel_depth(out.disparity.disparity_px, a["bbox"], out.rectification.geometry)
                               for a in annotations])
                errors["one-pixel"] += list(np.abs(z1 - truth)[np.isfinite(z1)] / truth[np.isfinite(z1)])
                failures["one-pixel"] += int(np.sum(~np.isfinite(z1)))
    for name, count in failures.items():
        print(f"  {name}: {len(errors[name])} objects measured, {count} without depth")
    return errors


def scenes() -> None:
    with tempfile.TemporaryDirectory(prefix="bench_stereo_") as tmp:
        tmp = Path(tmp)
        found = synthgen_scenes(tmp)
        sets = [("synthgen", found)] if found is not None else [
            ("synthetic flat trunks", synthetic_scenes(tmp / "flat", round_trunks=False)),
            ("synthetic round trunks", synthetic_scenes(tmp / "round", round_trunks=True))]
        for label, folder in sets:
            print(f"{label} scenes ({SCENES} pairs):")
            errors = scene_errors(folder)
            medians = {name: float(np.median(values)) for name, values in errors.items()}
            for name in ("fast", "accurate"):
                result(f"{label}: median relative depth error of location_3d, {name} (goal <= 1 %)",
                       100 * medians[name], "%", fmt=".2f")
                # The median hides a failing minority (a filter pulling trunks to the background did).
                result(f"{label}: objects with a relative depth error > 2 %, {name}",
                       100 * float(np.mean(np.asarray(errors[name]) > 0.02)), "%", fmt=".1f")
            result(f"{label}: median relative depth error, one-pixel method (thesis)", 100 * medians["one-pixel"],
                   "%", fmt=".2f")
            result(f"{label}: accurate / one-pixel error (goal <= 0.5)", medians["accurate"] / medians["one-pixel"],
                   "x", fmt=".2f")


def main() -> int:
    middlebury()
    scenes()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
