"""detect predict and the Python API: arrays, COCO results with RLE, image ids, overlays."""

import json

import cv2
import numpy as np
import pytest
from pycocotools import mask as mask_utils

from detect.predict import Predictor
from synthloc.coco import load_dataset
from synthloc.detections import Detections


def test_python_api_on_numpy_images(tiny_run):
    predictor = Predictor.from_checkpoint(tiny_run.dir / "best.pt", device="cpu", score_threshold=0.0, batch_size=2)
    assert predictor.categories == {1: "trunk"} and predictor.has_masks
    image = cv2.imread(str(tiny_run.data.images / tiny_run.data.file_names("val")[0]))
    dets = predictor(image)
    assert isinstance(dets, Detections) and len(dets) > 0
    n = len(dets)
    assert dets.boxes_xyxy.shape == (n, 4) and dets.boxes_xyxy.dtype == np.float32
    assert dets.scores.shape == (n,) and np.all(np.diff(dets.scores) <= 0)
    assert dets.category_ids.tolist() == [1] * n and dets.categories == ("trunk",) * n
    assert dets.masks.shape == (n, 96, 128) and dets.masks.dtype == bool
    many = predictor([image, image[:, ::-1].copy(), image])
    assert len(many) == 3 and np.allclose(many[0].scores, many[2].scores, atol=1e-5)
    with pytest.raises(ValueError, match=r"image 0 has shape \(96, 128\).*expected \(H, W, 3\) uint8 BGR"):
        predictor([image[:, :, 0]])


def test_score_threshold_applies(tiny_run):
    low = Predictor.from_checkpoint(tiny_run.dir / "best.pt", device="cpu", score_threshold=0.0)
    image = cv2.imread(str(tiny_run.data.images / tiny_run.data.file_names("val")[1]))
    scores = low(image).scores
    cut = float(np.median(scores))
    high = Predictor.from_checkpoint(tiny_run.dir / "best.pt", device="cpu", score_threshold=cut)
    assert np.all(high(image).scores >= cut) and len(high(image)) == int(np.sum(scores >= cut))


def test_cli_writes_coco_results_with_valid_rle_and_overlays(any_run, tmp_path, detect_cli):
    tiny_run = any_run
    out = tmp_path / "preds.json"
    code, stdout, err = detect_cli("predict", "--checkpoint", tiny_run.dir / "best.pt", "--images",
                                   tiny_run.data.images, "--out", out, "--score-threshold", "0.0",
                                   "--data", tiny_run.data.val, "--overlays", tmp_path / "overlays",
                                   "--workers", "0", "--batch-size", "3", "--quiet")
    assert code == 0, err
    results = json.loads(out.read_text())
    val = load_dataset(tiny_run.data.val)
    ids = {im["file_name"]: im["id"] for im in val["images"]}
    names = {r["file_name"] for r in results}
    # every image of the folder, in the dataset or not
    assert names == set(tiny_run.data.file_names("train")) | set(tiny_run.data.file_names("val"))
    for entry in results:
        assert set(entry) >= {"file_name", "category_id", "bbox", "score", "segmentation"}
        assert entry.get("image_id") == ids.get(entry["file_name"])  # image_id only for val images
        rle = dict(entry["segmentation"], counts=entry["segmentation"]["counts"].encode())
        assert entry["segmentation"]["size"] == [96, 128]
        mask = mask_utils.decode(rle)
        assert mask.shape == (96, 128)
        x, y, w, h = entry["bbox"]
        if mask.any():  # Mask R-CNN pastes masks into a box padded by 1/14 on each side
            ys, xs = np.nonzero(mask)
            px, py = 1 + w / 14, 1 + h / 14
            assert x - px <= xs.min() and xs.max() < x + w + px and y - py <= ys.min() and ys.max() < y + h + py
    overlays = sorted(p.name for p in (tmp_path / "overlays").iterdir() if not p.name.startswith("."))  # less the record
    assert overlays == sorted(p.name for p in tiny_run.data.images.iterdir())
    assert cv2.imread(str(tmp_path / "overlays" / overlays[0])).shape == (96, 128, 3)


def test_cli_on_one_file_without_dataset_has_no_image_id(tiny_run, tmp_path, detect_cli):
    out = tmp_path / "one.json"
    name = tiny_run.data.file_names("val")[0]
    code, _, err = detect_cli("predict", "--checkpoint", tiny_run.dir / "best.pt", "--images",
                              tiny_run.data.images / name, "--out", out, "--score-threshold",
                              "0.0", "--workers", "0", "--quiet")
    assert code == 0, err
    results = json.loads(out.read_text())
    assert results and all(r["file_name"] == name and "image_id" not in r for r in results)


def test_cli_with_nothing_above_the_threshold(tiny_run, tmp_path, detect_cli):
    out = tmp_path / "none.json"
    code, _, err = detect_cli("predict", "--checkpoint", tiny_run.dir / "best.pt", "--images", tiny_run.data.images,
                              "--out", out, "--score-threshold", "1.0", "--overlays", tmp_path / "overlays",
                              "--workers", "0", "--quiet")
    assert code == 0, err
    assert json.loads(out.read_text()) == []
    overlays = [p for p in (tmp_path / "overlays").iterdir() if not p.name.startswith(".")]  # less the record
    assert len(overlays) == len(list(tiny_run.data.images.iterdir()))
    code, _, err = detect_cli("predict", "--checkpoint", tiny_run.dir / "best.pt", "--images", tiny_run.data.images,
                              "--out", out, "--score-threshold", "1.0", "--overlays", tmp_path / "overlays",
                              "--workers", "0", "--quiet")
    assert code == 2 and f"--overlays {tmp_path / 'overlays'} already holds files: pass --overwrite" in err
    code, _, err = detect_cli("predict", "--checkpoint", tiny_run.dir / "best.pt", "--images", tiny_run.data.images,
                              "--out", out, "--overlays", tiny_run.data.images)
    assert code == 2 and f"--overlays {tiny_run.data.images} holds the input --images" in err
