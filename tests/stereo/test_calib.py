"""Calibration readers (every format, written here), validation and scaling."""

import json

import cv2
import numpy as np
import pytest
import yaml

from stereo.calib import StereoCalibration
from stereo.io import read_calibration, write_calibration

K1 = np.array([[700.0, 0.0, 315.5], [0.0, 702.0, 241.0], [0.0, 0.0, 1.0]])
K2 = np.array([[705.0, 0.0, 322.0], [0.0, 704.0, 238.5], [0.0, 0.0, 1.0]])
D1 = np.array([-0.1, 0.02, 0.001, -0.0005, 0.0])
D2 = np.array([-0.09, 0.015, -0.001, 0.0004, 0.001])
R = cv2.Rodrigues(np.array([0.01, -0.02, 0.005]))[0]
T = np.array([-0.12, 0.002, -0.001])
SIZE = (640, 480)


def expected() -> StereoCalibration:
    return StereoCalibration(image_size=SIZE, K1=K1, D1=D1, K2=K2, D2=D2, R=R, T=T)


def assert_same(calib: StereoCalibration, rectified: bool = False):
    ref = expected()
    assert calib.image_size == SIZE and calib.rectified is rectified
    for name in ("k1", "k2", "d1", "d2", "r", "t_m"):
        np.testing.assert_allclose(getattr(calib, name), getattr(ref, name), atol=1e-9, err_msg=name)


def test_plain_calib_yaml_round_trip(tmp_path):
    path = tmp_path / "calib.yaml"
    write_calibration(path, expected(), {"rms_reprojection_error_px": 0.2})
    assert yaml.safe_load(path.read_text())["rms_reprojection_error_px"] == 0.2
    assert_same(read_calibration(path))


@pytest.mark.parametrize("suffix", [".yml", ".xml"])
def test_opencv_filestorage(tmp_path, suffix):
    path = tmp_path / f"stereo{suffix}"
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    for name, value in (("M1", K1), ("D1", D1.reshape(1, 5)), ("M2", K2), ("D2", D2.reshape(1, 5)),
                        ("R", R), ("T", T.reshape(3, 1))):
        fs.write(name, value)
    fs.write("image_width", SIZE[0])
    fs.write("image_height", SIZE[1])
    fs.release()
    assert_same(read_calibration(path))


def matlab_flat() -> dict:
    """What a user exports from MATLAB's stereoParameters: transposed, 1-based, millimetres."""
    k1, k2 = K1.copy(), K2.copy()
    k1[:2, 2] += 1
    k2[:2, 2] += 1
    return {"cameraMatrix1": k1.T.tolist(), "distCoeffs1": D1.tolist(), "cameraMatrix2": k2.T.tolist(),
            "distCoeffs2": D2.tolist(), "R": R.T.tolist(), "T": (T * 1000).tolist(),
            "image_size": [SIZE[1], SIZE[0]], "WorldUnits": "millimeters"}


def test_matlab_export_json_converts_transposes_and_one_based_principal_point(tmp_path):
    path = tmp_path / "stereoParams.json"
    path.write_text(json.dumps(matlab_flat()))
    assert_same(read_calibration(path))


def test_matlab_native_stereo_parameters_yaml(tmp_path):
    def camera(k, d):
        k = k.copy()
        k[:2, 2] += 1
        d = d.tolist()
        return {"IntrinsicMatrix": k.T.tolist(), "RadialDistortion": [d[0], d[1], d[4]],
                "TangentialDistortion": [d[2], d[3]], "ImageSize": [SIZE[1], SIZE[0]]}

    data = {"CameraParameters1": camera(K1, D1), "CameraParameters2": camera(K2, D2),
            "RotationOfCamera2": R.T.tolist(), "TranslationOfCamera2": (T * 100).tolist(), "WorldUnits": "cm"}
    path = tmp_path / "stereoParams.yaml"
    path.write_text(yaml.safe_dump(data))
    assert_same(read_calibration(path))


