"""Real data (skipped without ../shared/data): Middlebury v2 pairs with ground truth."""

import json

import cv2
import numpy as np
import pytest

from stereo.cli import main
from stereo.disparity import PRESETS, compute_disparity, tuned_sgbm
from stereo.evaluate import disparity_metrics
from stereo.io import read_disparity, read_eval_mask
from synthloc.fileio import write_pfm


def scene(shared_data, name):
    folder = shared_data / "stereo" / "middlebury-v2" / name
    scale, max_disparity = (int(v) for v in (folder / "info.txt").read_text().split()[:2])
    return folder, scale, max_disparity


@pytest.mark.parametrize("name", ["tsukuba", "teddy"])
def test_accurate_preset_beats_the_tuned_sgbm_on_bad2(shared_data, name):
    folder, scale, max_disparity = scene(shared_data, name)
    left, right = cv2.imread(str(folder / "imL.png")), cv2.imread(str(folder / "imR.png"))
    gt = read_disparity(folder / "groundtruth.png", scale)
    bad2_tuned = disparity_metrics(tuned_sgbm(left, right, max_disparity), gt)["all"]["bad2"]
    result = compute_disparity(left, right, PRESETS["accurate"], max_disparity)
    figures = disparity_metrics(result.disparity_px, gt)
    assert figures["density"] == 1.0
    assert figures["all"]["bad2"] <= 0.7 * bad2_tuned
    assert figures["all"]["bad2"] < 0.06


def test_eval_disparity_reads_palette_ground_truth_and_masks(shared_data, tmp_path):
    folder, scale, _ = scene(shared_data, "tsukuba")  # palette PNGs: read as grey
    gt = read_disparity(folder / "groundtruth.png", scale)
    assert np.nanmax(gt) <= 15 and np.nanmin(gt) >= 0
    mask = read_eval_mask(folder / "nonocc.png", gt.shape)
    assert 0.7 < mask.mean() < 1.0  # tsukuba leaves its borders out
    write_pfm(tmp_path / "pred.pfm", np.where(np.isfinite(gt), gt + 1.5, np.nan))
    assert main(["eval-disparity", "--pred", str(tmp_path / "pred.pfm"), "--gt", str(folder / "groundtruth.png"),
                 "--gt-scale", str(scale), "--mask", str(folder / "nonocc.png"), "--json", str(tmp_path / "f.json"),
                 "--quiet"]) == 0
    figures = json.loads((tmp_path / "f.json").read_text())
    assert figures["all"]["bad1"] == 1.0 and figures["all"]["bad2"] == 0.0
    assert figures["pixels"] == int((mask & np.isfinite(gt)).sum())
