"""The Python API (docs/stereo.md, "From Python") gives what the command line writes."""

import json

from stereo import io as stereo_io
from stereo.cli import main
from stereo.config import load_stereo_config
from stereo.localizer import Localizer, detections_file_source
from stereo.runs import disparity_maps

FLAGS = ["--max-disparity", "60", "--quiet"]


def test_frames_one_by_one_give_the_cli_results(tmp_path, forest_files):
    files = forest_files()
    out = tmp_path / "cli" / "results.json"
    assert main(["localize", "--calib", str(files["calib"]), "--left", str(files["left"]), "--right",
                 str(files["right"]), "--detections", str(files["preds"]), "--out", str(out), *FLAGS]) == 0
    written = json.loads(out.read_text())

    calibration = stereo_io.read_calibration(files["calib"])
    localizer = Localizer(calibration, load_stereo_config(max_disparity_px=60))
    pairs = stereo_io.stereo_pairs(files["left"], files["right"])
    source = detections_file_source(files["preds"], [left for left, _ in pairs])
    entries = []
    for left_path, right_path in pairs:  # as a video loop or a ROS callback would: arrays in, entries out
        left, right = stereo_io.read_pair(left_path, right_path)
        frame = localizer.localize(left, right, source(left_path, left), file_name=left_path.name)
        assert frame.overlay().shape == left.shape
        entries.append(frame.entry())
    assert entries and entries[0]["detections"]
    assert json.loads(json.dumps(entries)) == written["images"]

    run = localizer.localize_folder(files["left"], files["right"], files["preds"], tmp_path / "api" / "results.json")
    from_folder = json.loads((tmp_path / "api" / "results.json").read_text())
    assert from_folder["images"] == run.images == written["images"]
    assert from_folder["config"] == {k: v for k, v in written["config"].items() if k != "calibration"}


def test_disparity_maps_write_the_cli_bytes(tmp_path, forest_files):
    files = forest_files()
    left, right = files["left"] / "pair.png", files["right"] / "pair.png"
    assert main(["disparity", "--calib", str(files["calib"]), "--left", str(left), "--right", str(right),
                 "--out", str(tmp_path / "cli.pfm"), *FLAGS]) == 0
    path = disparity_maps(stereo_io.read_calibration(files["calib"]), load_stereo_config(max_disparity_px=60),
                          [(left, right)], tmp_path / "api.pfm")
    assert path == tmp_path / "api.pfm" and path.read_bytes() == (tmp_path / "cli.pfm").read_bytes()
