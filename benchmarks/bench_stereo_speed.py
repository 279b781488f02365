"""Speed of the stereo pipeline on one 1982x1218 pair (the thesis camera's size).

The pair is ray-cast by ``stereo.synthetic``: a textured forest scene seen by a distorted,
slightly rotated rig (f = 991 px, about 90 degrees of horizontal field of view, 12 cm baseline),
so rectification does real work; the 20 largest trunks' visible masks are the detections.
Figures (minimum over interleaved repetitions, the machine being shared):

- the bare call: ``cv2.StereoSGBM_create(numDisparities=N, mode=SGBM_3WAY).compute`` on the raw
  full-resolution colour pair, every other parameter at OpenCV's default (blockSize 3, P1 = P2 =
  0, no speckle filter), N the same search range the presets use (min depth 1 m -> 128): the
  cheapest call that gives a full-resolution map of this pair;
- per preset: rectify (remap with cached maps), disparity, 3D attachment of 20 detections,
  and the whole ``process_pair`` (all three, as the CLI runs them), and whole / bare;
- once per calibration: the rectification maps.

Goals (issue 11): ``fast`` whole pair no slower than the bare call, ``accurate`` within 3x (it
matches both views at full resolution and completes the map: two SGBM passes are about 1.7x).
The tuned baseline (``stereo.disparity.tuned_sgbm``) is timed too, for reference.

The goal figures are wall times. On a shared machine they move with the load: a minimum over
repetitions favours the shorter call (a 2 s call finds a quiet spell more often than a 6 s
one), and the bare call's threads take a larger share of a busy machine than the pipeline's
serial steps. So the ratios are also given in CPU time (all threads of this process), which
the load changes little; the load average at the end is printed with them.
"""

from __future__ import annotations

import os
import time

import cv2
import numpy as np

from _common import peak_rss_mib, result
from stereo import synthetic
from stereo.config import load_stereo_config
from stereo.disparity import compute_disparity, num_disparities, search_range, tuned_sgbm
from stereo.pipeline import Detections, attach_3d, process_pair
from stereo.rectify import rectification, rectify_pair
from synthloc.boxes import boxes_xywh_to_xyxy, mask_bbox_xywh

SIZE, FOCAL_PX, BASELINE_M = (1982, 1218), 991.0, 0.12
REPEATS = 7


def make_pair():
    rig = synthetic.raw_rig(SIZE, FOCAL_PX, BASELINE_M)
    scene = synthetic.forest_scene(np.random.default_rng(0), n_trunks=30, depth_range_m=(2.0, 15.0),
                                   focal_px=FOCAL_PX, lateral_spread=0.85)
    left, right = synthetic.render_pair(scene, rig)
    masks = [left.object_id == t.object_index for t in scene.trunks]
    masks = sorted((m for m in masks if m.any()), key=lambda m: -int(m.sum()))[:20]
    masks = np.stack(masks)
    n = len(masks)
    detections = Detections(boxes_xywh_to_xyxy([mask_bbox_xywh(m) for m in masks]), masks, np.ones(n, bool),
                            np.ones(n), np.ones(n, np.int64), ("trunk",) * n, (None,) * n)
    return rig, left.image, right.image, detections


def best(times: list[float]) -> float:
    return 1000.0 * min(times)


