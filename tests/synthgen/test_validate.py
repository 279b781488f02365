"""synthgen validate: COCO convention checks, one problem line per record, exit 2 when invalid."""

import json
import re
import shutil

import cv2
import numpy as np
import pytest
from pycocotools.coco import COCO

from synthgen.cli import main
from synthgen.validate import check_dataset, validate_file
from synthloc import fileio
from synthloc.masks import rle_run_lengths
from synthloc.masks import encode_rle


def _load(path):
    return json.loads(path.read_text())


def test_valid_dataset_passes_and_loads_in_pycocotools(tiny_coco, capsys):
    dataset, problems = validate_file(tiny_coco)
    assert problems == []
    assert main(["validate", str(tiny_coco)]) == 0
    out = capsys.readouterr().out
    assert "OK: 3 images (1 without annotations), 3 annotations, 2 categories" in out
    api = COCO(str(tiny_coco))
    assert len(api.getAnnIds()) == 3


def test_rle_run_lengths_inverts_pycocotools():
    rng = np.random.default_rng(0)
    mask = rng.random((23, 17)) < 0.3
    rle = encode_rle(mask)
    runs = rle_run_lengths(rle["counts"])
    assert sum(runs) == 23 * 17
    flat = mask.T.ravel()  # column-major, starting with a run of zeros
    assert runs[0] == int(np.argmax(flat))
    assert sum(runs[1::2]) == mask.sum()
    with pytest.raises(ValueError, match="outside the RLE alphabet"):
        rle_run_lengths("ab~")
    with pytest.raises(ValueError, match="truncated RLE counts"):
        rle_run_lengths("P")  # continuation bit set on the last character


def _mutated(dataset, fn):
    data = json.loads(json.dumps(dataset))
    fn(data)
    return check_dataset(data)


def _ann(data, ann_id):
    return next(a for a in data["annotations"] if a["id"] == ann_id)


MUTATIONS = {
    "image id 0": (lambda d: d["images"][0].update(id=0), r"image 0: id 0: expected an integer >= 1"),
    "duplicate image id": (lambda d: d["images"][1].update(id=1), r"image 1: duplicate id"),
    "duplicate annotation id": (lambda d: _ann(d, 2).update(id=1), r"annotation 1 \(image 1\): duplicate id"),
    "category id 0": (lambda d: d["categories"][0].update(id=0), r"category 0: id 0: expected an integer >= 1"),
    "unknown category": (lambda d: _ann(d, 1).update(category_id=9),
                         r"annotation 1 \(image 1\): category_id 9 is not a listed category"),
    "unknown image": (lambda d: _ann(d, 3).update(image_id=77), r"annotation 3 \(image 77\): image_id 77 is not"),
    "bbox outside": (lambda d: _ann(d, 3).update(bbox=[50, 0, 20, 20]),
                     r"annotation 3 \(image 2\): bbox \[50, 0, 20, 20\] reaches outside the 64x48 image"),
    "bbox not tight": (lambda d: _ann(d, 1).update(bbox=[10, 5, 9, 35]),
                       r"annotation 1 \(image 1\): bbox \[10, 5, 9, 35\] is not the mask's tight box \[10, 5, 8, 35\]"),
    "area wrong": (lambda d: _ann(d, 1).update(area=281), r"annotation 1 \(image 1\): area 281 differs from the mask's 280"),
    "empty segmentation": (lambda d: _ann(d, 1).update(segmentation=[]), r"annotation 1 \(image 1\): empty segmentation"),
    "odd polygon": (lambda d: _ann(d, 1).update(segmentation=[[1, 2, 3, 4, 5]]),
                    r"polygon 0 has 5 coordinates: expected an even number >= 6"),
    "polygon outside": (lambda d: _ann(d, 1).update(segmentation=[[0, 0, 90, 0, 90, 10]]),
                        r"polygon 0 reaches outside the 64x48 image"),
    "rle wrong size": (lambda d: _ann(d, 2)["segmentation"].update(size=[10, 10]),
                       r"annotation 2 \(image 1\): RLE size \[10, 10\] does not match the image's \[height, width\] \[48, 64\]"),
    "rle corrupt": (lambda d: _ann(d, 2)["segmentation"].update(counts="0T3"),
                    r"RLE runs cover 100 pixels, the image has 48 x 64 = 3072"),
    "rle garbage": (lambda d: _ann(d, 2)["segmentation"].update(counts="~~~"), r"RLE counts are corrupt"),
    "no pixel": (lambda d: _ann(d, 2).update(segmentation=encode_rle(np.zeros((48, 64), bool))),
                 r"annotation 2 \(image 1\): segmentation covers no pixel"),
    "escaping file name": (lambda d: d["images"][0].update(file_name="../secret.png"),
                           r"image 1: image file_name '../secret.png' escapes the images folder"),
    "absolute file name": (lambda d: d["images"][0].update(file_name="/etc/passwd"), r"image 1: .* escapes"),
    "duplicate file name": (lambda d: d["images"][1].update(file_name="img_001.png"),
                            r"image 2: file_name 'img_001.png' is also used by image 1"),
    "bad size": (lambda d: d["images"][2].update(width=0), r"image 3: width/height 0x48: expected positive integers"),
    "visible fraction": (lambda d: _ann(d, 1).update(visible_fraction=1.5), r"visible_fraction 1.5: expected a number in 0..1"),
    "truncated": (lambda d: _ann(d, 1).update(truncated=1), r"truncated 1: expected true or false"),
    "iscrowd": (lambda d: _ann(d, 1).update(iscrowd=2), r"iscrowd 2: expected 0 or 1"),
    "nan area": (lambda d: _ann(d, 1).update(area=float("nan")), r"area nan: expected a number"),
    "category name": (lambda d: d["categories"][1].update(name="post"), r"category 2: duplicate name 'post'"),
    "missing list": (lambda d: d.pop("categories"), r"missing or non-list 'categories'"),
}


