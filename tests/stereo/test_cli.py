"""The stereo command line end to end, and every bad input of SPEC (exit 2, one line on stderr)."""

import json
import logging
import shutil
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from stereo import synthetic
from stereo.cli import main
from stereo.io import pair_by_name, read_calibration, read_disparity
from stereo.rectify import rectification, rectify_pair
from synthloc.fileio import read_image, read_pfm, write_pfm


def strict_json(path):
    def refuse(constant):
        raise AssertionError(f"{path} holds {constant}")
    return json.loads(path.read_text(), parse_constant=refuse)


def run(*argv):
    return main([*map(str, argv), "--quiet"])


def error_line(capsys):
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    return err[0]


@pytest.mark.parametrize("command", ["calibrate", "rectify", "disparity", "localize", "ground", "eval-disparity",
                                     "eval-depth", "eval-localization"])
def test_every_command_has_help_with_an_example(command, capsys):
    assert main([command, "--help"]) == 0
    assert f"example:\n  stereo {command}" in capsys.readouterr().out


def test_localize_writes_results_overlay_and_point_clouds(tmp_path, forest_files, forest_trunks):
    files = forest_files()
    out, overlays, clouds = tmp_path / "results.json", tmp_path / "overlays", tmp_path / "clouds"
    assert run("localize", "--calib", files["calib"], "--left", files["left"], "--right", files["right"],
               "--detections", files["preds"], "--out", out, "--overlay", overlays, "--ply", clouds,
               "--ply-objects", "--max-disparity", 60) == 0
    results = strict_json(out)
    (image,) = results["images"]
    assert (image["file_name"], image["width"], image["height"]) == ("pair.png", 480, 360)
    assert len(image["detections"]) == len(forest_trunks)
    keys = ["category_id", "category", "score", "bbox", "segmentation", "location_3d", "base_3d", "distance_m",
            "diameter_m", "depth_std_m", "valid_fraction", "status", "depth_source", "diameter_status",
            "stereo_status", "depth_mono_m", "depth_ground_m", "ground_status"]
    for det, (trunk, _) in zip(image["detections"], forest_trunks):
        assert list(det) == keys and det["status"] == det["diameter_status"] == "ok" and det["category"] == "trunk"
        assert (det["depth_source"], det["stereo_status"], det["depth_mono_m"], det["depth_ground_m"]) == \
            ("stereo", "ok", None, None)
        assert det["location_3d"][2] == pytest.approx(trunk.depth_m, rel=0.01)
    assert results["config"]["preset"] == "accurate" and results["config"]["max_disparity_px"] == 60
    assert cv2.imread(str(overlays / "pair.png")).shape == (360, 480, 3)
    ply = clouds / "pair.ply"
    header = ply.read_bytes()[:400].split(b"end_header\n")[0].decode()
    assert "format binary_little_endian 1.0" in header
    n_points = int(header.split("element vertex ")[1].split()[0])
    assert n_points > 0.9 * 480 * 360 and ply.stat().st_size > n_points * 15
    assert len(list((clouds / "pair_objects").glob("object*.ply"))) == len(forest_trunks)

    loc_json = tmp_path / "loc.json"
    assert run("eval-localization", "--results", out, "--gt", files["gt"], "--json", loc_json) == 0
    figures = strict_json(loc_json)
    assert figures["matched"] == len(forest_trunks) and figures["missed"] == 0
    assert figures["median_rel_depth_error"] < 0.01
    assert set(figures) >= {"matched", "missed", "median_abs_depth_error_m", "mean_abs_depth_error_m",
                            "median_rel_depth_error", "rmse_location_3d_m", "rmse_base_3d_m", "by_distance"}


def test_box_only_detections_and_the_fast_preset(tmp_path, forest_files):
    files = forest_files(box_only=True)
    preds = json.loads(files["preds"].read_text())
    files["preds"].write_text(json.dumps([{k: v for k, v in p.items() if k != "category"} for p in preds]))
    out = tmp_path / "results.json"
    assert run("localize", "--calib", files["calib"], "--left", files["left"] / "pair.png", "--right",
               files["right"] / "pair.png", "--detections", files["preds"], "--out", out, "--preset", "fast",
               "--categories", files["gt"]) == 0
    dets = strict_json(out)["images"][0]["detections"]
    assert all(d["segmentation"] is None and d["status"] == "ok" and d["category"] == "trunk" for d in dets)