def test_kitti_cam_to_cam(tmp_path):
    p2 = [721.5377, 0, 609.5593, 44.85728, 0, 721.5377, 172.854, 0.2163791, 0, 0, 1, 0.002745884]
    p3 = [721.5377, 0, 609.5593, -339.5242, 0, 721.5377, 172.854, 2.199936, 0, 0, 1, 0.002729905]
    lines = ["calib_time: 09-Jan-2012 13:57:47", "corner_dist: 9.950000e-02",
             "S_02: 1.392000e+03 5.120000e+02", "S_rect_02: 1.242000e+03 3.750000e+02",
             "P_rect_02: " + " ".join(map(str, p2)), "S_rect_03: 1.242000e+03 3.750000e+02",
             "P_rect_03: " + " ".join(map(str, p3))]
    path = tmp_path / "calib_cam_to_cam.txt"
    path.write_text("\n".join(lines) + "\n")
    calib = read_calibration(path)
    assert calib.rectified and calib.image_size == (1242, 375)
    tx = lambda p: (p[3] - p[2] * p[11]) / p[0]  # noqa: E731
    assert calib.baseline_m == pytest.approx(tx(p2) - tx(p3), rel=1e-9)
    assert 0.53 < calib.baseline_m < 0.54


def test_middlebury_calib_txt(tmp_path):
    text = ("cam0=[3997.684 0 1176.728; 0 3997.684 1011.728; 0 0 1]\n"
            "cam1=[3997.684 0 1307.839; 0 3997.684 1011.728; 0 0 1]\n"
            "doffs=131.111\nbaseline=193.001\nwidth=2964\nheight=1988\nndisp=280\nisint=0\n")
    path = tmp_path / "calib.txt"
    path.write_text(text)
    calib = read_calibration(path)
    g = calib.rectified_geometry()
    assert calib.rectified and g.baseline_m == pytest.approx(0.193001)
    assert g.doffs_px == pytest.approx(131.111, abs=1e-3)
    assert g.depth_from_disparity(100.0) == pytest.approx(3997.684 * 0.193001 / 231.111, rel=1e-6)


def write(tmp_path, data, name="calib.yaml"):
    path = tmp_path / name
    path.write_text(yaml.safe_dump(data))
    return path


def plain() -> dict:
    return {"image_size": list(SIZE), "K1": K1.tolist(), "D1": D1.tolist(), "K2": K2.tolist(),
            "D2": D2.tolist(), "R": R.tolist(), "T": T.tolist()}


@pytest.mark.parametrize("change, message", [
    ({"K2": None}, "missing K2 .accepted names: K2, M2, cameraMatrix2"),
    ({"T": [0.0, 0.0, 0.0]}, "baseline 0"),
    ({"T": [-120.0, 0.0, 0.0]}, "implausibly large: T must be in metres"),
    ({"K1": [[-700, 0, 315], [0, 700, 240], [0, 0, 1]]}, "focal lengths"),
    ({"K1": [[700, 0, 315], [0, 700, 240]]}, "K1: shape"),
    ({"D1": [0.1, 0.2, 0.3]}, "4, 5, 8, 12 or 14"),
    ({"image_size": [480, 640], "K1": [[700, 0, 600], [0, 700, 240], [0, 0, 1]]}, "principal point"),
    ({"R": [[1, 0, 0], [0, 1, 0], [0, 0, 2]]}, "not a rotation"),
    ({"image_size": [640]}, "image_size"),
    ({"rectified": "yes"}, "rectified 'yes'"),
])
def test_invalid_calibrations_name_file_and_problem(tmp_path, change, message):
    data = plain()
    data.update({k: v for k, v in change.items() if v is not None})
    for k in [k for k, v in change.items() if v is None]:
        del data[k]
    path = write(tmp_path, data)
    with pytest.raises(ValueError, match=message) as info:
        read_calibration(path)
    assert str(path) in str(info.value)


