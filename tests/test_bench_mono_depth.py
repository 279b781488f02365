"""The measuring helpers of benchmarks/bench_mono_depth.py, on a tiny synthgen --stereo set (no training)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "benchmarks"))

import bench_mono_depth as bench  # noqa: E402

from synthloc import coco  # noqa: E402
from synthloc.fileio import read_pfm  # noqa: E402


@pytest.fixture(scope="module")
def scenes(tmp_path_factory):
    """Four 160x120 stereo scenes of the benchmark's camera and depth range, with their depth labels."""
    root = tmp_path_factory.mktemp("bench_mono")
    assert bench.synthgen(["assets", "--out", str(root / "assets"), "--num-trunks", "3", "--num-backgrounds", "2",
                           "--num-distractors", "2", "--quiet"]) == 0
    config = root / "scene.yaml"
    config.write_text(yaml.safe_dump(bench.SCENE))
    folder = bench.generate(root / "assets", root / "set", 4, 1, "160x120", config)
    assert bench.stereo(["depth-labels", "--calib", str(folder / "calib.yaml"), "--disparity", str(folder / "disparity"),
                         "--out", str(root / "labels"), "--quiet"]) == 0
    return folder, root / "labels"


def true_maps(folder: Path) -> dict:
    geometry = bench.rectification(bench.read_calibration(folder / "calib.yaml")).geometry
    return {im["id"]: bench.true_depth(folder, im, geometry)
            for im in coco.load_dataset(folder / "annotations.json")["images"]}


def test_true_depth_maps_give_each_object_its_depth(scenes):
    folder, _ = scenes
    maps = true_maps(folder)
    errors = bench.object_errors(folder, maps)
    dataset = coco.load_dataset(folder / "annotations.json")
    assert len(errors) == sum(2 <= a["depth_m"] <= 15 for a in dataset["annotations"]) > 0
    assert np.median(errors) < 0.01  # the eroded mask's median is the object's own depth

    detections = json.loads(bench.gt_detections(folder, folder.parent / "dets.json", maps).read_text())
    assert len(detections) == len(dataset["annotations"])
    by_file = {im["id"]: im["file_name"] for im in dataset["images"]}
    truth = sorted((by_file[a["image_id"]], a["depth_m"]) for a in dataset["annotations"])
    got = sorted((d["file_name"], d["depth_mono_m"]) for d in detections)
    assert [name for name, _ in got] == [name for name, _ in truth]
    assert np.median([abs(g - t) / t for (_, g), (_, t) in zip(got, truth)]) < 0.01
    plain = json.loads(bench.gt_detections(folder, folder.parent / "plain.json").read_text())
    assert plain and not any("depth_mono_m" in d for d in plain)


def test_row_prior_is_the_training_labels_median_per_row(scenes):
    folder, labels = scenes
    prior = bench.row_prior(labels, folder)
    stack = np.stack([read_pfm(p) for p in sorted(labels.glob("*.pfm"))])
    assert prior.shape == (120,)
    np.testing.assert_allclose(prior, np.nanmedian(stack, axis=(0, 2)), rtol=1e-6)
    everything, objects, maps = bench.dense(prior, folder)
    assert {m.shape for m in maps.values()} == {(120, 160)}
    assert 0 < everything["coverage"] <= 1 and everything["abs_rel"] > 0 and objects["pixels"] > 0


def test_fog_blurs_every_other_right_view_and_keeps_the_inputs(scenes, tmp_path):
    folder, _ = scenes
    rights = sorted((folder / "right").iterdir())
    before = [p.read_bytes() for p in rights]
    out = bench.fog(folder, tmp_path / "fogged")
    assert [p.read_bytes() for p in rights] == before
    for k, path in enumerate(rights):
        original, fogged = cv2.imread(str(path)), cv2.imread(str(out / path.name))
        if k % 2:
            assert np.array_equal(original, fogged)
        else:
            assert fogged.std() < 0.2 * original.std()


def test_each_sources_labels_stay_its_own(scenes, tmp_path):
    """Issue 20 (6): the training scenes' exact labels and the user's pseudo-labels share names
    (both sets number their images from 000000.png); in one folder the second replaced the first."""
    folder, _ = scenes
    user = bench.generate(folder.parent / "assets", tmp_path / "user", 2, 3, "160x120", folder.parent / "scene.yaml")
    labels, pseudo = bench.make_labels(folder, user, tmp_path)
    train_names = {p.name for p in labels.glob("*.pfm")}
    assert train_names & {p.name for p in pseudo.glob("*.pfm")}  # the names collide: one folder would mix them
    truth = true_maps(folder)
    images = coco.load_dataset(folder / "annotations.json")["images"]
    assert train_names == {f"{Path(im['file_name']).stem}.pfm" for im in images}
    for image in images:  # every training label is its own scene's exact depth
        label = read_pfm(labels / f"{Path(image['file_name']).stem}.pfm")
        known = np.isfinite(label)
        assert known.mean() > 0.5
        np.testing.assert_allclose(label[known], truth[image["id"]][known], rtol=1e-4)


def test_overhead_times_the_model_with_and_without_its_head(scenes, tmp_path):
    """The last figures of the benchmark (its run of issue 20 failed there: a Predictor attribute
    that a refactor had removed), on an untrained tiny model with a depth head."""
    from detect.checkpoint import save_checkpoint
    from detect.models import ModelSpec
    from synthloc.config import to_dict

    folder, _ = scenes
    spec = ModelSpec("maskrcnn", "resnet18", 2, image_size=64, depth_head="inverse", fpn_channels=16)
    save_checkpoint(tmp_path / "m.pt", {"model_spec": to_dict(spec), "categories": [{"id": 1, "name": "trunk"}],
                                        "model": bench.build_model(spec).state_dict()})
    with_ms, without_ms = bench.overhead(tmp_path / "m.pt", folder)
    assert with_ms > 0 and without_ms > 0