def test_disparity_files_folders_and_colormap(tmp_path, forest_files):
    files = forest_files()
    assert run("disparity", "--calib", files["calib"], "--left", files["left"] / "pair.png", "--right",
               files["right"] / "pair.png", "--out", tmp_path / "d.pfm", "--colormap", tmp_path / "d.png",
               "--preset", "fast", "--min-depth", 1.5, "--confidence", tmp_path / "c.pfm") == 0
    d = read_pfm(tmp_path / "d.pfm")
    assert d.shape == (360, 480) and np.isfinite(d).all()  # completed: 100 % density
    confidence = read_pfm(tmp_path / "c.pfm")
    assert confidence.shape == d.shape and 0 <= confidence.min() and confidence.max() == 1.0
    colour = cv2.imread(str(tmp_path / "d.png"))
    assert colour.shape[0] == 360 and colour.shape[1] > 480  # the legend
    assert run("disparity", "--calib", files["calib"], "--left", files["left"], "--right", files["right"],
               "--out", tmp_path / "maps", "--colormap", tmp_path / "colour") == 0
    assert (tmp_path / "maps" / "pair.pfm").is_file() and (tmp_path / "colour" / "pair.png").is_file()
    assert yaml.safe_load((tmp_path / "maps" / "config.yaml").read_text())["preset"] == "accurate"


@pytest.mark.parametrize("suffix", [".png", ".jpg"])
def test_rectify_command_writes_a_rectified_dataset_as_lossless_png(tmp_path, suffix):
    rig = synthetic.raw_rig((320, 240), 300.0, 0.1)
    wall = synthetic.Plane((0, 0, 2.0), (0, 0, -1), (1, 0, 0), texel_m=0.01, texture_seed=5)
    left, right = synthetic.render_pair(synthetic.Scene((wall,)), rig)
    for side, view in (("l", left), ("r", right)):
        (tmp_path / side).mkdir()
        cv2.imwrite(str(tmp_path / side / f"a{suffix}"), view.image)
    (tmp_path / "calib.yaml").write_text(yaml.safe_dump(rig.calibration.to_dict()))
    assert run("rectify", "--calib", tmp_path / "calib.yaml", "--left", tmp_path / "l", "--right", tmp_path / "r",
               "--out", tmp_path / "rect") == 0
    rectified = read_calibration(tmp_path / "rect" / "calib.yaml")
    assert rectified.rectified and rectified.baseline_m == pytest.approx(0.1)
    assert sorted(p.name for p in (tmp_path / "rect" / "left").iterdir()) == ["a.png"]
    rect = rectification(read_calibration(tmp_path / "calib.yaml"))
    expected = rectify_pair(rect, read_image(tmp_path / "l" / f"a{suffix}"), read_image(tmp_path / "r" / f"a{suffix}"))
    for side, image in zip(("left", "right"), expected):  # a JPEG input is not compressed a second time
        np.testing.assert_array_equal(read_image(tmp_path / "rect" / side / "a.png"), image)


def test_eval_disparity_json_and_depth(tmp_path, forest, capsys):
    rig, _, left, _ = forest
    gt = rig.calibration.rectified_geometry().disparity_from_depth(left.depth_m).astype(np.float32)
    np.save(tmp_path / "gt.npy", gt)
    pred = gt + 0.5
    pred[:, :10] = np.nan
    write_pfm(tmp_path / "pred.pfm", pred)
    (tmp_path / "calib.yaml").write_text(yaml.safe_dump(rig.calibration.to_dict()))
    assert run("eval-disparity", "--pred", tmp_path / "pred.pfm", "--gt", tmp_path / "gt.npy", "--calib",
               tmp_path / "calib.yaml", "--json", tmp_path / "f.json") == 0
    assert "density" in capsys.readouterr().out
    figures = strict_json(tmp_path / "f.json")
    assert set(figures["all"]) == set(figures["estimated"]) == {"epe", "rmse", "bad1", "bad2", "bad3", "bad4", "d1"}
    assert figures["density"] == pytest.approx(1 - 10 / 480)
    assert figures["estimated"]["epe"] == pytest.approx(0.5, abs=1e-5) and figures["estimated"]["bad1"] == 0
    assert figures["all"]["bad1"] == pytest.approx(10 / 480)
    d = gt[:, 10:].astype(np.float64)
    assert figures["depth"]["abs_rel"] == pytest.approx(np.mean(0.5 / (d + 0.5)), rel=1e-4)  # |Z' - Z| / Z


