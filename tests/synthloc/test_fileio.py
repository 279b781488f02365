import json
import os
import re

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


def test_pfm_empty_or_truncated_header_is_an_error_not_a_hang(tmp_path):
    for i, content in enumerate([b"", b"Pf\n3 ", b"Pf\n3 2\n", b"Pf\n3 2\nnan\n" + b"\0" * 24]):
        path = tmp_path / f"bad{i}.pfm"
        path.write_bytes(content)
        with pytest.raises(ValueError, match="not a PFM file"):
            fileio.read_pfm(path)


def test_tiny_images_decode_with_reduced_flags_and_sizes_follow_exif(tmp_path):
    import cv2

    tiny = np.full((2, 3, 3), 7, np.uint8)
    fileio.write_image_atomic(tmp_path / "tiny.png", tiny)
    assert fileio.read_image(tmp_path / "tiny.png", cv2.IMREAD_REDUCED_COLOR_4).shape[:2] in [(2, 3), (1, 1)]
    assert fileio.read_image_size(tmp_path / "tiny.png") == (3, 2)
    # A JPEG whose EXIF says "rotate 90 degrees": its size is the upright one, as read_image gives.
    jpeg = bytearray(fileio.encode_image("x.jpg", np.zeros((20, 40, 3), np.uint8)))
    exif = (b"Exif\0\0" + b"MM\0*\0\0\0\x08" + b"\0\x01" + b"\x01\x12\0\x03\0\0\0\x01\0\x06\0\0"
            + b"\0\0\0\0")
    segment = b"\xff\xe1" + (len(exif) + 2).to_bytes(2, "big") + exif
    (tmp_path / "rot.jpg").write_bytes(bytes(jpeg[:2]) + segment + bytes(jpeg[2:]))
    assert fileio.read_image(tmp_path / "rot.jpg").shape[:2] == (40, 20)
    assert fileio.read_image_size(tmp_path / "rot.jpg") == (20, 40)


def test_hidden_files_are_not_inputs(tmp_path):
    (tmp_path / "._a.png").write_bytes(b"junk")
    (tmp_path / "a.png").write_bytes(b"")
    assert [p.name for p in fileio.list_images(tmp_path)] == ["a.png"]


def test_orientation_note_only_for_images_whose_exif_turns_them(tmp_path):
    fileio.write_image_atomic(tmp_path / "plain.jpg", np.zeros((20, 40, 3), np.uint8))
    assert fileio.orientation_note(tmp_path / "plain.jpg") == ""
    jpeg = bytearray(fileio.encode_image("x.jpg", np.zeros((20, 40, 3), np.uint8)))
    exif = (b"Exif\0\0" + b"MM\0*\0\0\0\x08" + b"\0\x01" + b"\x01\x12\0\x03\0\0\0\x01\0\x06\0\0"
            + b"\0\0\0\0")
    segment = b"\xff\xe1" + (len(exif) + 2).to_bytes(2, "big") + exif
    (tmp_path / "rot.jpg").write_bytes(bytes(jpeg[:2]) + segment + bytes(jpeg[2:]))
    assert fileio.orientation_note(tmp_path / "rot.jpg") == (
        " (its EXIF orientation turns the stored 40x20 pixels upright to 20x40, the size it is read at)")


def test_outputs_apart_from_inputs(tmp_path):
    photos = tmp_path / "proj" / "photos"
    photos.mkdir(parents=True)
    (photos / "a.jpg").write_bytes(b"x")
    data = tmp_path / "data.json"
    data.write_text("{}")
    (tmp_path / "link.json").symlink_to(data)
    os.link(data, tmp_path / "hard.json")
    inputs = [("--data", data), ("--images", photos / "a.jpg"), ("--tree", tmp_path / "tree"), ("--none", None)]
    (tmp_path / "tree").mkdir()
    fileio.check_outputs_apart(inputs, outputs=[("--out", tmp_path / "new.json"), ("--out", photos / "p.json")],
                               output_folders=[("--overlays", photos / "drawn"), ("--x", None)])
    for outputs, folders, words in [
        ([("--out", data)], [], f"--out {data} is the input --data {data}"),
        ([("--out", tmp_path / "proj" / ".." / "data.json")], [], "is the input --data"),
        ([("--out", tmp_path / "link.json")], [], "is the input --data"),
        ([("--out", tmp_path / "hard.json")], [], f"--out {tmp_path / 'hard.json'} is a link to the input --data"),
        ([("--out", tmp_path / "tree" / "x.json")], [], "lies inside the input --tree"),
        ([], [("--out", tmp_path / "proj")], f"--out {tmp_path / 'proj'} holds the input --images {photos / 'a.jpg'}"),
        ([], [("--out", tmp_path / "tree" / "sub")], "lies inside the input --tree"),
        ([], [("--out", tmp_path)], "holds the input --data"),
    ]:
        with pytest.raises(ValueError, match=re.escape(words) + ".*expected outputs apart from the inputs"):
            fileio.check_outputs_apart(inputs, outputs, folders)


def test_outputs_apart_from_each_other_and_of_their_kind(tmp_path):
    """Two outputs on one path, an output file that is a folder, an output folder that is a file:
    refused before anything is written, naming both options (or the option and what it expected)."""
    afile, folder = tmp_path / "plain", tmp_path / "dir"
    afile.write_text("x")
    folder.mkdir()
    out = tmp_path / "d.pfm"
    fileio.check_outputs_apart([], outputs=[("--out", out), ("--confidence", tmp_path / "c.pfm")],
                               output_folders=[("--out", tmp_path / "run"), ("--out", tmp_path / "run")],
                               folders=[("--overlays", folder), ("--depth-maps", folder)])  # a folder may hold both
    for kwargs, error, words in [
        ({"outputs": [("--out", out), ("--confidence", tmp_path / "." / "d.pfm")]}, ValueError,
         f"--confidence {tmp_path / '.' / 'd.pfm'} is also --out {out}: expected each output its own path"),
        ({"outputs": [("--out", out), ("--out", out)]}, ValueError, "would be written twice"),
        ({"outputs": [("--out", out)], "folders": [("--depth-maps", out)]}, ValueError,
         f"--depth-maps {out} is also --out {out}"),
        ({"outputs": [("--json", folder)]}, IsADirectoryError, f"--json {folder} is a folder: expected a file name"),
        ({"folders": [("--overlays", afile)]}, NotADirectoryError, f"--overlays {afile} is a file: expected a folder"),
    ]:
        with pytest.raises(error, match=re.escape(words)):
            fileio.check_outputs_apart([], **kwargs)
    assert afile.read_text() == "x" and not out.exists()