@pytest.mark.parametrize("name", list(MUTATIONS))
def test_each_broken_convention_is_reported_with_its_record(tiny_coco, name):
    mutate, pattern = MUTATIONS[name]
    problems = _mutated(_load(tiny_coco), mutate)
    assert problems, name
    assert any(re.search(pattern, p) for p in problems), problems


def test_not_an_object_at_the_top():
    assert check_dataset([1, 2]) == ["top level is a JSON list: expected an object with images, annotations, categories"]


def test_tolerance_accepts_float_polygon_boxes(tiny_coco):
    data = _load(tiny_coco)
    _ann(data, 1).update(bbox=[10.4, 5.0, 7.3, 35.0], area=275.5)
    assert check_dataset(data) != []
    assert check_dataset(data, tolerance_px=1.0) == []


def test_image_file_problems(tiny_coco):
    images = tiny_coco.parent / "images"
    (images / "img_002.png").unlink()
    (images / "img_003.png").write_bytes(b"not a png")
    cv2.imwrite(str(images / "img_001.png"), np.zeros((10, 10, 3), np.uint8))
    _, problems = validate_file(tiny_coco)
    assert any(p.startswith("image 1:") and "is 10x10 but" in p and "says 64x48" in p for p in problems)
    assert any(p.startswith("image 2:") and "not found" in p for p in problems)
    assert any(p.startswith("image 3:") and "cannot be decoded" in p for p in problems)
    _, skipped = validate_file(tiny_coco, check_images=False)
    assert skipped == []


def test_images_folder_option(tiny_coco, tmp_path):
    moved = tmp_path / "elsewhere"
    (tiny_coco.parent / "images").rename(moved)
    assert validate_file(tiny_coco)[1] != []
    assert validate_file(tiny_coco, images_dir=moved)[1] == []


def test_cli_exit_2_prints_problems_and_one_summary_line(tiny_coco, capsys):
    data = _load(tiny_coco)
    for ann in data["annotations"]:
        ann["area"] += 1
    tiny_coco.write_text(json.dumps(data))
    assert main(["validate", str(tiny_coco), "--max-problems", "2"]) == 2
    captured = capsys.readouterr()
    lines = captured.out.strip().splitlines()
    assert len(lines) == 3 and lines[-1] == "... and 1 more"
    assert lines[0].startswith("annotation 1 (image 1): area")
    err = captured.err.strip().splitlines()
    assert len(err) == 1 and "3 problems in 3 images" in err[0] and str(tiny_coco) in err[0]