def test_disparity_png_readers(tmp_path):
    png = np.array([[0, 64, 128]], np.uint16)
    cv2.imwrite(str(tmp_path / "kitti.png"), png)
    np.testing.assert_allclose(read_disparity(tmp_path / "kitti.png", 256), [[np.nan, 0.25, 0.5]])
    with pytest.raises(ValueError, match="needs a scale"):
        read_disparity(tmp_path / "kitti.png")
    cv2.imwrite(str(tmp_path / "colour.png"), np.dstack([np.zeros((2, 2)), np.ones((2, 2)), np.zeros((2, 2))]))
    with pytest.raises(ValueError, match="colour image"):
        read_disparity(tmp_path / "colour.png", 4)


# ---------------------------------------------------------------------------------- bad input
def localize_args(files, **change):
    args = {"--calib": files["calib"], "--left": files["left"], "--right": files["right"],
            "--detections": files["preds"], "--out": files["left"].parent / "results.json"}
    args.update(change)
    return ["localize", *[str(v) for kv in args.items() for v in kv]]


def expect_error(capsys, argv, *fragments):
    assert main([*map(str, argv), "--quiet"]) == 2
    line = error_line(capsys)
    assert line.startswith("stereo: error: ")
    for fragment in fragments:
        assert fragment in line, line
    return line


def test_pair_of_different_sizes(forest_files, capsys):
    files = forest_files()
    right = files["right"] / "pair.png"
    cv2.imwrite(str(right), cv2.resize(cv2.imread(str(right)), (240, 180)))
    expect_error(capsys, localize_args(files), "is 480x360 but right image", "is 240x180")


def test_images_that_do_not_match_the_calibration(forest_files, capsys):
    files = forest_files()
    for side in ("left", "right"):
        path = files[side] / "pair.png"
        cv2.imwrite(str(path), cv2.imread(str(path))[:300])
    expect_error(capsys, localize_args(files), "480x360", "uniform resize")


def test_missing_calibration_key_and_non_positive_baseline(forest_files, capsys):
    files = forest_files()
    data = yaml.safe_load(files["calib"].read_text())
    del data["K2"]
    files["calib"].write_text(yaml.safe_dump(data))
    expect_error(capsys, localize_args(files), str(files["calib"]), "missing K2")
    data["K2"], data["T"] = data["K1"], [0.0, 0.0, 0.0]
    files["calib"].write_text(yaml.safe_dump(data))
    expect_error(capsys, localize_args(files), "baseline 0")


def test_detections_of_unknown_files_or_another_size(forest_files, capsys):
    files = forest_files()
    preds = json.loads(files["preds"].read_text())
    preds[0]["file_name"] = "other.png"
    files["preds"].write_text(json.dumps(preds))
    expect_error(capsys, localize_args(files), "entry 0", "'other.png' is not one of the left images (pair.png)")
    preds[0]["file_name"] = "pair.png"
    preds[0]["segmentation"]["size"] = [720, 960]
    files["preds"].write_text(json.dumps(preds))
    expect_error(capsys, localize_args(files), "entry 0 (pair.png)", "RLE size [720, 960]", "480x360")
    preds[0].pop("segmentation")
    preds[0]["bbox"] = [900, 10, 20, 20]
    files["preds"].write_text(json.dumps(preds))
    expect_error(capsys, localize_args(files), "lies outside the 480x360 image")
    files["preds"].write_text(json.dumps({"not": "a list"}))
    expect_error(capsys, localize_args(files), "expected a JSON list")


def test_empty_masks_keep_their_entry_with_nulls(forest_files, tmp_path):
    files = forest_files()
    preds = json.loads(files["preds"].read_text())
    preds.append({"file_name": "pair.png", "category_id": 1, "bbox": [10, 10, 0, 0], "score": 0.3,
                  "segmentation": {"size": [360, 480], "counts": "PhX5"}})  # an all-zero RLE
    files["preds"].write_text(json.dumps(preds))
    out = tmp_path / "r.json"
    assert main(localize_args(files, **{"--out": out}) + ["--quiet"]) == 0
    last = strict_json(out)["images"][0]["detections"][-1]
    assert last["status"] == "empty_mask" and last["location_3d"] is None and last["valid_fraction"] == 0


def test_unreadable_images_and_folders_that_do_not_pair(forest_files, capsys):
    files = forest_files()
    (files["left"] / "pair.png").write_bytes(b"not a png")
    expect_error(capsys, localize_args(files), "pair.png cannot be decoded")
    shutil.copy(files["right"] / "pair.png", files["right"] / "extra.png")
    expect_error(capsys, localize_args(files), "holds 1 images but --right", "holds 2")


