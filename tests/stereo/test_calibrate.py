"""stereo calibrate on rendered chessboard pairs of a known (distorted, rotated) rig."""

import cv2
import numpy as np
import pytest
import yaml

from stereo import synthetic
from stereo.cli import main
from stereo.io import read_calibration

BOARD, SQUARE = (9, 6), 0.03


def poses(n: int, rng):
    centre_board = np.array([(BOARD[0] - 1) / 2 * SQUARE, (BOARD[1] - 1) / 2 * SQUARE, 0.0])
    for _ in range(n):
        rotation, _ = cv2.Rodrigues(np.deg2rad(rng.uniform([-30, -30, -15], [30, 30, 15])))
        centre = np.array([rng.uniform(-0.1, 0.2), rng.uniform(-0.08, 0.08), rng.uniform(0.55, 0.9)])
        yield rotation, centre - rotation @ centre_board


@pytest.fixture(scope="module")
def chessboard_pairs(tmp_path_factory, chessboard):
    rig = synthetic.raw_rig((640, 480), 520.0, 0.1, rotation_deg=(0.5, -1.0, 0.4))
    folder = tmp_path_factory.mktemp("chess")
    for k, pose in enumerate(poses(12, np.random.default_rng(2))):
        for side, camera in (("left", rig.left), ("right", rig.right)):
            cv2.imwrite(str(folder / f"{side}_{k:02d}.png"), chessboard(camera, pose, BOARD, SQUARE))
    cv2.imwrite(str(folder / "left_99.png"), np.full((480, 640), 128, np.uint8))  # no board: reported, skipped
    cv2.imwrite(str(folder / "right_99.png"), np.full((480, 640), 128, np.uint8))
    return rig, folder


def test_calibrate_recovers_the_rig(chessboard_pairs, tmp_path, capsys):
    rig, folder = chessboard_pairs
    out = tmp_path / "calib.yaml"
    assert main(["calibrate", "--left", str(folder / "left_*.png"), "--right", str(folder / "right_*.png"),
                 "--board", "9x6", "--square", str(SQUARE), "--out", str(out), "--quiet"]) == 0
    captured = capsys.readouterr()
    assert "RMS reprojection error" in captured.out
    assert "left_99.png" in captured.err and "not found" in captured.err
    data = yaml.safe_load(out.read_text())
    assert data["pairs_used"] == 12 and data["rms_reprojection_error_px"] < 0.3
    calib, truth = read_calibration(out), rig.calibration
    assert calib.baseline_m == pytest.approx(truth.baseline_m, rel=0.01)
    np.testing.assert_allclose(calib.k1[[0, 1, 0, 1], [0, 1, 2, 2]], truth.k1[[0, 1, 0, 1], [0, 1, 2, 2]], rtol=0.01)
    angle = np.degrees(np.linalg.norm(cv2.Rodrigues(calib.r @ truth.r.T)[0]))
    assert angle < 0.2
    # Distortion coefficients trade off against each other; what matters is where pixels go.
    grid = np.stack(np.meshgrid(np.linspace(160, 480, 9), np.linspace(120, 360, 7)), -1).reshape(-1, 1, 2)
    moved = [cv2.undistortPoints(grid, c.k1, c.d1, P=truth.k1).reshape(-1, 2) for c in (calib, truth)]
    assert np.abs(moved[0] - moved[1]).max() < 0.5  # over the middle of the image, where the boards were


def test_calibrate_input_errors(chessboard_pairs, tmp_path, capsys):
    _, folder = chessboard_pairs
    base = ["calibrate", "--out", str(tmp_path / "c.yaml"), "--square", "0.03", "--quiet"]
    assert main(base + ["--left", str(folder / "left_9*.png"), "--right", str(folder / "right_9*.png"),
                        "--board", "9x6"]) == 2
    assert "only 0 of 1 pairs" in capsys.readouterr().err
    assert main(base + ["--left", str(folder / "nothing_*.png"), "--right", str(folder / "right_*.png"),
                        "--board", "9x6"]) == 2
    assert "matches no file" in capsys.readouterr().err
    assert main(base + ["--left", str(folder / "left_*.png"), "--right", str(folder / "right_*.png"),
                        "--board", "9by6"]) == 2
    assert "--board '9by6'" in capsys.readouterr().err
