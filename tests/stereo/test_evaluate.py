"""Evaluation figures on hand-computed cases."""

import math

import numpy as np
import pytest

from stereo.evaluate import (ObjectOutcome, depth_map_metrics, depth_metrics, disparity_metrics, localization_metrics,
                            localization_outcomes, match_by_iou, mean_depth_metrics)
from synthloc.masks import encode_rle
from synthloc.stereo_geometry import StereoGeometry

NAN = np.nan


def test_disparity_metrics_all_counts_missing_estimates_as_errors():
    pred = np.array([[1.0, 2.0, NAN], [4.0, 10.0, 6.0]])
    gt = np.array([[1.5, 2.0, 3.0], [NAN, 7.0, 6.1]])
    m = disparity_metrics(pred, gt)
    # known pixels: 5; errors 0.5, 0, missing (gt 3), 3, 0.1
    assert m["pixels"] == 5 and m["density"] == pytest.approx(0.8)
    a, e = m["all"], m["estimated"]
    assert a["epe"] == pytest.approx(6.6 / 5)
    assert a["rmse"] == pytest.approx(math.sqrt(18.26 / 5))
    assert (a["bad1"], a["bad2"], a["bad3"], a["bad4"], a["d1"]) == pytest.approx((0.4, 0.4, 0.2, 0.2, 0.2))
    assert e["epe"] == pytest.approx(3.6 / 4)
    assert (e["bad1"], e["bad2"], e["bad3"], e["bad4"], e["d1"]) == pytest.approx((0.25, 0.25, 0.0, 0.0, 0.0))
    masked = disparity_metrics(pred, gt, mask=np.array([[True, True, False], [True, True, True]]))
    assert masked["all"] == masked["estimated"] and masked["density"] == 1.0


def test_d1_needs_both_three_pixels_and_five_percent():
    gt = np.array([[100.0, 10.0]])
    m = disparity_metrics(np.array([[104.0, 14.0]]), gt)  # 4 px: 4 % of 100 (inlier), 40 % of 10 (outlier)
    assert m["all"]["d1"] == pytest.approx(0.5)


def test_disparity_metrics_errors():
    with pytest.raises(ValueError, match="one size"):
        disparity_metrics(np.zeros((2, 2)), np.zeros((2, 3)))
    with pytest.raises(ValueError, match="no known pixel"):
        disparity_metrics(np.zeros((2, 2)), np.full((2, 2), NAN))


def test_depth_metrics_by_hand():
    g = StereoGeometry(focal_px=100.0, cx_px=0.0, cy_px=0.0, baseline_m=0.1)  # Z = 10 / d
    m = depth_metrics(np.array([[10.0, 5.0, NAN]]), np.array([[8.0, 5.0, 3.0]]), g)  # Z 1, 2 vs 1.25, 2
    assert m["pixels"] == 2
    assert m["rmse_m"] == pytest.approx(math.sqrt(0.0625 / 2))
    assert m["mae_m"] == pytest.approx(0.125)
    assert m["irmse_per_km"] == pytest.approx(math.sqrt(200.0 ** 2 / 2))
    assert m["imae_per_km"] == pytest.approx(100.0)
    assert m["abs_rel"] == pytest.approx(0.1)
    assert (m["delta1"], m["delta2"], m["delta3"]) == pytest.approx((0.5, 1.0, 1.0))
    empty = depth_metrics(np.full((1, 2), NAN), np.ones((1, 2)), g)
    assert empty["pixels"] == 0 and empty["rmse_m"] is None