def test_checkpoint_input_errors(forest_files, tmp_path, capsys):
    files = forest_files()
    argv = localize_args(files)
    i = argv.index("--detections")
    argv[i:i + 2] = ["--checkpoint", str(tmp_path / "model.pt")]
    expect_error(capsys, argv, "model.pt")
    expect_error(capsys, [*argv, "--categories", files["gt"]], "--categories", "only with --detections")
    expect_error(capsys, [*argv, "--score-threshold", "1.5"], "--score-threshold 1.5", "0..1")
    assert not (files["left"].parent / "results.json").exists()


def test_eval_input_errors(forest_files, tmp_path, capsys):
    files = forest_files()
    cv2.imwrite(str(tmp_path / "gt.png"), np.full((4, 4), 40, np.uint8))
    write_pfm(tmp_path / "p.pfm", np.ones((4, 4), np.float32))
    expect_error(capsys, ["eval-disparity", "--pred", tmp_path / "p.pfm", "--gt", tmp_path / "gt.png"], "--gt-scale")
    write_pfm(tmp_path / "q.pfm", np.ones((5, 4), np.float32))
    expect_error(capsys, ["eval-disparity", "--pred", tmp_path / "q.pfm", "--gt", tmp_path / "p.pfm"], "one size")
    results = tmp_path / "r.json"
    results.write_text(json.dumps({"images": [{"file_name": "zzz.png", "width": 4, "height": 4, "detections": []}]}))
    expect_error(capsys, ["eval-localization", "--results", results, "--gt", files["gt"]], "'zzz.png' is not in")
    gt = json.loads(files["gt"].read_text())
    del gt["annotations"][0]["depth_m"]
    files["gt"].write_text(json.dumps(gt))
    expect_error(capsys, ["eval-localization", "--results", results, "--gt", files["gt"]], "synthgen --stereo")


def test_nan_or_huge_polygon_coordinates_in_detections(forest_files, tmp_path, capsys):
    files = forest_files()
    preds = json.loads(files["preds"].read_text())
    preds[1]["segmentation"] = [[100, 100, float("nan"), 100, 120, 150]]  # json writes NaN, json reads it back
    files["preds"].write_text(json.dumps(preds))
    expect_error(capsys, localize_args(files), f"detections file {files['preds']}, entry 1 (pair.png)",
                 "polygon 0 holds a non-numeric or non-finite coordinate")
    preds[1]["segmentation"] = [[100, 100, 1e12, 100, 120, 150]]  # clipped to the image, not a crash
    files["preds"].write_text(json.dumps(preds))
    assert main(localize_args(files, **{"--out": tmp_path / "r.json"}) + ["--quiet"]) == 0
    results = strict_json(tmp_path / "r.json")
    results["images"][0]["detections"][0]["segmentation"] = [[1, 1, float("nan"), 1, 5, 5]]
    (tmp_path / "r.json").write_text(json.dumps(results))
    expect_error(capsys, ["eval-localization", "--results", tmp_path / "r.json", "--gt", files["gt"]],
                 f"results file {tmp_path / 'r.json'}: image 'pair.png', detection 0: polygon 0 holds a non-numeric")


def folder_of_pairs(files, names=("a", "b", "c")):
    """The forest pair copied under several names (pair.png removed); returns the left and right folders."""
    for side in ("left", "right"):
        for name in names:
            shutil.copy(files[side] / "pair.png", files[side] / f"{name}.png")
        (files[side] / "pair.png").unlink()
    return files["left"], files["right"]


def test_a_bad_pair_in_a_folder_fails_before_anything_is_written(forest_files, tmp_path, capsys):
    files = forest_files()
    left, right = folder_of_pairs(files)
    for side in (left, right):  # the last pair has another size than the calibration
        cv2.imwrite(str(side / "c.png"), cv2.imread(str(side / "c.png"))[:300])
    pair = ["--calib", files["calib"], "--left", left, "--right", right]
    mismatch = f"left image {left / 'c.png'} is 480x300 but calibration {files['calib']} is for 480x360"
    expect_error(capsys, ["disparity", *pair, "--out", tmp_path / "maps", "--colormap", tmp_path / "colour"], mismatch)
    expect_error(capsys, ["rectify", *pair, "--out", tmp_path / "rect"], mismatch)
    preds = json.loads(files["preds"].read_text())
    files["preds"].write_text(json.dumps([{**p, "file_name": name} for p in preds for name in ("a.png", "b.png")]))
    localize = ["localize", *pair, "--detections", files["preds"], "--out", tmp_path / "r.json",
                "--overlay", tmp_path / "overlays", "--ply", tmp_path / "clouds"]
    expect_error(capsys, localize, mismatch)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["scene"]  # nothing written, no folder made
    # Every detection is checked against its image first too: a bad one on the last image.
    for side in (left, right):
        shutil.copy(side / "a.png", side / "c.png")
    bad = {**preds[0], "file_name": "c.png", "segmentation": {"size": [720, 960], "counts": "PPb4"}}
    files["preds"].write_text(json.dumps([{**p, "file_name": "a.png"} for p in preds] + [bad]))
    expect_error(capsys, localize, f"entry {len(preds)} (c.png)", "RLE size [720, 960]")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["scene"]


