"""The scoring helpers of benchmarks/bench_sim2real.py: the "main trunk found" rate and --collect (no training)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
from pycocotools import mask as mask_utils

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

import bench_sim2real as bench  # noqa: E402


def _rle(mask: np.ndarray) -> dict:
    rle = mask_utils.encode(np.asfortranarray(mask.astype(np.uint8)))
    return {"size": rle["size"], "counts": rle["counts"].decode()}


def _box_mask(x0, x1, y0=0, y1=20, shape=(20, 30)):
    mask = np.zeros(shape, bool)
    mask[y0:y1, x0:x1] = True
    return mask


def _truth():
    images = [{"id": k + 1, "file_name": f"images/p{k}.jpg", "width": 30, "height": 20} for k in range(2)]
    annotations = [{"id": 1, "image_id": 1, "category_id": 1, "segmentation": _rle(_box_mask(10, 14))},
                   # polygons, as LabelMe sets have them
                   {"id": 2, "image_id": 2, "category_id": 1, "segmentation": [[2, 0, 6, 0, 6, 20, 2, 20]]}]
    return {"images": images, "annotations": annotations, "categories": [{"id": 1, "name": "trunk"}]}


def test_the_main_trunk_is_found_only_by_the_top_scoring_detection():
    truth = _truth()
    hit, miss = _rle(_box_mask(10, 14)), _rle(_box_mask(20, 26))
    # Photo 0: the right mask scores highest. Photo 1: a detection elsewhere outscores the right one.
    predictions = [{"file_name": "p0.jpg", "score": 0.9, "segmentation": hit},
                   {"file_name": "p0.jpg", "score": 0.4, "segmentation": miss},
                   {"file_name": "p1.jpg", "score": 0.8, "segmentation": miss},
                   {"file_name": "p1.jpg", "score": 0.7, "segmentation": _rle(_box_mask(2, 6))}]
    assert bench.main_trunk_rate(predictions, truth) == 0.5
    assert bench.main_trunk_rate(predictions[:2], truth) == 0.5  # a photo without detections is a miss
    assert bench.main_trunk_rate([], truth) == 0.0


def test_collect_reports_the_trainings_that_finished(tmp_path, capsys):
    (tmp_path / "photos_test").mkdir()
    (tmp_path / "photos_test" / "annotations.json").write_text(json.dumps(_truth()))
    hit = {"file_name": "p0.jpg", "score": 0.9, "segmentation": _rle(_box_mask(10, 14))}
    for name, ap50 in (("a", 0.2), ("b", 0.8)):
        (tmp_path / f"metrics_{name}.json").write_text(json.dumps({"bbox": {"AP50": ap50}, "segm": {"AP50": ap50 / 2}}))
        (tmp_path / f"predictions_{name}.json").write_text(json.dumps([hit]))
    (tmp_path / "metrics_c.json").write_text("{}")  # predictions missing: the training did not finish
    rows = bench.collect(tmp_path, batch_size=4, steps=150)
    assert sorted(rows) == ["a", "b"] and rows["a"]["rate"] == 0.5 and rows["a"]["cpu"] is None
    bench.report(rows, 4)
    out = capsys.readouterr().out
    assert "RESULT\tsim2real synthetic only / real only, bbox AP50 (goal >= 0.9)\t0.25\tx\ta_over_b_bbox" in out
    assert "train_cpu_min" not in out  # no CPU time was recorded for them