def test_depth_map_metrics_by_hand():
    pred = np.array([[2.0, 4.0, 10.0, NAN, 1.0, 0.0]])
    gt = np.array([[1.0, 4.0, 8.0, 3.0, 100.0, 5.0]])  # 100 m is beyond max_depth; pred 0 is no prediction
    m = depth_map_metrics(pred, gt, max_depth_m=80.0)
    # evaluated: (2, 1), (4, 4), (10, 8); 3 and 5 m have no prediction
    assert m["pixels"] == 3 and m["coverage"] == pytest.approx(3 / 5)
    assert m["abs_rel"] == pytest.approx((1.0 + 0.0 + 0.25) / 3)
    assert m["sq_rel"] == pytest.approx((1.0 + 0.0 + 0.5) / 3)
    assert m["rmse_m"] == pytest.approx(math.sqrt(5.0 / 3))
    assert m["rmse_log"] == pytest.approx(math.sqrt((math.log(2) ** 2 + math.log(1.25) ** 2) / 3))
    assert m["log10"] == pytest.approx((math.log10(2) + math.log10(1.25)) / 3)
    assert (m["delta1"], m["delta2"], m["delta3"]) == pytest.approx((1 / 3, 2 / 3, 2 / 3))  # 1.25^2 = 1.5625 < 2
    assert m["mae_m"] == pytest.approx(1.0)
    masked = depth_map_metrics(pred, gt, np.array([[False, True, True, True, True, True]]), min_depth_m=5.0,
                               max_depth_m=80.0)
    assert masked["pixels"] == 1 and masked["abs_rel"] == pytest.approx(0.25)  # only 8 m (5 m has no prediction)
    none = depth_map_metrics(np.full((1, 2), NAN), np.ones((1, 2)))
    assert none["pixels"] == 0 and none["abs_rel"] is None and none["coverage"] == 0.0
    mean = mean_depth_metrics([m, masked, none])
    assert mean["abs_rel"] == pytest.approx((m["abs_rel"] + 0.25) / 2) and mean["pixels"] == 4 and mean["images"] == 3
    with pytest.raises(ValueError, match="one size"):
        depth_map_metrics(np.ones((2, 2)), np.ones((2, 3)))


def test_figures_by_depth_source_estimate_and_fallback():
    def outcome(z, source, err, mono=None, ground=None, stereo_status="ok"):
        return ObjectOutcome(gt_depth_m=z, gt_location_3d=(0.0, 0.0, z), gt_base_3d=None, gt_width_m=None,
                             matched=True, location_3d=None if source is None else (0.0, 0.0, z * (1 + err)),
                             depth_source=source, stereo_status=stereo_status, depth_mono_m=mono,
                             depth_ground_m=ground)

    outcomes = [outcome(4.0, "stereo", 0.01, mono=4.4, ground=4.1),
                outcome(8.0, "ground", 0.03, mono=7.2, ground=8.24, stereo_status="no_valid_depth"),
                outcome(12.0, "mono", 0.10, mono=13.2, stereo_status="too_few_pixels"),
                outcome(6.0, None, 0.0, stereo_status="no_valid_depth")]
    m = localization_metrics(outcomes)
    assert m["by_source"]["stereo"]["matched"] == 1 and m["by_source"]["mono"]["median_rel_depth_error"] == \
        pytest.approx(0.10)
    assert m["by_source"]["ground"]["by_distance"]["5-10"]["median_rel_depth_error"] == pytest.approx(0.03)
    mono = m["by_estimate"]["depth_mono_m"]
    assert (mono["objects"], mono["matched"]) == (4, 3) and mono["median_rel_depth_error"] == pytest.approx(0.10)
    assert m["by_estimate"]["depth_ground_m"]["median_rel_depth_error"] == pytest.approx(0.0275)  # 0.025, 0.03
    assert m["fallback"] == {"stereo_failed": 3, "recovered": 2, "recovered_fraction": pytest.approx(2 / 3),
                             "median_rel_depth_error": pytest.approx(0.065)}


def square(y, x, size, shape=(40, 40)):
    m = np.zeros(shape, bool)
    m[y:y + size, x:x + size] = True
    return m


def rle(mask):
    r = encode_rle(mask)
    return {"size": r["size"], "counts": r["counts"].encode("ascii")}


def test_match_by_iou_is_greedy_by_score_and_one_to_one():
    gt = [rle(square(0, 0, 10)), rle(square(20, 20, 10))]
    dets = [rle(square(1, 0, 10)),   # IoU 0.82 with gt 0, lower score
            rle(square(0, 2, 10)),   # IoU 0.67 with gt 0, higher score: wins gt 0
            rle(square(25, 25, 10))]  # IoU 0.14 with gt 1: below 0.5
    matches = match_by_iou(dets, [0.5, 0.9, 0.8], gt)
    assert [(d, g) for d, g, _ in matches] == [(1, 0)]
    assert matches[0][2] == pytest.approx(80 / 120)
    assert match_by_iou([], [], gt) == []