def test_folder_outputs_are_folders(forest_files, tmp_path, capsys):
    files = forest_files()
    pair = ["--calib", files["calib"], "--left", files["left"], "--right", files["right"]]
    for option, name in (("--out", "do3.pfm"), ("--colormap", "cm.png")):
        argv = ["disparity", *pair, "--out", tmp_path / "maps", "--preset", "fast", option, tmp_path / name]
        expect_error(capsys, argv, f"{option} {tmp_path / name}: with folders of pairs {option} is a folder",
                     f"give a folder such as {tmp_path / Path(name).stem}")
        assert not (tmp_path / name).exists()
    expect_error(capsys, localize_args(files, **{"--overlay": tmp_path / "o.png"}), "--overlay", "is a folder")
    expect_error(capsys, ["disparity", *pair, "--out", tmp_path / "maps", "--colormap", files["left"]],
                 f"--colormap {files['left'] / 'pair.png'} is the input --left {files['left'] / 'pair.png'}")
    assert not (tmp_path / "maps").exists()
    # A single pair may name its files; a folder name (no suffix) works for it too.
    single = ["--calib", files["calib"], "--left", files["left"] / "pair.png", "--right", files["right"] / "pair.png"]
    assert run("disparity", *single, "--out", tmp_path / "one", "--preset", "fast") == 0
    assert (tmp_path / "one" / "pair.pfm").is_file()


def test_object_clouds_cannot_collide_with_another_images_cloud(forest_files, tmp_path):
    """Issue 20 item 14: image a_object1's scene cloud and object 1 of image a are two files."""
    files = forest_files()
    folder_of_pairs(files, ("a", "a_object1"))
    preds = json.loads(files["preds"].read_text())
    files["preds"].write_text(json.dumps([{**p, "file_name": n} for p in preds for n in ("a.png", "a_object1.png")]))
    clouds = tmp_path / "clouds"
    assert run(*localize_args(files, **{"--ply": clouds, "--preset": "fast", "--max-disparity": 60}),
               "--ply-objects") == 0
    scene = [clouds / "a.ply", clouds / "a_object1.ply"]
    objects = [clouds / "a_objects" / "object1.ply", clouds / "a_object1_objects" / "object1.ply"]
    assert all(p.is_file() for p in scene + objects)
    assert scene[1].read_bytes() == scene[0].read_bytes() != objects[0].read_bytes()  # one pair, copied


def test_output_folders_are_refused_unless_overwrite(forest_files, tmp_path, capsys):
    """Issue 20 item 7: folder outputs are never replaced silently; --overwrite replaces what the
    command wrote and refuses files it did not write."""
    files = forest_files()
    disparity = ["disparity", "--calib", files["calib"], "--left", files["left"], "--right", files["right"],
                 "--out", tmp_path / "maps", "--preset", "fast", "--max-disparity", 60]
    assert run(*disparity) == 0
    before = (tmp_path / "maps" / "pair.pfm").read_bytes()
    expect_error(capsys, disparity, f"--out {tmp_path / 'maps'} already holds files: pass --overwrite")
    assert run(*disparity, "--overwrite") == 0 and (tmp_path / "maps" / "pair.pfm").read_bytes() == before
    (tmp_path / "maps" / "mine.pfm").write_bytes(b"the user's own map")
    expect_error(capsys, [*disparity, "--overwrite"], "holds mine.pfm, which no earlier stereo disparity run wrote")
    assert (tmp_path / "maps" / "mine.pfm").read_bytes() == b"the user's own map"
    labels = ["depth-labels", "--calib", files["calib"], "--disparity", tmp_path / "maps", "--out", tmp_path / "depth"]
    (tmp_path / "maps" / "mine.pfm").unlink()
    assert run(*labels) == 0
    expect_error(capsys, labels, f"--out {tmp_path / 'depth'} already holds files: pass --overwrite")
    assert run(*labels, "--overwrite") == 0
    # Another command's folder is no output of this one: refused, never emptied.
    expect_error(capsys, [*disparity[:-4], "--out", tmp_path / "depth", "--overwrite"],
                 "but is no stereo disparity output")


