"""synthgen generate --stereo end to end: ground truth against the rendered pair, plain SGBM,
3D fields against calibration and masks, the stereo package's reader and rectification,
determinism across workers, shards, merge and resume, bad input.

Inputs are drawn here: textured RGBA trunks, textured backgrounds, distractors. Images are small
(320x200, f = 160 px at 90 degrees of field of view), objects near (3-9 m) so that they are
some pixels wide.
"""

import json
import re

import cv2
import numpy as np
import pytest
import yaml

from synthgen.cli import main
from synthgen.config import GenerateConfig
from synthgen.generate import generate
from synthgen.merge import merge
from synthgen.stereo_render import seen_in_right
from synthloc.config import from_dict
from synthloc.fileio import read_pfm
from synthloc.masks import decode_segmentation

SIZE = (320, 200)
FOCAL_PX, BASELINE_M = 160.0, 0.12
CONFIG = {
    "num_images": 6, "size": list(SIZE), "save_masks": True,
    "objects": {"min_count": 2, "max_count": 5, "negative_fraction": 0.0,
                "size_m": {"width_range_m": [0.25, 0.6], "height_range_m": [1.0, 2.5]}},
    "distractors": {"max_count": 2},
    "scene": {"depth_range_m": [3.0, 9.0], "far_depth_range_m": [30.0, 60.0]},
    "camera": {"gain_range": [1.0, 1.0], "noise_sigma_range": [0.0, 0.0]},
    "annotation": {"min_visible_px": 30, "min_visible_fraction": 0.1},
}


