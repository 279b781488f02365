"""benchmarks/bench_sim2real.py without training: scoring and diagnostics, the plan of rows and
their names, the synthgen feature table, resume and refusal of a --keep of another configuration."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest
from pycocotools import mask as mask_utils

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

import bench_sim2real as bench  # noqa: E402
import sim2real_score as score  # noqa: E402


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


def test_diagnostics_count_fragments_on_the_trunk_and_detections_elsewhere():
    truth = _truth()
    # Photo 0: the trunk (x 10..14) cut into two confident fragments, a tree elsewhere, and a weak
    # detection that does not count. Photo 1: nothing.
    predictions = [{"file_name": "p0.jpg", "score": 0.9, "segmentation": _rle(_box_mask(10, 14, 0, 10))},
                   {"file_name": "p0.jpg", "score": 0.8, "segmentation": _rle(_box_mask(9, 14, 10, 20))},
                   {"file_name": "p0.jpg", "score": 0.7, "segmentation": _rle(_box_mask(20, 26))},
                   {"file_name": "p0.jpg", "score": 0.3, "segmentation": _rle(_box_mask(10, 14))}]
    found = score.diagnostics(predictions, truth)
    assert found["rate"] == 0.5  # photo 0's top detection is the trunk's upper half: IoU 40 / 80 px = 0.5
    assert found["per_trunk"] == 1.0  # two fragments on the one trunk of photo 0, none on photo 1's
    assert found["elsewhere"] == 0.5  # one confident detection off the trunks, over 2 photos
    assert found["top_iou"] == pytest.approx(0.25)  # median of 0.5 (photo 0) and 0 (no detection)
    assert score.spread([1.0, 3.0]) == (2.0, pytest.approx(2 ** 0.5)) and score.spread([4.0]) == (4.0, 0.0)


def _args(*argv):
    return bench.parse_args(list(argv))


def test_the_plan_names_rows_as_spec_keys_and_adds_bests_teacher():
    rows = bench.plan(_args("--headline"), 40)
    assert list(rows) == ["a_n10", "b_n10", "ptft_n10", "a", "b", "ptft", "best_n10", "best"]  # teachers first
    # make bench's plan: the headline, seeds 1 and 2 of the N = 10 rows of a and b, the 600-step
    # curve of a and b, and synthetic only with each feature off.
    rows = bench.plan(_args(), 40)
    assert {"a_n10_s1", "a_n10_s2", "b_n10_s2", "a_600steps", "b_600steps", "a_n10_nofit"} <= set(rows)
    assert "ptft_n10_s1" not in rows and "a_s1" not in rows and list(rows)[-2:] == ["best_n10", "best"]
    rows = bench.plan(_args("--n", "5", "--recipes", "b", "--seeds", "2", "--seed-n", "5", "--curve", "600",
                            "--no-ablations"), 40)
    assert list(rows) == ["a_600steps", "b_600steps", "b_n5", "b_n5_s1"]  # the longest first
    assert rows["b_n5_s1"].seed == 1 and rows["a_600steps"].steps == 600
    rows = bench.plan(_args("--only", "best_n10"), 40)
    assert list(rows) == ["ptft_n10", "best_n10"]
    assert list(bench.plan(_args("--n", "99", "--recipes", "a", "--headline"), 12)) == ["a"]  # N = all the photos
    with pytest.raises(SystemExit, match="not in this plan"):
        bench.plan(_args("--only", "zzz"), 40)
    with pytest.raises(SystemExit, match="unknown"):
        bench.plan(_args("--recipes", "a,x"), 40)
    with pytest.raises(SystemExit, match="positive whole numbers"):
        bench.plan(_args("--curve", "150,x"), 40)


def test_ablations_turn_one_available_feature_off(monkeypatch, capsys):
    assert {r.recipe for r in bench.plan(_args("--recipes", "b"), 40).values() if r.ablation} == {"a"}  # default
    rows = bench.plan(_args("--ablation-recipe", "best", "--recipes", "b"), 40)
    ablations = sorted(r.ablation for r in rows.values() if r.ablation and r.recipe == "best")
    assert ablations == sorted(f"no{k}" for k in bench.FEATURES)  # every realism feature synthgen has
    row = rows["best_n10_nojpeg"]
    assert row.features()["jpeg"] is False and all(on for k, on in row.features().items() if k != "jpeg")
    assert rows["ptft_n10_nojpeg"] == row.teacher()
    # A feature synthgen lacks stays off and its ablation row is skipped, saying why.
    monkeypatch.setitem(bench.FEATURES, "occluders", bench.FEATURES["occluders"].__class__("occluders", False))
    rows = bench.plan(_args("--ablation-recipe", "best", "--recipes", "b"), 40)
    assert "best_n10_nooccluders" not in rows and rows["best_n10_nojpeg"].features()["occluders"] is False
    assert "ablation nooccluders skipped" in capsys.readouterr().out


def test_a_keep_folder_of_another_configuration_is_refused(tmp_path):
    record = tmp_path / "rows" / "b.json"
    record.parent.mkdir()
    assert not bench.reuse(record, {"steps": 150})
    record.write_text(json.dumps({"params": {"steps": 150}, "bbox": 0.5}))
    assert bench.reuse(record, {"steps": 150})
    with pytest.raises(SystemExit, match=r"other parameters \(steps: \[150\], now \[300\]\)"):
        bench.reuse(record, {"steps": 300})
    (tmp_path / "notes.txt").write_text("mine")
    with pytest.raises(SystemExit, match="holds files but no bench.json"):
        bench.main(["--keep", str(tmp_path), "--train-images", str(tmp_path), "--train-masks", str(tmp_path),
                    "--test-images", str(tmp_path), "--test-masks", str(tmp_path)])


def test_stages_are_made_once_and_a_stopped_one_again(tmp_path):
    made = []
    args = _args()
    folders = {"train_images": tmp_path}
    b = bench.Bench(tmp_path / "work", args, folders)
    (tmp_path / "work").mkdir()
    b.stage("s", {"k": 1}, lambda f: made.append(f))
    b.stage("s", {"k": 1}, lambda f: made.append(f))
    assert len(made) == 1
    (tmp_path / "work" / "s" / "params.json").unlink()  # stopped before the end: made again
    (tmp_path / "work" / "s" / "half.txt").write_text("")
    b.stage("s", {"k": 1}, lambda f: made.append(f))
    assert len(made) == 2 and not (tmp_path / "work" / "s" / "half.txt").exists()
    with pytest.raises(SystemExit, match="other parameters"):
        b.stage("s", {"k": 2}, lambda f: None)


def test_report_prints_every_rows_figures_and_the_seeds_spread(capsys):
    rows = bench.plan(_args("--recipes", "a,b", "--n", "40", "--seeds", "2", "--seed-n", "40", "--curve", "",
                                 "--no-ablations"), 40)
    finished = {name: {"bbox": 0.5, "segm": 0.4 + 0.2 * r.seed, "rate": 0.5, "top_iou": 0.6, "per_trunk": 1.2,
                       "elsewhere": 0.3, "cpu": 60.0, "steps": 150} for name, r in rows.items()}
    bench.report(finished, rows, 4)
    out = capsys.readouterr().out
    keys = [line.split("\t")[4] for line in out.splitlines() if line.startswith("RESULT")]
    assert "a_main_trunk_pct" in keys and "a_s1_main_trunk_pct" in keys and "a_segm_ap50" in keys
    assert "a_seeds_mean_segm_ap50" in keys and "a_per_trunk" in keys and "a_train_cpu_min" in keys
    assert "RESULT\tsim2real a: segm AP50, mean of 2 seeds\t0.500\t\ta_seeds_mean_segm_ap50" in out
    assert "RESULT\tsim2real a_s1 / b_s1, segm AP50\t1.00\tx\ta_s1_over_b_s1_segm" in out  # 0.6 / 0.6
    assert "a_over_b_bbox" in keys and "b_over_b_bbox" not in keys


def test_without_the_data_nothing_is_measured(monkeypatch, capsys, tmp_path):
    monkeypatch.setattr(bench, "CHERRY", tmp_path / "absent")
    assert bench.main([]) == 0 and "nothing measured" in capsys.readouterr().out