def main() -> int:
    start = time.perf_counter()
    rig, left, right, detections = make_pair()
    print(f"rendered the {SIZE[0]}x{SIZE[1]} pair in {time.perf_counter() - start:.1f} s; "
          f"{len(detections)} detections; OpenCV {cv2.__version__}, {cv2.getNumThreads()} threads")
    calibration = rig.calibration
    t0 = time.perf_counter()
    rect = rectification(calibration, 0.0)
    maps_ms = 1000.0 * (time.perf_counter() - t0)
    max_d = search_range(rect.geometry, SIZE[0], min_depth_m=1.0)
    n_disp = num_disparities(max_d)
    configs = {name: load_stereo_config(preset_name=name, min_depth_m=1.0) for name in ("fast", "accurate")}

    def bare():
        return cv2.StereoSGBM_create(numDisparities=n_disp, mode=cv2.STEREO_SGBM_MODE_SGBM_3WAY).compute(left, right)

    times: dict[str, list[float]] = {}
    cpu_times: dict[str, list[float]] = {}
    statuses: dict[str, tuple[str, ...]] = {}

    def timed(key, fn):
        t, c = time.perf_counter(), time.process_time()
        out = fn()
        times.setdefault(key, []).append(time.perf_counter() - t)
        cpu_times.setdefault(key, []).append(time.process_time() - c)
        return out

    bare()
    tuned_sgbm(left, right, max_d)
    for config in configs.values():  # warm-up: caches, thread pools, first-call allocations
        process_pair(left, right, calibration, config, detections)
    for _ in range(REPEATS):
        timed("bare", bare)
        timed("tuned", lambda: tuned_sgbm(left, right, max_d))
        for name, config in configs.items():
            left_r, right_r = timed(f"{name} rectify", lambda: rectify_pair(rect, left, right))
            disparity = timed(f"{name} disparity", lambda: compute_disparity(left_r, right_r, config.disparity, max_d))
            timed(f"{name} 3d", lambda: attach_3d(rect, disparity, left_r, right_r, detections, config.localize))
            whole = timed(f"{name} whole", lambda: process_pair(left, right, calibration, config, detections))
            statuses[name] = whole.localization.status

    prefix = f"stereo {SIZE[0]}x{SIZE[1]}"
    result(f"{prefix} bare SGBM_3WAY call: cv2.StereoSGBM_create(numDisparities={n_disp}, mode=SGBM_3WAY), OpenCV's "
           "defaults otherwise (blockSize 3, P1 = P2 = 0), on the raw colour pair", best(times["bare"]), "ms",
           key=f"stereo_1982x1218_bare_sgbm_3way_numdisparities_{n_disp}")
    result(f"{prefix} tuned SGBM baseline (colour, block 5)", best(times["tuned"]), "ms")
    result(f"{prefix} rectification maps (once per calibration)", maps_ms, "ms")
    for name in configs:
        result(f"{prefix} {name} rectify", best(times[f"{name} rectify"]), "ms")
        result(f"{prefix} {name} disparity", best(times[f"{name} disparity"]), "ms")
        result(f"{prefix} {name} 3D attachment, {len(detections)} detections", best(times[f"{name} 3d"]), "ms")
        result(f"{prefix} {name} whole pair", best(times[f"{name} whole"]), "ms")
        print(f"  {name}: {statuses[name].count('ok')} of {len(detections)} detections with 3D")
        ratio = min(times[f"{name} whole"]) / min(times["bare"])
        goal = 1.0 if name == "fast" else 3.0
        result(f"{prefix} {name} whole pair / bare SGBM_3WAY (goal <= {goal:g})", ratio, "x", fmt=".2f",
               key=f"stereo_{name}_whole_pair_over_bare")
        cpu_ratio = min(cpu_times[f"{name} whole"]) / min(cpu_times["bare"])
        result(f"{prefix} {name} whole pair / bare SGBM_3WAY, CPU time of all threads", cpu_ratio, "x", fmt=".2f",
               key=f"stereo_{name}_whole_pair_over_bare_cpu")
    result(f"{prefix} bare SGBM_3WAY call, CPU time of all threads", 1000.0 * min(cpu_times["bare"]), "ms",
           key="stereo_1982x1218_bare_sgbm_3way_cpu")
    result("stereo speed benchmark peak memory", peak_rss_mib(), "MiB", fmt=".0f")
    # The machine is shared: SGBM's threads gain less on a loaded one than on a quiet one, so the
    # ratios above depend a little on the load (single-threaded steps weigh more when quiet).
    result("stereo speed benchmark: load average over 1 min at the end", os.getloadavg()[0], "", fmt=".1f")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
