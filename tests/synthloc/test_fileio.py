import json

import numpy as np
import pytest

from synthloc import fileio


def test_pfm_round_trip_keeps_orientation_nan_and_colour(tmp_path):
    gray = np.arange(12, dtype=np.float32).reshape(3, 4)
    gray[0, 1] = np.nan
    fileio.write_pfm(tmp_path / "g.pfm", gray)
    back = fileio.read_pfm(tmp_path / "g.pfm")
    assert back.dtype == np.float32 and back.shape == (3, 4)
    assert np.array_equal(back, gray, equal_nan=True)
    assert (tmp_path / "g.pfm").read_bytes().startswith(b"Pf\n4 3\n-1.0\n")
    colour = np.random.default_rng(0).random((2, 5, 3)).astype(np.float32)
    fileio.write_pfm(tmp_path / "c.pfm", colour)
    assert np.array_equal(fileio.read_pfm(tmp_path / "c.pfm"), colour)


def test_pfm_big_endian_and_bad_files(tmp_path):
    data = np.array([[1.0, 2.0], [3.0, 4.0]], dtype=np.float32)
    (tmp_path / "be.pfm").write_bytes(b"Pf\n2 2\n1.0\n" + np.flipud(data).astype(">f4").tobytes())
    assert np.array_equal(fileio.read_pfm(tmp_path / "be.pfm"), data)
    (tmp_path / "bad.pfm").write_bytes(b"P6\n2 2\n255\n")
    with pytest.raises(ValueError, match="not a PFM file"):
        fileio.read_pfm(tmp_path / "bad.pfm")
    (tmp_path / "short.pfm").write_bytes(b"Pf\n2 2\n-1.0\n" + b"\0" * 8)
    with pytest.raises(ValueError, match="truncated"):
        fileio.read_pfm(tmp_path / "short.pfm")
    with pytest.raises(FileNotFoundError, match="missing.pfm"):
        fileio.read_pfm(tmp_path / "missing.pfm")


def test_atomic_write_leaves_old_file_on_failure(tmp_path):
    target = tmp_path / "out.json"
    fileio.write_json_atomic(target, {"a": 1})
    with pytest.raises(RuntimeError):
        with fileio.atomic_path(target) as tmp:
            tmp.write_text("partial")
            raise RuntimeError("crash mid-write")
    assert json.loads(target.read_text()) == {"a": 1}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.json"]
    with pytest.raises(ValueError):
        fileio.write_json_atomic(target, {"a": float("nan")})
    assert json.loads(target.read_text()) == {"a": 1}


def test_read_image_errors_name_the_file(tmp_path):
    with pytest.raises(FileNotFoundError, match="nope.png"):
        fileio.read_image(tmp_path / "nope.png")
    (tmp_path / "corrupt.png").write_bytes(b"\x89PNG garbage")
    with pytest.raises(ValueError, match="corrupt.png cannot be decoded"):
        fileio.read_image(tmp_path / "corrupt.png")
    image = np.zeros((4, 6, 3), np.uint8)
    image[1, 2] = (1, 2, 3)
    fileio.write_image_atomic(tmp_path / "ok.png", image)
    assert np.array_equal(fileio.read_image(tmp_path / "ok.png"), image)


def test_list_images_and_yaml_json_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match="does not exist"):
        fileio.list_images(tmp_path / "none")
    with pytest.raises(ValueError, match="holds no images"):
        fileio.list_images(tmp_path)
    (tmp_path / "b.png").write_bytes(b"")
    (tmp_path / "a.JPG").write_bytes(b"")
    (tmp_path / "c.txt").write_bytes(b"")
    assert [p.name for p in fileio.list_images(tmp_path)] == ["a.JPG", "b.png"]
    (tmp_path / "x.yaml").write_text("a: [1, 2\n")
    with pytest.raises(ValueError, match="x.yaml is not valid YAML"):
        fileio.read_yaml(tmp_path / "x.yaml")
    (tmp_path / "evil.yaml").write_text("!!python/object/apply:os.system ['echo hi']\n")
    with pytest.raises(ValueError, match="not valid YAML"):
        fileio.read_yaml(tmp_path / "evil.yaml")
    (tmp_path / "x.json").write_text("{")
    with pytest.raises(ValueError, match="x.json is not valid JSON"):
        fileio.read_json(tmp_path / "x.json")


def test_atomic_outputs_get_the_usual_permissions(tmp_path):
    import os
    import stat

    umask = os.umask(0)
    os.umask(umask)
    fileio.write_text_atomic(tmp_path / "a.txt", "x")
    assert stat.S_IMODE((tmp_path / "a.txt").stat().st_mode) == 0o666 & ~umask
    with fileio.atomic_dir(tmp_path / "d") as tmp:
        (tmp / "f").write_text("x")
    assert stat.S_IMODE((tmp_path / "d").stat().st_mode) == 0o777 & ~umask