def test_two_left_images_of_one_stem_are_refused(forest_files, tmp_path, capsys):
    """Issue 20 item 8 (stereo side): a.png and a.jpg would both give a.pfm: refused up front, as pairing
    by name already refuses them."""
    files = forest_files()
    for side in ("left", "right"):
        cv2.imwrite(str(files[side] / "pair.jpg"), cv2.imread(str(files[side] / "pair.png")))
    expect_error(capsys, ["disparity", "--calib", files["calib"], "--left", files["left"], "--right", files["right"],
                          "--out", tmp_path / "maps"],
                 f"--left {files['left']} holds pair.jpg and pair.png: expected one image per name")
    assert not (tmp_path / "maps").exists()


def test_folders_are_paired_by_name(forest_files, tmp_path, capsys):
    files = forest_files()
    left, right = folder_of_pairs(files, ("a", "b"))
    (right / "a.png").rename(right / "c.png")  # left {a, b}, right {b, c}
    args = localize_args(files)
    expect_error(capsys, args, f"--left {left}: a.png has no right image of the same name in --right {right}")
    expect_error(capsys, localize_args(files, **{"--right": left}), "are the same folder")
    shutil.copy(right / "c.png", right / "d.png")
    expect_error(capsys, args, f"--left {left} holds 2 images but --right {right} holds 3")


def test_pairing_by_sorted_order_needs_names_that_differ_systematically(tmp_path, caplog):
    def paths(*names):
        return [tmp_path / n for n in names]

    assert pair_by_name(paths("b.png", "a.png"), paths("a.jpg", "b.jpg")) == list(zip(paths("a.png", "b.png"),
                                                                                       paths("a.jpg", "b.jpg")))
    pairs = pair_by_name(paths("left_002.png", "left_001.png"), paths("right_001.png", "right_002.png"))
    assert [(a.name, b.name) for a, b in pairs] == [("left_001.png", "right_001.png"), ("left_002.png", "right_002.png")]
    assert len(pair_by_name(paths("x/im0.png"), paths("y/im1.png"))) == 1
    # The logged difference is whole words: left/right, not lef/righ with the common "t" cut off.
    with caplog.at_level(logging.INFO, logger="stereo.io"):
        pair_by_name(paths("left_0.png", "left_1.png"), paths("right_0.png", "right_1.png"))
    assert "names differ in 'left' / 'right'" in caplog.text
    with pytest.raises(ValueError, match="do not differ systematically .a.png / c.png"):
        pair_by_name(paths("a.png", "b.png"), paths("c.png", "e.png"))
    with pytest.raises(ValueError, match="--left holds left_001.jpg and left_001.png: expected one image per name"):
        pair_by_name(paths("left_001.png", "left_001.jpg"), paths("r1.png", "r2.png"))


def test_category_names_never_null(forest_files, tmp_path, capsys):
    files = forest_files()
    preds = json.loads(files["preds"].read_text())
    files["preds"].write_text(json.dumps([{k: v for k, v in p.items() if k != "category"} for p in preds]))
    out = tmp_path / "r.json"
    assert main(localize_args(files, **{"--out": out}) + ["--quiet"]) == 0
    assert {d["category"] for d in strict_json(out)["images"][0]["detections"]} == {"1"}  # the id, as a name
    (tmp_path / "cats.json").write_text(json.dumps({"categories": [{"id": 2, "name": "post"}]}))
    expect_error(capsys, localize_args(files, **{"--categories": tmp_path / "cats.json"}),
                 "entry 0: category_id 1 is not in --categories", "(2 post)")