@pytest.mark.parametrize("setup, args, message", [
    (lambda p: None, ["missing.json"], "COCO file .*missing.json does not exist"),
    (lambda p: p.write_text("{not json"), ["bad.json"], "COCO file .*bad.json is not valid JSON"),
    (lambda p: None, ["x.json", "--images", "nowhere"], "--images nowhere does not exist"),
    (lambda p: None, ["x.json", "--tolerance", "-1"], r"--tolerance -1.0: expected a finite number of pixels >= 0"),
    (lambda p: None, ["x.json", "--tolerance", "nan"], r"--tolerance nan: expected a finite number of pixels >= 0"),
])
def test_cli_bad_input(tmp_path, monkeypatch, capsys, setup, args, message):
    monkeypatch.chdir(tmp_path)
    setup(tmp_path / args[0])
    if args[0] == "x.json":
        (tmp_path / "x.json").write_text('{"images": [], "annotations": [], "categories": []}')
    assert main(["validate", *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and re.search(message, err[0]), err


@pytest.fixture(scope="module")
def generated(tmp_path_factory):
    """A small stereo dataset made by synthgen generate from the embedded assets."""
    root = tmp_path_factory.mktemp("generated")
    assert main(["assets", "--out", str(root / "assets"), "--num-trunks", "3", "--num-backgrounds", "1",
                 "--num-distractors", "3", "--quiet"]) == 0
    assert main(["generate", "--foregrounds", str(root / "assets/foregrounds"),
                 "--backgrounds", str(root / "assets/backgrounds"), "--distractors", str(root / "assets/distractors"),
                 "--out", str(root / "out"), "--num-images", "6", "--size", "256x192", "--seed", "1",
                 "--split", "train=0.5,val=0.5", "--stereo", "--quiet"]) == 0
    return root / "out"


def test_generated_dataset_is_valid_and_previews(generated, capsys):
    for name in ("annotations.json", "annotations_train.json", "annotations_val.json"):
        assert validate_file(generated / name)[1] == [], name
    assert main(["validate", str(generated / "annotations.json")]) == 0
    assert "OK: 6 images" in capsys.readouterr().out
    assert main(["preview", str(generated), "--quiet"]) == 0
    assert (generated / "preview.png").is_file()
    # Stereo rows: annotated left view, right view, disparity (3 cells of 400x300 and 4 px gaps).
    assert main(["preview", str(generated), "--stereo", "--num", "2", "--out", str(generated / "s.png"), "--quiet"]) == 0
    grid = fileio.read_image(generated / "s.png")
    assert grid.shape == (2 * 304 + 4, 3 * 404 + 4, 3)
    disparity_cell = grid[4:304, 2 * 404 + 4:3 * 404]
    assert disparity_cell[-20:, :, 2].mean() > 150  # the near ground at the bottom is red (TURBO top)
    assert main(["stats", str(generated), "--json", str(generated / "stats.json")]) == 0
    stats = json.loads((generated / "stats.json").read_text())
    assert stats["images"] == 6 and stats["per_category"]["trunk"]["annotations"] == stats["annotations"]
    for key in ("depth_m", "width_m"):  # stereo fields get their own histograms
        assert sum(stats[key]["counts"]) == stats["annotations"] and stats[key]["min"] > 0
    assert "depth (stereo, m)" in capsys.readouterr().out


def test_generated_stereo_records_are_checked(generated, tmp_path):
    data = _load(generated / "annotations.json")
    assert all("right_file_name" in image and "disparity_file_name" in image for image in data["images"])
    assert any("depth_m" in ann for ann in data["annotations"])
    out = tmp_path / "run"
    shutil.copytree(generated, out)
    (out / "right" / data["images"][0]["right_file_name"]).unlink()
    fileio.write_pfm(out / "disparity" / data["images"][1]["disparity_file_name"], np.zeros((10, 12), np.float32))
    _, problems = validate_file(out / "annotations.json")
    assert any(re.search(r"image 1: right_file_name '000000.png' of .* not found \(looked at .*right/000000.png\)", p)
               for p in problems), problems
    assert any(re.search(r"image 2: disparity_file_name .*000001.pfm is 12x10 but .* says 256x192", p)
               for p in problems), problems
    assert len(problems) == 2
    # --images elsewhere: right/ and disparity/ are looked for beside that folder.
    moved = tmp_path / "moved"
    shutil.copytree(generated, moved)
    (moved / "annotations.json").rename(tmp_path / "ann.json")
    assert validate_file(tmp_path / "ann.json", images_dir=moved / "images")[1] == []


STEREO_MUTATIONS = {
    "escaping right": (lambda d: d["images"][0].update(right_file_name="../x.png"),
                       r"image 1: right_file_name '../x.png': expected a relative path inside right/ without '..'"),
    "disparity not pfm": (lambda d: d["images"][0].update(disparity_file_name="000000.png"),
                          r"image 1: disparity_file_name '000000.png': expected a .pfm file"),
    "depth": (lambda d: d["annotations"][0].update(depth_m=-1.0), r"depth_m -1.0: expected a number of metres > 0"),
    "width": (lambda d: d["annotations"][0].update(width_m=None), r"width_m None: expected a number of metres > 0"),
    "location": (lambda d: d["annotations"][0].update(location_3d=[1.0, 2.0]),
                 r"location_3d \[1.0, 2.0\]: expected \[X, Y, Z\] in metres with Z > 0"),
    "behind": (lambda d: d["annotations"][0].update(base_3d=[0.0, 1.6, -3.0]), r"base_3d .* with Z > 0"),
    "depth not z": (lambda d: d["annotations"][0].update(depth_m=d["annotations"][0]["depth_m"] + 1),
                    r"depth_m .* differs from the Z of location_3d"),
}


@pytest.mark.parametrize("name", list(STEREO_MUTATIONS))
def test_each_broken_stereo_field_is_reported(generated, name):
    mutate, pattern = STEREO_MUTATIONS[name]
    problems = _mutated(_load(generated / "annotations.json"), mutate)
    assert problems and all(re.search(pattern, p) for p in problems), problems


def test_an_exif_rotated_image_recorded_at_its_stored_size_is_explained(tiny_coco, rotated_jpeg):
    data = _load(tiny_coco)
    stored = np.zeros((data["images"][2]["height"], data["images"][2]["width"], 3), np.uint8)  # 64x48 as stored
    rotated_jpeg(tiny_coco.parent / "images" / "phone.jpg", stored)
    data["images"][2]["file_name"] = "phone.jpg"  # the negative image: no annotation to misplace
    tiny_coco.write_text(json.dumps(data))
    _, problems = validate_file(tiny_coco)
    assert len(problems) == 1 and re.search(
        r"image 3: image .*phone.jpg is 48x64 \(its EXIF orientation turns the stored 64x48 pixels upright to "
        r"48x64, the size it is read at\) but .* says 64x48", problems[0]), problems
