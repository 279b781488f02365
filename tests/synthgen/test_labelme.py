"""synthgen labelme2coco: LabelMe polygons, rectangles, circles and masks to one exact COCO file."""

import base64
import json
import re

import cv2
import numpy as np
import pytest
from pycocotools.coco import COCO

from synthgen.cli import main
from synthgen.labelme import convert_folder, instances, shape_mask
from synthgen.validate import validate_file
from synthloc import coco
from synthloc.masks import decode_segmentation

H, W = 40, 60


def _shape(label, points, shape_type="polygon", group_id=None, **extra):
    return {"label": label, "points": points, "group_id": group_id, "shape_type": shape_type, "flags": {}, **extra}


def _write(folder, stem, shapes, image_rel=None, size=(H, W), embed=False):
    folder.mkdir(parents=True, exist_ok=True)
    image_rel = image_rel or f"{stem}.jpg"
    image_path = folder / image_rel
    image_path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(image_path), np.full(size + (3,), 128, np.uint8))
    data = {"version": "5.4.1", "flags": {}, "shapes": shapes, "imagePath": image_rel,
            "imageData": base64.b64encode(image_path.read_bytes()).decode() if embed else None,
            "imageHeight": size[0], "imageWidth": size[1]}
    (folder / f"{stem}.json").write_text(json.dumps(data))


def test_rectangle_and_polygon_follow_the_pixel_corner_convention():
    rect = shape_mask(_shape("a", [[18, 40 - 5], [10, 5]], "rectangle"), H, W)
    expected = np.zeros((H, W), bool)
    expected[5:35, 10:18] = True
    np.testing.assert_array_equal(rect, expected)
    poly = shape_mask(_shape("a", [[10, 5], [18, 5], [18, 35], [10, 35]]), H, W)
    np.testing.assert_array_equal(poly, expected)
    # The annotation's polygon rasterises back onto the same pixels (pycocotools round trip).
    ann = coco.annotation_from_mask(poly, annotation_id=1, image_id=1, category_id=1)
    np.testing.assert_array_equal(decode_segmentation(ann["segmentation"], H, W), expected)
    assert ann["bbox"] == [10, 5, 8, 30] and ann["area"] == 240


def test_circle_takes_pixels_whose_centres_are_inside():
    mask = shape_mask(_shape("a", [[20, 20], [25, 20]], "circle"), H, W)
    ys, xs = np.mgrid[0:H, 0:W]
    np.testing.assert_array_equal(mask, (xs + 0.5 - 20) ** 2 + (ys + 0.5 - 20) ** 2 <= 25)
    assert abs(int(mask.sum()) - np.pi * 25) < 8


def test_mask_shape_is_placed_at_its_box():
    small = np.zeros((6, 4), np.uint8)
    small[1:5, 1:3] = 1
    png = base64.b64encode(cv2.imencode(".png", small)[1].tobytes()).decode()
    mask = shape_mask(_shape("a", [[30, 10], [33, 15]], "mask", mask=png), H, W)
    assert mask.sum() == 8 and mask[11:15, 31:33].all()
    with pytest.raises(ValueError, match="mask shape without a decodable base64 PNG"):
        shape_mask(_shape("a", [[0, 0], [1, 1]], "mask", mask="???"), H, W)


def test_group_id_unites_shapes_of_one_label():
    shapes = [
        _shape("trunk", [[0, 0], [5, 0], [5, 10], [0, 10]], group_id=1),
        _shape("trunk", [[20, 0], [25, 0], [25, 10], [20, 10]], group_id=1),   # same trunk, occluded
        _shape("trunk", [[40, 0], [45, 0], [45, 10], [40, 10]]),                # group_id null: its own
        _shape("post", [[50, 0], [55, 0], [55, 10], [50, 10]], group_id=1),    # other label: its own
        _shape("trunk", [[1, 1], [9, 9]], "line"),                              # no area: skipped
    ]
    found = instances(shapes, H, W)
    assert [(label, int(m.sum())) for label, m in found] == [("trunk", 100), ("trunk", 50), ("post", 50)]