def test_localization_metrics_by_hand():
    def outcome(z, err, matched=True, measured=True, base=True):
        loc = (0.0, 0.0, z + err) if measured else None
        return ObjectOutcome(gt_depth_m=z, gt_location_3d=(0.0, 0.0, z), gt_base_3d=(0.0, 1.0, z), gt_width_m=0.3,
                             matched=matched, location_3d=loc, base_3d=(0.0, 1.0, z + err) if base and measured else None,
                             diameter_m=0.33 if measured else None)

    outcomes = [outcome(3.0, 0.03), outcome(7.0, -0.14), outcome(12.0, 0.6), outcome(25.0, 0.0, matched=False),
                outcome(8.0, 0.0, measured=False)]
    m = localization_metrics(outcomes, false_positives=2)
    assert (m["objects"], m["matched"], m["missed"], m["without_depth"], m["false_positives"]) == (5, 3, 2, 1, 2)
    assert m["median_abs_depth_error_m"] == pytest.approx(0.14)
    assert m["mean_abs_depth_error_m"] == pytest.approx((0.03 + 0.14 + 0.6) / 3)
    assert m["median_rel_depth_error"] == pytest.approx(0.02)  # 0.01, 0.02, 0.05
    assert m["rmse_location_3d_m"] == pytest.approx(math.sqrt((0.03 ** 2 + 0.14 ** 2 + 0.6 ** 2) / 3))
    assert m["rmse_base_3d_m"] == pytest.approx(m["rmse_location_3d_m"])
    assert m["median_rel_diameter_error"] == pytest.approx(0.1)
    bins = m["by_distance"]
    assert list(bins) == ["0-5", "5-10", "10-20", ">20"]
    assert (bins["5-10"]["objects"], bins["5-10"]["matched"], bins["5-10"]["missed"]) == (2, 1, 1)
    assert bins[">20"]["matched"] == 0 and bins[">20"]["median_abs_depth_error_m"] is None


def test_distance_bins_use_the_euclidean_distance_of_the_true_location():
    # Depth 4 m but 3 m to the side: 5 m away, so in the 5-10 m bin (by depth it would be 0-5 m).
    aside = ObjectOutcome(gt_depth_m=4.0, gt_location_3d=(3.0, 0.0, 4.0), gt_base_3d=None, gt_width_m=None,
                          matched=True, location_3d=(3.0, 0.0, 4.1))
    ahead = ObjectOutcome(gt_depth_m=4.0, gt_location_3d=None, gt_base_3d=None, gt_width_m=None, matched=True,
                          location_3d=(0.0, 0.0, 4.2))  # no location: its depth is the distance
    assert aside.gt_distance_m == pytest.approx(5.0) and ahead.gt_distance_m == 4.0
    bins = localization_metrics([aside, ahead])["by_distance"]
    assert (bins["0-5"]["objects"], bins["5-10"]["objects"]) == (1, 1)
    assert bins["5-10"]["median_abs_depth_error_m"] == pytest.approx(0.1)
    assert bins["0-5"]["median_abs_depth_error_m"] == pytest.approx(0.2)


def test_unreadable_segmentations_name_the_detection_or_annotation():
    gt = {"images": [{"id": 1, "file_name": "a.png", "width": 40, "height": 40}],
          "annotations": [{"id": 7, "image_id": 1, "bbox": [0, 0, 10, 10], "depth_m": 3.0,
                           "segmentation": [[0, 0, 10, 0, 10, 10]]}], "categories": [{"id": 1, "name": "trunk"}]}
    det = {"bbox": [0, 0, 10, 10], "segmentation": [[0, 0, float("nan"), 0, 10, 10]], "score": 1.0}
    results = [{"file_name": "a.png", "width": 40, "height": 40, "detections": [{"bbox": [0, 0, 1e9, 1e9]}, det]}]
    with pytest.raises(ValueError, match="r.json: image 'a.png', detection 1: polygon 0 holds a non-numeric or non-finite coordinate"):
        localization_outcomes(results, gt, where="r.json", gt_where="gt.json")
    results[0]["detections"] = [{"bbox": [0, 0, 1e9, 1e9]}]  # a huge box is clipped, not a crash
    gt["annotations"][0]["segmentation"] = {"size": [20, 20], "counts": "00"}
    with pytest.raises(ValueError, match=r"gt.json: image 'a.png', annotation 7: RLE size \[20, 20\]"):
        localization_outcomes(results, gt, where="r.json", gt_where="gt.json")
    gt["annotations"][0]["segmentation"] = [[0, 0, 10, 0, 10, 10, 0, 10]]
    outcomes, false_positives = localization_outcomes(results, gt, where="r.json", gt_where="gt.json")
    assert outcomes[0].matched is False and false_positives == 1  # the huge box covers the image: IoU 1/16
