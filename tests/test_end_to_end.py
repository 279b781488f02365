"""One tiny run of the whole chain on CPU: synthgen -> detect train -> stereo localize -> eval.

Sizes are tiny and training is two steps, so the figures mean nothing; what is checked is that
every stage reads what the previous one wrote and writes well-formed outputs (SPEC's formats).
"""

import json
import math

import pytest

from detect.cli import main as detect
from stereo.cli import main as stereo
from synthgen.cli import main as synthgen

DETECTION_KEYS = ["category_id", "category", "score", "bbox", "segmentation", "location_3d", "base_3d",
                  "distance_m", "diameter_m", "depth_std_m", "valid_fraction", "status"]
LOCALIZATION_KEYS = {"matched", "missed", "median_abs_depth_error_m", "mean_abs_depth_error_m",
                     "median_rel_depth_error", "rmse_location_3d_m", "rmse_base_3d_m", "by_distance"}


def run(main, *argv):
    code = main([str(a) for a in argv] + ["--quiet"])
    assert code == 0, f"{main.__module__} {argv[0]} exited {code}"


def finite_json(value):
    """No NaN or inf anywhere (strict JSON readers would refuse them)."""
    if isinstance(value, float):
        return math.isfinite(value)
    if isinstance(value, dict):
        return all(finite_json(v) for v in value.values())
    if isinstance(value, list):
        return all(finite_json(v) for v in value)
    return True


@pytest.mark.slow
def test_synthgen_detect_stereo_chain(tmp_path):
    assets = tmp_path / "assets"
    run(synthgen, "assets", "--out", assets, "--num-trunks", "6", "--num-backgrounds", "3",
        "--num-distractors", "2")
    sources = ["--foregrounds", assets / "foregrounds", "--backgrounds", assets / "backgrounds",
               "--distractors", assets / "distractors"]
    run(synthgen, "generate", *sources, "--out", tmp_path / "train", "--num-images", "8", "--size", "128x96",
        "--split", "train=0.75,val=0.25", "--seed", "1")
    run(synthgen, "generate", *sources, "--out", tmp_path / "test", "--num-images", "2", "--size", "256x160",
        "--stereo", "--seed", "2")

    run(detect, "train", "--train", tmp_path / "train" / "annotations_train.json",
        "--val", tmp_path / "train" / "annotations_val.json", "--out", tmp_path / "run",
        "--model", "maskrcnn", "--backbone", "resnet18", "--weights", "none", "--epochs", "1",
        "--batch-size", "3", "--image-size", "64", "--device", "cpu", "--workers", "0",
        "--set", "model.proposals_train=100", "--set", "model.proposals_test=50",
        "--set", "model.roi_samples_per_image=32", "--set", "model.fpn_channels=64")
    for name in ("config.yaml", "last.pt", "best.pt", "metrics.csv", "metrics.json"):
        assert (tmp_path / "run" / name).is_file(), name

    # A two-step model finds little; a zero threshold still sends its guesses through the chain.
    results = tmp_path / "loc" / "results.json"
    run(stereo, "localize", "--calib", tmp_path / "test" / "calib.yaml", "--left", tmp_path / "test" / "images",
        "--right", tmp_path / "test" / "right", "--checkpoint", tmp_path / "run" / "best.pt",
        "--score-threshold", "0.0", "--device", "cpu", "--preset", "fast", "--out", results,
        "--overlay", tmp_path / "loc" / "overlays")
    data = json.loads(results.read_text())
    assert finite_json(data)
    gt = json.loads((tmp_path / "test" / "annotations.json").read_text())
    assert sorted(im["file_name"] for im in data["images"]) == sorted(im["file_name"] for im in gt["images"])
    detections = [d for im in data["images"] for d in im["detections"]]
    assert detections, "a zero score threshold keeps the untrained model's detections"
    for det in detections:
        assert list(det)[:len(DETECTION_KEYS)] == DETECTION_KEYS
        assert det["category"] == "trunk" and isinstance(det["segmentation"]["counts"], str)
        if det["status"] == "ok":
            assert det["location_3d"][2] > 0 and det["distance_m"] > 0
        else:
            assert det["location_3d"] is None and det["distance_m"] is None
    overlays = (tmp_path / "loc" / "overlays").iterdir()
    assert sorted(p.name for p in overlays if not p.name.startswith(".")) == \
        sorted(im["file_name"] for im in gt["images"])  # (less the record of what localize wrote there)

    figures_path = tmp_path / "loc" / "localization.json"
    run(stereo, "eval-localization", "--results", results, "--gt", tmp_path / "test" / "annotations.json",
        "--json", figures_path)
    figures = json.loads(figures_path.read_text())
    assert LOCALIZATION_KEYS <= set(figures)
    assert figures["matched"] + figures["missed"] == len(gt["annotations"])