@pytest.mark.parametrize("shape, message", [
    (_shape("a", [[0, 0], [1, 1]]), r"shape 0 \('a'\): polygon with 2 points: expected at least 3"),
    (_shape("a", [[0, 0]], "rectangle"), r"rectangle with 1 points: expected 2 corners"),
    (_shape("a", [[0, 0], [1, 1], [2, 2]], "circle"), r"circle with 3 points"),
    (_shape("a", [[0, 0], [1, 1], [2, 2]], "ellipse"), r"shape_type 'ellipse': expected one of polygon"),
    (_shape("a", "nope"), r"'points' nope: expected a list of \[x, y\] pairs"),
    (_shape("", [[0, 0], [1, 1], [2, 2]]), r"shape 0: label '': expected a non-empty string"),
])
def test_bad_shapes_are_refused_with_their_index(shape, message):
    with pytest.raises(ValueError, match=message):
        instances([shape], H, W, "x.json")


def test_folder_to_coco_round_trip(tmp_path):
    folder = tmp_path / "labelled"
    _write(folder, "a", [_shape("trunk", [[10, 5], [18, 5], [18, 35], [10, 35]]),
                         _shape("post", [[30, 10], [40, 30]], "rectangle")])
    _write(folder, "b", [_shape("trunk", [[30, 20], [36, 20]], "circle")], embed=True)
    _write(folder, "c", [])  # a negative
    dataset, root = convert_folder(folder)
    assert root == folder.resolve()
    assert dataset["categories"] == coco.categories_from_names(["post", "trunk"])
    assert [i["file_name"] for i in dataset["images"]] == ["a.jpg", "b.jpg", "c.jpg"]
    assert [(a["image_id"], a["category_id"], a["area"]) for a in dataset["annotations"]] == [
        (1, 2, 240), (1, 1, 200), (2, 2, dataset["annotations"][2]["area"])]
    out = folder / "annotations.json"
    out.write_text(json.dumps(dataset))
    assert validate_file(out)[1] == []
    api = COCO(str(out))
    assert len(api.getImgIds()) == 3 and len(api.getAnnIds()) == 3


def test_cli_writes_atomically_and_uses_the_common_images_root(tmp_path, capsys):
    folder = tmp_path / "json"
    _write(folder, "x", [_shape("trunk", [[10, 5], [18, 5], [18, 35], [10, 35]])], image_rel="../photos/x.jpg")
    _write(folder, "y", [], image_rel="../photos/sub/y.jpg")
    out = tmp_path / "real.json"
    assert main(["labelme2coco", "--labelme", str(folder), "--out", str(out), "--categories", "trunk,tank"]) == 0
    text = capsys.readouterr().out
    assert "2 images (1 without annotations), 1 annotations, categories 1=tank, 2=trunk" in text
    assert f"pass --images {(tmp_path / 'photos').resolve()}" in text
    data = json.loads(out.read_text())
    assert [i["file_name"] for i in data["images"]] == ["x.jpg", "sub/y.jpg"]
    assert validate_file(out, images_dir=tmp_path / "photos")[1] == []
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temporary file left


def test_cli_output_inside_the_labelme_folder_is_not_read_back(tmp_path):
    folder = tmp_path / "labelled"
    _write(folder, "a", [_shape("trunk", [[10, 5], [18, 5], [18, 35], [10, 35]])])
    out = folder / "annotations.json"
    assert main(["labelme2coco", "--labelme", str(folder), "--out", str(out)]) == 0
    assert main(["labelme2coco", "--labelme", str(folder), "--out", str(out)]) == 0
    assert validate_file(out)[1] == []