def test_rectified_flag_is_checked(tmp_path):
    data = {"image_size": list(SIZE), "K1": K1.tolist(), "K2": K1.tolist(), "D1": [0] * 5, "D2": [0] * 5,
            "R": np.eye(3).tolist(), "T": [0.12, 0, 0], "rectified": True}
    with pytest.raises(ValueError, match="swapped"):
        read_calibration(write(tmp_path, data))
    data.update(T=[-0.12, 0, 0], D1=D1.tolist())
    with pytest.raises(ValueError, match="D1 = D2 = 0"):
        read_calibration(write(tmp_path, data))
    data.update(D1=[0] * 5, K2=K2.tolist())
    with pytest.raises(ValueError, match="one focal length"):
        read_calibration(write(tmp_path, data))


def test_reader_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match="does not exist"):
        read_calibration(tmp_path / "missing.yaml")
    with pytest.raises(ValueError, match="unknown extension"):
        read_calibration(write(tmp_path, plain(), "calib.cfg"))
    (tmp_path / "other.txt").write_text("hello\n")
    with pytest.raises(ValueError, match="Middlebury calib.txt"):
        read_calibration(tmp_path / "other.txt")
    (tmp_path / "bad.yaml").write_text("K1: [1, 2\n")
    with pytest.raises(ValueError, match="not valid YAML"):
        read_calibration(tmp_path / "bad.yaml")


def test_uniform_resize_scales_intrinsics_and_other_sizes_are_refused():
    calib = expected()
    half = calib.for_image_size((320, 240))
    np.testing.assert_allclose(half.k1[0, 0], 350.0)
    np.testing.assert_allclose(half.k1[:2, 2], (K1[:2, 2] + 0.5) / 2 - 0.5)  # about pixel centres
    np.testing.assert_allclose(half.t_m, T)
    assert calib.for_image_size(SIZE) is calib
    with pytest.raises(ValueError, match="uniform resize"):
        calib.for_image_size((640, 400))


@pytest.mark.parametrize("typo", [{"rectifed": True}, {"d1": [0.1, 0, 0, 0, 0]}])
def test_unknown_keys_of_a_plain_calib_yaml_are_errors_listing_the_accepted_ones(tmp_path, typo):
    path = write(tmp_path, {**plain(), **typo})
    key = next(iter(typo))
    with pytest.raises(ValueError, match=f"unknown key '{key}': calib.yaml accepts image_size, K1, D1, K2, D2, R, T, "
                                         "rectified") as info:
        read_calibration(path)
    assert str(path) in str(info.value)
    (tmp_path / "calib.json").write_text(json.dumps({**plain(), **typo}))
    with pytest.raises(ValueError, match=f"unknown key '{key}'"):
        read_calibration(tmp_path / "calib.json")


def test_keys_written_alongside_and_foreign_formats_extra_keys_are_accepted(tmp_path):
    extra = {"rms_reprojection_error_px": 0.2, "pairs_used": 12, "board": [9, 6], "square_m": 0.025,
             "rectification": {"note": "synthgen's rectified grid", "alpha": 0.0}}
    assert_same(read_calibration(write(tmp_path, {**plain(), **extra})))
    opencv_names = {"M1": K1.tolist(), "D1": D1.tolist(), "M2": K2.tolist(), "D2": D2.tolist(), "R": R.tolist(),
                    "T": T.tolist(), "image_width": SIZE[0], "image_height": SIZE[1], "rms": 0.3, "E": np.eye(3).tolist()}
    assert_same(read_calibration(write(tmp_path, opencv_names, "stereo.yaml")))
    (tmp_path / "matlab.json").write_text(json.dumps({**matlab_flat(), "MeanReprojectionError": 0.1}))
    assert_same(read_calibration(tmp_path / "matlab.json"))


def test_a_size_mismatch_names_the_image_and_the_calibration(tmp_path):
    calib = read_calibration(write(tmp_path, plain()))
    with pytest.raises(ValueError, match=r"left image a\.png is 434x383 but calibration .*calib\.yaml is for 640x480"):
        calib.for_image_size((434, 383), what="left image a.png")