def write_inputs(root):
    """fg/trunk/*.png textured RGBA trunks, bg/*.png textured backgrounds, dis/*.png distractors."""
    rng = np.random.default_rng(7)

    def texture(h, w, sigma):
        noise = cv2.GaussianBlur((rng.random((h, w, 3)) * 255).astype(np.uint8), (0, 0), sigma)
        return cv2.normalize(noise, None, 30, 220, cv2.NORM_MINMAX)

    for folder, count, (h, w) in (("fg/trunk", 4, (160, 36)), ("dis", 2, (60, 60))):
        (root / folder).mkdir(parents=True)
        for i in range(count):
            alpha = np.zeros((h, w), np.uint8)
            cv2.ellipse(alpha, (w // 2, h // 2), (w // 2 - 2, h // 2 - 1), 0, 0, 360, 255, -1)
            if folder == "fg/trunk":
                alpha[:, 2:w - 2] = 255  # a trunk: straight sides, flat base
            cv2.imwrite(str(root / folder / f"{i}.png"), cv2.merge([*cv2.split(texture(h, w, 0.8)), alpha]))
    (root / "bg").mkdir()
    for i in range(2):
        cv2.imwrite(str(root / "bg" / f"bg{i}.png"), texture(260, 400, 1.2))
    return root


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    return write_inputs(tmp_path_factory.mktemp("stereo_inputs"))


def config(**overrides):
    data = json.loads(json.dumps(CONFIG))
    for key, value in overrides.items():
        node = data
        *parents, last = key.split(".")
        for part in parents:
            node = node.setdefault(part, {})
        node[last] = value
    return from_dict(GenerateConfig, dict(data, stereo=True))


def run(inputs, out, cfg=None, **options):
    return generate(cfg or config(), inputs / "fg", inputs / "bg", out, inputs / "dis", **options)


@pytest.fixture(scope="module")
def stereo_run(inputs, tmp_path_factory):
    """A 6-pair --stereo run through the command line."""
    out = tmp_path_factory.mktemp("stereo") / "out"
    path = out.parent / "config.yaml"
    path.write_text(yaml.safe_dump(CONFIG))
    code = main(["generate", "--foregrounds", str(inputs / "fg"), "--backgrounds", str(inputs / "bg"),
                 "--distractors", str(inputs / "dis"), "--out", str(out), "--config", str(path), "--stereo",
                 "--quiet"])
    assert code == 0
    return out


def pairs(out):
    """Per image: (entry, left, right, disparity, id mask, annotations)."""
    data = json.loads((out / "annotations.json").read_text())
    for image in data["images"]:
        left = cv2.imread(str(out / "images" / image["file_name"]))
        right = cv2.imread(str(out / "right" / image["right_file_name"]))
        disparity = read_pfm(out / "disparity" / image["disparity_file_name"])
        ids = cv2.imread(str(out / "masks" / image["file_name"]), cv2.IMREAD_UNCHANGED)
        yield image, left, right, disparity, ids, [a for a in data["annotations"] if a["image_id"] == image["id"]]


# ------------------------------------------------------------------------------ the outputs
def test_outputs_follow_the_spec_and_the_stereo_reader_accepts_calib_yaml(stereo_run):
    from stereo.io import read_calibration

    calibration = read_calibration(stereo_run / "calib.yaml")
    assert calibration.rectified and calibration.image_size == SIZE
    geometry = calibration.rectified_geometry()
    assert (geometry.focal_px, geometry.baseline_m, geometry.doffs_px) == (FOCAL_PX, BASELINE_M, 0.0)
    assert (geometry.cx_px, geometry.cy_px) == ((SIZE[0] - 1) / 2, (SIZE[1] - 1) / 2)
    assert "mode: camera" in (stereo_run / "config.yaml").read_text()  # ground placement became camera
    count = 0
    for image, left, right, disparity, ids, annotations in pairs(stereo_run):
        assert image["right_file_name"] == image["file_name"]
        assert image["disparity_file_name"] == image["file_name"].replace(".png", ".pfm")
        assert left.shape == right.shape == (SIZE[1], SIZE[0], 3)
        assert disparity.dtype == np.float32 and disparity.shape == (SIZE[1], SIZE[0])
        assert np.all(np.isfinite(disparity)) and disparity.min() > 0
        for ann in annotations:
            assert set(ann) >= {"depth_m", "location_3d", "base_3d", "width_m"}
            assert np.array_equal(decode_segmentation(ann["segmentation"], SIZE[1], SIZE[0]), ids == ann["id"])
            count += 1
    assert count >= 12


def test_ground_truth_disparity_inside_every_visible_mask_is_f_b_over_z(stereo_run):
    for _, _, _, disparity, ids, annotations in pairs(stereo_run):
        for ann in annotations:
            expected = FOCAL_PX * BASELINE_M / ann["depth_m"]
            assert np.allclose(disparity[ids == ann["id"]], expected, rtol=1e-6)


def warp_error(left, right, disparity, compared, offset_px=0.0):
    """Per compared pixel, the mean absolute colour difference (8-bit levels) between the left
    view and the right view sampled at ``x - d - offset`` (bicubic)."""
    h, w = disparity.shape
    map_x = (np.arange(w, dtype=np.float32)[None, :] - disparity - offset_px).astype(np.float32)
    map_y = np.repeat(np.arange(h, dtype=np.float32)[:, None], w, axis=1)
    warped = cv2.remap(right, map_x, map_y, cv2.INTER_CUBIC)
    return np.abs(warped.astype(np.float32) - left.astype(np.float32)).mean(axis=2)[compared]


def test_warping_the_right_view_with_the_ground_truth_reproduces_the_left_view(stereo_run):
    for _, left, right, disparity, _, _ in pairs(stereo_run):
        # Compared where the match is seen and not next to a depth edge (blended outlines).
        edges = cv2.morphologyEx(disparity, cv2.MORPH_GRADIENT, np.ones((3, 3), np.uint8)) > 0.5
        near_edge = cv2.dilate(edges.view(np.uint8), np.ones((5, 5), np.uint8)) > 0
        compared = seen_in_right(disparity) & ~near_edge & (np.arange(disparity.shape[1])[None, :] - disparity >= 2)
        assert compared.mean() > 0.6
        error = warp_error(left, right, disparity, compared)
        assert error.mean() <= 1.0 and np.percentile(error, 95) <= 2.0, (error.mean(), np.percentile(error, 95))
        # A quarter pixel off is clearly worse: the ground truth is right to well under that.
        assert warp_error(left, right, disparity, compared, 0.25).mean() >= 2.5 * error.mean()


def test_plain_sgbm_recovers_each_objects_disparity(stereo_run):
    errors = []
    for _, left, right, disparity, ids, annotations in pairs(stereo_run):
        block = 5
        sgbm = cv2.StereoSGBM_create(minDisparity=0, numDisparities=16 * int(np.ceil(disparity.max() / 16 + 1)),
                                     blockSize=block, P1=8 * 3 * block ** 2, P2=32 * 3 * block ** 2)
        estimate = sgbm.compute(left, right).astype(np.float32) / 16.0
        estimate[estimate < 0] = np.nan
        for ann in annotations:
            inner = cv2.erode((ids == ann["id"]).view(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
            values = estimate[inner & np.isfinite(estimate)]
            if values.size >= 30:
                errors.append(abs(float(np.median(values)) - FOCAL_PX * BASELINE_M / ann["depth_m"]))
    assert len(errors) >= 10
    assert np.median(errors) < 1.0 and np.mean(np.array(errors) < 1.0) >= 0.8, errors


def test_location_and_base_are_consistent_with_the_calibration_and_the_masks(stereo_run):
    rig = yaml.safe_load((stereo_run / "config.yaml").read_text())["camera"]
    height_m, cx, cy = rig["height_m"], (SIZE[0] - 1) / 2, (SIZE[1] - 1) / 2
    checked_bases = 0
    for _, _, _, _, ids, annotations in pairs(stereo_run):
        for ann in annotations:
            z = ann["depth_m"]
            ys, xs = np.nonzero(ids == ann["id"])
            x, y, z_loc = ann["location_3d"]
            assert z_loc == z
            assert x == pytest.approx((xs.mean() - cx) * z / FOCAL_PX, abs=1e-5)
            assert y == pytest.approx((ys.mean() - cy) * z / FOCAL_PX, abs=1e-5)
            bx, by, bz = ann["base_3d"]
            assert bz == z and by == pytest.approx(height_m, abs=1e-5)  # on the ground (pitch 0: y = height)
            u, v = bx * FOCAL_PX / z + cx, by * FOCAL_PX / z + cy
            assert v >= ys.max() + 0.5 - 1e-3  # the visible part is never below the base
            if not ann["truncated"] and ann["occluded_fraction"] == 0:  # the whole base is seen
                checked_bases += 1
                assert v == pytest.approx(ys.max() + 0.5, abs=1e-3)
                bottom = xs[ys >= ys.max() - 1]
                assert bottom.min() - 0.5 <= u <= bottom.max() + 0.5
                widths = np.bincount(ys - ys.min())
                assert np.median(widths[widths > 0]) * z / FOCAL_PX == pytest.approx(ann["width_m"], rel=0.2)
            assert 0.25 * 0.9 <= ann["width_m"] <= 0.6 * 1.1
    assert checked_bases >= 3


# ------------------------------------------------------------------------ the same guarantees
def tree(folder):
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def test_stereo_is_byte_identical_across_workers_shards_merge_and_resume(inputs, stereo_run, tmp_path):
    cfg = config()
    reference = tree(stereo_run)
    run(inputs, tmp_path / "workers", cfg, workers=2)
    assert tree(tmp_path / "workers") == reference
    for k in (1, 2):
        run(inputs, tmp_path / f"shard{k}", cfg, shard=(k, 2))
    merge([tmp_path / "shard1", tmp_path / "shard2"], tmp_path / "merged")
    assert tree(tmp_path / "merged") == reference
    # A killed run: missing records, a missing right view, a half-written disparity, no COCO files.
    out = tmp_path / "workers"
    for stem in ("000001", "000004"):
        (out / ".synthgen" / "records" / f"{stem}.json").unlink()
    (out / "right" / "000004.png").unlink()
    (out / "disparity" / ".000001.pfm.k3x9q2ab.tmp.pfm").write_bytes(b"Pf\n")
    (out / "annotations.json").unlink()
    assert run(inputs, out, cfg, resume=True)["made"] == 2
    assert tree(out) == reference


def test_mono_camera_mode_lays_out_what_the_left_view_shows(inputs, stereo_run, tmp_path):
    cfg = from_dict(GenerateConfig, dict(json.loads(json.dumps(CONFIG)), placement={"mode": "camera"}))
    run(inputs, tmp_path / "mono", cfg)
    data = json.loads((tmp_path / "mono" / "annotations.json").read_text())
    assert data["annotations"] and all("location_3d" in a for a in data["annotations"])
    assert "right_file_name" not in data["images"][0]
    assert not (tmp_path / "mono" / "right").exists() and not (tmp_path / "mono" / "calib.yaml").exists()
    # The same objects, masks and 3D fields as the stereo run's left view.
    assert data["annotations"] == json.loads((stereo_run / "annotations.json").read_text())["annotations"]


# ------------------------------------------------------------------------- unrectified pairs
def test_an_unrectified_pair_rectifies_back_onto_the_ground_truth(inputs, tmp_path):
    from stereo.io import read_calibration
    from stereo.rectify import rectification, rectify_masks, rectify_pair

    out = tmp_path / "raw"
    run(inputs, out, config(num_images=3, **{"camera.rectified": False}))
    written = yaml.safe_load((out / "calib.yaml").read_text())
    calibration = read_calibration(out / "calib.yaml")
    assert not calibration.rectified and calibration.D1 == (-0.12, 0.03, 0.0005, -0.0004, 0.0)
    rect = rectification(calibration, 0.0)  # what stereo rectify does by default
    assert np.array_equal(rect.P1, np.array(written["rectification"]["P1"]))
    assert np.array_equal(rect.R1, np.array(written["rectification"]["R1"]))
    geometry = rect.geometry
    checked = 0
    for _, left, right, disparity, ids, annotations in pairs(out):
        rect_left, rect_right = rectify_pair(rect, left, right)
        h, w = disparity.shape
        map_x = (np.arange(w, dtype=np.float32)[None, :] - disparity).astype(np.float32)
        map_y = np.repeat(np.arange(h, dtype=np.float32)[:, None], w, axis=1)
        warped = cv2.remap(rect_right, map_x, map_y, cv2.INTER_LINEAR)
        compared = seen_in_right(disparity) & (np.arange(w)[None, :] - disparity >= 4)
        compared[:8], compared[-8:], compared[:, -8:] = False, False, False  # the rectified grid's border
        error = np.abs(warped.astype(np.int16) - rect_left.astype(np.int16)).max(axis=2)[compared]
        assert np.median(error) <= 2, np.median(error)
        for ann in annotations:
            # masks live on the raw left image; 3D in the raw left camera's frame
            assert np.array_equal(decode_segmentation(ann["segmentation"], h, w), ids == ann["id"])
            location_rect = rect.R1 @ np.array(ann["location_3d"])
            assert ann["depth_m"] == ann["location_3d"][2]
            inner = cv2.erode(rectify_masks(rect, (ids == ann["id"])[None])[0].view(np.uint8), np.ones((3, 3)))
            if inner.sum() >= 20:
                checked += 1
                truth = geometry.disparity_from_depth(location_rect[2])
                assert np.median(disparity[inner.astype(bool)]) == pytest.approx(truth, abs=1e-3)
    assert checked >= 3


def test_the_ground_of_an_unrectified_sets_config_gives_its_objects_depths(inputs, tmp_path):
    """Issue 20 (25): synthgen's camera height and pitch are the rectified camera's; read as the raw
    camera's, the plane was turned by R1 once too often (median ground-depth error 1.6 %)."""
    from stereo.cli import main as stereo

    out = tmp_path / "raw"
    run(inputs, out, config(num_images=3, **{"camera.rectified": False, "camera.pitch_deg": 4.0}))
    data = json.loads((out / "annotations.json").read_text())
    names = {im["id"]: im["file_name"] for im in data["images"]}
    dets = [{"file_name": names[a["image_id"]], "category_id": a["category_id"], "bbox": a["bbox"], "score": 1.0,
             "segmentation": a["segmentation"]} for a in data["annotations"]]
    (tmp_path / "dets.json").write_text(json.dumps(dets))
    results, figures = tmp_path / "results.json", tmp_path / "figures.json"
    assert stereo(["localize", "--calib", str(out / "calib.yaml"), "--left", str(out / "images"), "--right",
                   str(out / "right"), "--detections", str(tmp_path / "dets.json"), "--depth", "ground", "--ground",
                   str(out / "config.yaml"), "--out", str(results), "--quiet"]) == 0
    assert stereo(["eval-localization", "--results", str(results), "--gt", str(out / "annotations.json"), "--json",
                   str(figures), "--quiet"]) == 0
    ground = json.loads(figures.read_text())["by_estimate"]["depth_ground_m"]
    assert ground["matched"] >= 3
    assert ground["median_rel_depth_error"] < 0.005


# ------------------------------------------------------------------------------- bad input
@pytest.mark.parametrize("yaml_text, message", [
    ("placement:\n  mode: uniform\n", r"placement.mode: got 'uniform', expected camera or ground with --stereo"),
    ("objects:\n  category_size_m:\n    tree: {height_range_m: [1, 2]}\n",
     r"objects.category_size_m names 'tree', which is no category \(categories: trunk\)"),
    ("scene:\n  far_depth_range_m: [5, 10]\n", r"scene.far_depth_range_m: got \[5.0, 10.0\], expected \[low, high\]"),
    ("camera:\n  baseline_m: 120\n", r"camera.baseline_m: got 120.0, expected a value in \(0, 10\] metres"),
])
def test_bad_stereo_config_exits_2_with_one_line_and_writes_nothing(inputs, tmp_path, capsys, yaml_text, message):
    path = tmp_path / "c.yaml"
    path.write_text(yaml_text)
    code = main(["generate", "--foregrounds", str(inputs / "fg"), "--backgrounds", str(inputs / "bg"),
                 "--out", str(tmp_path / "out"), "--config", str(path), "--stereo", "--num-images", "2", "--quiet"])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and "Traceback" not in err
    assert re.search(message, err), err
    assert not (tmp_path / "out").exists()


def test_merge_refuses_a_stereo_shard_without_its_calibration(inputs, tmp_path, capsys):
    run(inputs, tmp_path / "a", config(num_images=2), shard=(1, 2))
    (tmp_path / "a" / "calib.yaml").unlink()
    code = main(["merge", str(tmp_path / "a"), "--out", str(tmp_path / "m"), "--partial", "--quiet"])
    assert code == 2 and "calib.yaml does not exist" in capsys.readouterr().err
    assert not (tmp_path / "m").exists()