@pytest.mark.parametrize("breakage, message", [
    ("missing folder", r"--labelme folder .* does not exist"),
    ("empty folder", r"--labelme folder .* holds no LabelMe .json files"),
    ("malformed json", r"LabelMe file .*a.json is not valid JSON"),
    ("not labelme", r"a.json is not a LabelMe file: expected a JSON object with 'shapes' and 'imagePath'"),
    ("missing image", r"a.json: imagePath 'a.jpg' -> .* does not exist"),
    ("corrupt image", r"image .*a.jpg cannot be decoded"),
    ("size mismatch", r"a.json: imageWidth x imageHeight 60x40 differs from .*a.jpg, which is 60x20: expected"),
    ("unlisted label", r"labels 'trunk' are not in --categories tank"),
    ("bad out", r"--out .*out.txt: expected a .json file name"),
    ("bad shape", r"a.json: shape 0 \('trunk'\): polygon with 2 points"),
])
def test_cli_bad_input(tmp_path, capsys, breakage, message):
    folder = tmp_path / "labelled"
    _write(folder, "a", [_shape("trunk", [[10, 5], [18, 5], [18, 35], [10, 35]])])
    out, extra = tmp_path / "out.json", []
    if breakage == "missing folder":
        folder = tmp_path / "nowhere"
    elif breakage == "empty folder":
        folder = tmp_path / "empty"
        folder.mkdir()
    elif breakage == "malformed json":
        (folder / "a.json").write_text("{")
    elif breakage == "not labelme":
        (folder / "a.json").write_text('{"images": []}')
    elif breakage == "missing image":
        (folder / "a.jpg").unlink()
    elif breakage == "corrupt image":
        (folder / "a.jpg").write_bytes(b"junk")
    elif breakage == "size mismatch":
        cv2.imwrite(str(folder / "a.jpg"), np.zeros((20, 60, 3), np.uint8))
    elif breakage == "unlisted label":
        extra = ["--categories", "tank"]
    elif breakage == "bad out":
        out = tmp_path / "out.txt"
    elif breakage == "bad shape":
        _write(folder, "a", [_shape("trunk", [[10, 5], [18, 5]])])
    assert main(["labelme2coco", "--labelme", str(folder), "--out", str(out), *extra]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and re.search(message, err[0]), err
    assert not out.exists()


def test_exif_rotated_photos_take_their_upright_size_as_labelme_writes_it(tmp_path, rotated_jpeg, capsys):
    folder = tmp_path / "labelled"
    folder.mkdir()
    rotated_jpeg(folder / "phone.jpg", np.full((20, 40, 3), 90, np.uint8))  # stored 40x20, upright 20x40
    trunk = _shape("trunk", [[5, 10], [15, 10], [15, 30], [5, 30]])
    data = {"version": "5.4.1", "flags": {}, "shapes": [trunk], "imagePath": "phone.jpg", "imageData": None,
            "imageHeight": 40, "imageWidth": 20}
    (folder / "phone.json").write_text(json.dumps(data))
    out = tmp_path / "real.json"
    assert main(["labelme2coco", "--labelme", str(folder), "--out", str(out)]) == 0
    image = json.loads(out.read_text())["images"][0]
    assert (image["width"], image["height"]) == (20, 40)
    assert validate_file(out, images_dir=folder)[1] == []  # validate and detect read it upright too
    # A JSON with the stored (unrotated) size was made by a tool that ignored the orientation.
    data.update(imageHeight=20, imageWidth=40)
    (folder / "phone.json").write_text(json.dumps(data))
    out.unlink()
    capsys.readouterr()
    assert main(["labelme2coco", "--labelme", str(folder), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and re.search(r"phone.json: imageWidth x imageHeight 40x20 differs from .*phone.jpg, which "
                                       r"is 20x40 \(its EXIF orientation turns the stored 40x20 pixels upright to "
                                       r"20x40, the size it is read at\)", err[0]), err
    assert not out.exists()