def test_ground_then_localize_by_ground_plane_and_mono_fallback(tmp_path, forest_files, forest_trunks, capsys):
    files = forest_files()
    ground = tmp_path / "ground.yaml"
    assert run("ground", "--calib", files["calib"], "--left", files["left"], "--right", files["right"],
               "--out", ground, "--max-disparity", 60) == 0
    plane = yaml.safe_load(ground.read_text())
    assert plane["height_m"] == pytest.approx(1.6, abs=0.02) and abs(plane["pitch_deg"]) < 0.5  # the scene's ground
    # The right view fogged over: stereo finds nothing; the ground plane places every trunk whose base is seen,
    # and the detections' own depth_mono_m the others.
    cv2.imwrite(str(files["right"] / "pair.png"), np.full((360, 480, 3), 128, np.uint8))
    preds = json.loads(files["preds"].read_text())
    for pred, (trunk, _) in zip(preds, forest_trunks):
        pred["depth_mono_m"] = round(trunk.depth_m * 1.05, 4)
    files["preds"].write_text(json.dumps(preds))
    out = tmp_path / "auto.json"
    assert run(*localize_args(files, **{"--out": out}), "--depth", "auto", "--ground", ground,
               "--max-disparity", 60) == 0
    dets = strict_json(out)["images"][0]["detections"]
    assert {d["stereo_status"] for d in dets} <= {"no_valid_depth", "too_few_pixels"}
    for det, (trunk, _) in zip(dets, forest_trunks):
        assert det["status"] == "ok" and det["depth_source"] in ("ground", "mono")
        expected = trunk.depth_m if det["depth_source"] == "ground" else trunk.depth_m * 1.05
        assert det["location_3d"][2] == pytest.approx(expected, rel=0.03)
        assert det["depth_mono_m"] == pytest.approx(trunk.depth_m * 1.05, rel=1e-3)
    assert "ground" in {d["depth_source"] for d in dets}
    assert strict_json(out)["config"]["localize"]["depth"] == "auto"
    capsys.readouterr()
    assert run("eval-localization", "--results", out, "--gt", files["gt"], "--json", tmp_path / "e.json") == 0
    printed = capsys.readouterr().out
    assert "source ground" in printed and "depth_mono_m" in printed and "stereo failed on" in printed
    figures = strict_json(tmp_path / "e.json")
    assert figures["fallback"]["recovered_fraction"] == 1.0
    assert figures["by_estimate"]["depth_mono_m"]["median_rel_depth_error"] == pytest.approx(0.05, abs=1e-3)

    assert main([*localize_args(files), "--depth", "sideways", "--quiet"]) == 2
    assert "--depth: invalid choice" in error_line(capsys)
    (tmp_path / "bad.yaml").write_text("normal: [0, -1, 0]\nheight_m: 1.6\n")
    expect_error(capsys, [*localize_args(files), "--depth", "ground", "--ground", tmp_path / "bad.yaml"],
                 "ground file", "bad.yaml", "points up")
    for pred in preds:
        del pred["depth_mono_m"]
    files["preds"].write_text(json.dumps(preds))
    expect_error(capsys, [*localize_args(files), "--depth", "mono"], "--depth mono", "no depth_mono_m", "--depth-head")
    preds[0]["depth_mono_m"] = -3
    files["preds"].write_text(json.dumps(preds))
    expect_error(capsys, localize_args(files), "entry 0: depth_mono_m -3")
    expect_error(capsys, ["ground", "--calib", files["calib"], "--left", files["left"], "--right", files["right"],
                          "--out", ground, "--max-disparity", 60], "no level ground plane")


def test_eval_depth_of_maps_and_folders(tmp_path, forest, capsys):
    rig, _, left, _ = forest
    geometry = rig.calibration.rectified_geometry()
    (tmp_path / "calib.yaml").write_text(yaml.safe_dump(rig.calibration.to_dict()))
    (tmp_path / "gt").mkdir()
    (tmp_path / "pred").mkdir()
    depth = left.depth_m.astype(np.float32)
    for name, factor in (("a", 1.1), ("b", 1.0)):
        write_pfm(tmp_path / "gt" / f"{name}.pfm", geometry.disparity_from_depth(depth).astype(np.float32))
        write_pfm(tmp_path / "pred" / f"{name}.pfm", depth * np.float32(factor))
    assert run("eval-depth", "--pred", tmp_path / "pred", "--gt-disparity", tmp_path / "gt", "--calib",
               tmp_path / "calib.yaml", "--max-depth", 1000, "--json", tmp_path / "d.json") == 0
    assert "abs_rel" in capsys.readouterr().out
    figures = strict_json(tmp_path / "d.json")
    assert figures["images"] == 2 and figures["abs_rel"] == pytest.approx(0.05, rel=1e-4)  # mean of 0.1 and 0
    assert figures["per_image"]["a"]["delta1"] == 1.0 and figures["per_image"]["b"]["rmse_m"] < 1e-4
    assert figures["coverage"] == 1.0
    np.save(tmp_path / "depth.npy", depth)
    assert run("eval-depth", "--pred", tmp_path / "pred" / "a.pfm", "--gt", tmp_path / "depth.npy",
               "--max-depth", 20, "--json", tmp_path / "one.json") == 0
    one = strict_json(tmp_path / "one.json")
    assert one["abs_rel"] == pytest.approx(0.1, rel=1e-4) and one["pixels"] == int(np.sum(depth <= 20))

    expect_error(capsys, ["eval-depth", "--pred", tmp_path / "pred", "--gt-disparity", tmp_path / "gt"], "needs --calib")
    write_pfm(tmp_path / "pred" / "c.pfm", depth)
    expect_error(capsys, ["eval-depth", "--pred", tmp_path / "pred", "--gt-disparity", tmp_path / "gt", "--calib",
                          tmp_path / "calib.yaml"], "c.pfm has no ground truth")
    expect_error(capsys, ["eval-depth", "--pred", tmp_path / "pred" / "a.pfm", "--gt", tmp_path / "depth.npy",
                          "--min-depth", 5, "--max-depth", 2], "--min-depth 5")
    expect_error(capsys, ["eval-depth", "--pred", tmp_path / "nothing", "--gt", tmp_path / "depth.npy"],
                 "--pred", "nothing does not exist")


