"""synthgen generate --stereo: images/s at 1982x1218 (the thesis camera's size) and 960x600, and
the SGBM check on a 12-pair run.

Speed: fresh ``synthgen generate --stereo`` processes on the embedded default assets (with
distractors), one worker, default config; wall time includes start-up and input checks, as a
user sees it. Each run writes both views, the disparity PFM and the annotations. Peak memory
is the main process's largest resident set (it includes the background cache, at most 256 MiB).

SGBM check: 12 pairs at 960x600 (seed 0, default config, ``--save-masks``). Plain OpenCV SGBM,
``cv2.StereoSGBM_create(0, N, 5, P1=8*3*5*5, P2=32*3*5*5)`` with N the ground truth's largest
disparity rounded up to 16, no post-processing; per annotated object the median of its valid
SGBM disparities inside the visible mask eroded by one pixel, against the ground truth
``f * B / depth_m``; the table also shows how much of each object the right camera sees
(``stereo_render.seen_in_right``: an object hidden there by a nearer one cannot be matched).
Objects with fewer than 30 valid pixels are counted, not measured. Then the
ground-truth masks are given to ``stereo localize`` (presets accurate and fast) as detections
and ``stereo eval-localization`` scores its 3D against the annotations.

Usage: ``python benchmarks/bench_synthgen_stereo.py [--images N] [--keep DIR] [--sgbm-only]``.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

import cv2
import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent))

from _common import result  # noqa: E402
from _synthgen_common import default_assets, report_machine_load  # noqa: E402
from _synthgen_common import generate as generate_run  # noqa: E402

from stereo.disparity import disparity_from_sgbm, num_disparities  # noqa: E402
from synthgen.stereo_render import seen_in_right  # noqa: E402
from synthloc.coco import annotations_by_image  # noqa: E402
from synthloc.fileio import read_pfm, read_yaml  # noqa: E402

SGBM_PAIRS, SGBM_SIZE = 12, "960x600"
MIN_PIXELS = 30


def generate(assets: Path, out: Path, n: int, size: str, *extra: str) -> tuple[float, float, float, float]:
    return generate_run(assets, out, n, "--size", size, "--stereo", *extra)


def speed(assets: Path, root: Path, n: int) -> None:
    report_machine_load()
    for size, count in (("1982x1218", n), ("960x600", 2 * n)):
        wall, own, _, cpu = generate(assets, root / f"speed_{size}", count, size)
        result(f"generate --stereo {size}, 1 worker ({count} pairs)", count / wall, "pairs/s")
        result(f"CPU time per pair {size}, 1 worker", 1000 * cpu / count, "ms")
        result(f"peak memory {size}, 1 worker", own, "MiB")
    _, own_long, _, _ = generate(assets, root / "speed_long", 6 * n, "960x600")
    result(f"peak memory 960x600, 1 worker, {6 * n} pairs (flat in the number of pairs)", own_long, "MiB")
    raw = root / "raw.yaml"
    raw.write_text("camera:\n  rectified: false\n")
    wall, _, _, cpu = generate(assets, root / "speed_raw", 2 * n, "960x600", "--config", str(raw))
    result(f"generate --stereo 960x600 unrectified (camera.rectified false), 1 worker ({2 * n} pairs)",
           2 * n / wall, "pairs/s")


def sgbm_check(out: Path) -> None:
    """Plain SGBM against the ground truth, per object (a table) and over all objects."""
    calib = read_yaml(out / "calib.yaml", "calibration")
    fb = calib["K1"][0][0] * -calib["T"][0]
    data = json.loads((out / "annotations.json").read_text())
    by_image = annotations_by_image(data)
    errors, seen_errors, unmeasured, epe = [], [], 0, []
    print(f"{'image':>10s}{'ann':>6s}{'depth m':>9s}{'width px':>9s}{'pixels':>8s}{'in right':>9s}{'GT px':>8s}"
          f"{'SGBM px':>9s}{'error px':>9s}")
    for image in data["images"]:
        left = cv2.imread(str(out / "images" / image["file_name"]))
        right = cv2.imread(str(out / "right" / image["right_file_name"]))
        truth = read_pfm(out / "disparity" / image["disparity_file_name"])
        ids = cv2.imread(str(out / "masks" / image["file_name"]), cv2.IMREAD_UNCHANGED)
        block = 5
        n_disparities = num_disparities(float(truth.max()))
        sgbm = cv2.StereoSGBM_create(0, n_disparities, block, P1=8 * 3 * block ** 2, P2=32 * 3 * block ** 2)
        estimate = disparity_from_sgbm(sgbm.compute(left, right), 0, n_disparities)
        valid = np.isfinite(estimate)
        epe.append(float(np.mean(np.abs(estimate[valid] - truth[valid]))))
        seen = seen_in_right(truth)
        for ann in by_image.get(image["id"], []):
            mask = ids == ann["id"]
            inner = cv2.erode(mask.view(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
            values = estimate[inner & valid]
            d = fb / ann["depth_m"]
            in_right = float(seen[mask].mean())
            row = (f"{image['file_name']:>10s}{ann['id']:>6d}{ann['depth_m']:>9.2f}{ann['bbox'][2]:>9.0f}"
                   f"{values.size:>8d}{100 * in_right:>8.0f}%{d:>8.2f}")
            if values.size < MIN_PIXELS:
                unmeasured += 1
                print(f"{row}{'-':>9s}{'-':>9s}")
                continue
            median = float(np.median(values))
            errors.append(abs(median - d))
            if in_right >= 0.5:
                seen_errors.append(errors[-1])
            print(f"{row}{median:>9.2f}{errors[-1]:>9.3f}")
    errors_px = np.array(errors)
    result(f"SGBM check, {len(data['images'])} pairs {SGBM_SIZE}: objects measured", len(errors), "", fmt="d")
    result(f"SGBM check: objects with < {MIN_PIXELS} valid pixels (not measured)", unmeasured, "", fmt="d")
    result("SGBM check: median over objects of |median SGBM disparity - ground truth| (goal < 1)",
           float(np.median(errors_px)), "px", fmt=".3f")
    result("SGBM check: mean of that error", float(errors_px.mean()), "px", fmt=".3f")
    result("SGBM check: objects with error < 1 px", 100 * float(np.mean(errors_px < 1.0)), "%", fmt=".1f")
    result("SGBM check: worst object", float(errors_px.max()), "px", fmt=".3f")
    result("SGBM check: objects mostly hidden in the right view (< 50 % of the mask seen there)",
           len(errors) - len(seen_errors), "", fmt="d")
    result("SGBM check: worst object of those seen in the right view", max(seen_errors), "px", fmt=".3f")
    result("SGBM check: mean end-point error over all valid SGBM pixels", float(np.mean(epe)), "px", fmt=".3f")


def localization_check(out: Path) -> None:
    """The ground-truth masks as detections through ``stereo localize`` (each preset) and
    ``stereo eval-localization``."""
    data = json.loads((out / "annotations.json").read_text())
    names = {image["id"]: image["file_name"] for image in data["images"]}
    detections = [{"file_name": names[a["image_id"]], "category_id": a["category_id"], "bbox": a["bbox"],
                   "score": 1.0, "segmentation": a["segmentation"]} for a in data["annotations"]]
    (out / "gt_detections.json").write_text(json.dumps(detections))
    for preset in ("accurate", "fast"):
        results, figures_path = out / f"results_{preset}.json", out / f"localization_{preset}.json"
        for command in (
                ["localize", "--calib", str(out / "calib.yaml"), "--left", str(out / "images"), "--right",
                 str(out / "right"), "--detections", str(out / "gt_detections.json"), "--out", str(results),
                 "--preset", preset, "--quiet"],
                ["eval-localization", "--results", str(results), "--gt", str(out / "annotations.json"),
                 "--json", str(figures_path)]):
            done = subprocess.run([sys.executable, "-m", "stereo", *command], cwd=HERE.parent, capture_output=True,
                                  text=True)
            print(done.stdout.rstrip())
            if done.returncode != 0:
                raise SystemExit(f"stereo {command[0]} failed:\n{done.stderr}")
        figures = json.loads(figures_path.read_text())
        label = f"stereo localize --preset {preset} on the GT masks"
        result(f"{label}: matched objects with depth", figures["matched"], "", fmt="d")
        result(f"{label}: median relative depth error", 100 * figures["median_rel_depth_error"], "%", fmt=".2f")
        result(f"{label}: mean absolute depth error", figures["mean_abs_depth_error_m"], "m", fmt=".3f")
        result(f"{label}: RMSE location_3d", figures["rmse_location_3d_m"], "m", fmt=".3f")
        if figures["rmse_base_3d_m"] is not None:
            result(f"{label}: RMSE base_3d", figures["rmse_base_3d_m"], "m", fmt=".3f")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--images", type=int, default=20, help="pairs of the 1982x1218 speed run (twice as many "
                                                               "at 960x600; default 20)")
    parser.add_argument("--keep", help="folder to keep the outputs in (default: a temporary one)")
    parser.add_argument("--sgbm-only", action="store_true", help="only the 12-pair SGBM and localization check")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(args.keep or tmp)
        assets = default_assets(root)
        if not args.sgbm_only:
            speed(assets, root, args.images)
        out = root / "sgbm_check"
        generate(assets, out, SGBM_PAIRS, SGBM_SIZE, "--seed", "0", "--save-masks")
        sgbm_check(out)
        localization_check(out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