def test_eval_depth_counts_ground_truth_without_a_prediction(tmp_path, forest, capsys):
    """Issue 20 (9): 2 of 4 maps predicted gave coverage 100 %; the missing ones now count (and are named)."""
    _, _, left, _ = forest
    depth = left.depth_m.astype(np.float32)
    (tmp_path / "gt").mkdir()
    (tmp_path / "pred").mkdir()
    for name in "abcd":
        write_pfm(tmp_path / "gt" / f"{name}.pfm", depth)
    for name in "ab":
        write_pfm(tmp_path / "pred" / f"{name}.pfm", depth)
    assert run("eval-depth", "--pred", tmp_path / "pred", "--gt", tmp_path / "gt", "--max-depth", 1000, "--json",
               tmp_path / "d.json") == 0
    captured = capsys.readouterr()
    assert "2 of the 4 ground-truth maps have no prediction (c.pfm, d.pfm)" in captured.out
    assert "2 of the 4 ground-truth maps have no prediction" in captured.err  # a warning too
    figures = strict_json(tmp_path / "d.json")
    assert figures["images"] == 4 and figures["coverage"] == pytest.approx(0.5)
    assert figures["missing_predictions"] == ["c.pfm", "d.pfm"] and figures["per_image"]["c"]["pixels"] == 0
    assert figures["abs_rel"] == pytest.approx(0.0, abs=1e-6)  # the error figures: over the predicted maps
    np.save(tmp_path / "pred" / "a.npy", depth)
    expect_error(capsys, ["eval-depth", "--pred", tmp_path / "pred", "--gt", tmp_path / "gt"],
                 "a.npy and", "a.pfm have one name: maps are paired by file stem")


def test_depth_labels_from_ground_truth_disparity_and_from_stereo_pairs(tmp_path, forest_files, forest, capsys):
    rig, _, left, _ = forest
    files = forest_files()
    geometry = rig.calibration.rectified_geometry()
    (tmp_path / "disparity").mkdir()
    write_pfm(tmp_path / "disparity" / "pair.pfm", geometry.disparity_from_depth(left.depth_m).astype(np.float32))
    assert run("depth-labels", "--calib", files["calib"], "--disparity", tmp_path / "disparity", "--out",
               tmp_path / "gt_depth") == 0
    exact = read_pfm(tmp_path / "gt_depth" / "pair.pfm")
    near = left.depth_m <= 80
    np.testing.assert_allclose(exact[near], left.depth_m[near], rtol=1e-5)
    assert np.all(np.isnan(exact[~near]))  # beyond --max-depth: unknown

    assert run("depth-labels", "--calib", files["calib"], "--left", files["left"], "--right", files["right"],
               "--out", tmp_path / "pseudo", "--max-disparity", 60) == 0
    pseudo = read_pfm(tmp_path / "pseudo" / "pair.pfm")
    labelled = np.isfinite(pseudo)
    assert 0.3 < labelled.mean() < 1.0  # sparse: confident matches only
    assert np.all(pseudo[labelled] <= geometry.fb / 2.0 + 1e-3)  # --min-disparity 2 px: nothing beyond 30 m
    error = np.abs(pseudo[labelled] - left.depth_m[labelled]) / left.depth_m[labelled]
    assert np.median(error) < 0.015 and np.mean(error > 0.1) < 0.03  # stereo: errors grow as Z^2
    assert not (tmp_path / "pseudo" / "images").exists()  # a rectified pair: labels on its own grid

    expect_error(capsys, ["depth-labels", "--calib", files["calib"], "--left", files["left"], "--out", tmp_path / "x"],
                 "--left and --right go together")
    expect_error(capsys, ["depth-labels", "--calib", files["calib"], "--disparity", tmp_path / "disparity", "--out",
                          tmp_path / "x", "--min-confidence", 2], "--min-confidence 2")
