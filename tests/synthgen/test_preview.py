"""synthgen preview: a grid of images with masks, boxes and category names drawn."""

import json
import re

import cv2
import numpy as np
import pytest

from synthgen.cli import main
from synthgen.preview import CELL_WIDTH_PX, draw_annotations, pick_images, preview_grid
from synthloc import coco, fileio
from synthloc.draw import palette_bgr


def test_pick_images_is_deterministic_sorted_and_capped():
    dataset = {"images": [{"id": i} for i in range(20, 0, -1)]}
    a = pick_images(dataset, 5, seed=3)
    assert a == pick_images(dataset, 5, seed=3)
    assert [im["id"] for im in a] == sorted(im["id"] for im in a) and len(a) == 5
    assert a != pick_images(dataset, 5, seed=4)
    assert len(pick_images(dataset, 50)) == 20
    with pytest.raises(ValueError, match="--num 0: expected 1..400 images"):
        pick_images(dataset, 0)
    with pytest.raises(ValueError, match="--num 401: expected 1..400 images"):
        pick_images(dataset, 401)
    with pytest.raises(ValueError, match="no images to preview"):
        pick_images({"images": []}, 3)


def test_draw_annotations_fills_the_mask_in_its_instance_colour():
    image = np.full((100, 200, 3), 100, np.uint8)
    mask = np.zeros((100, 200), bool)
    mask[20:80, 50:90] = True
    ann = coco.annotation_from_mask(mask, annotation_id=1, image_id=1, category_id=1)
    out = draw_annotations(image, [ann], {1: "trunk"}, size_wh=(100, 50))
    assert out.shape == (50, 100, 3)
    colour = palette_bgr([0])[0].astype(float)
    np.testing.assert_allclose(out[37, 35], np.round(0.55 * 100 + 0.45 * colour), atol=2)  # below the label
    assert (out[45, 5] == 100).all()  # outside: untouched
    assert (draw_annotations(image, [], {}) == image).all()
    bad = dict(ann, segmentation=[[1, 2, 3]])
    with pytest.raises(ValueError, match=r"annotation 1 \(image 1\): cannot draw its segmentation"):
        draw_annotations(image, [bad], {1: "trunk"})


def test_preview_grid_layout(tiny_coco):
    grid = preview_grid(coco.load_dataset(tiny_coco), tiny_coco, num=16)
    # 3 images of 64x48 in a 2x2 grid of 400x300 cells with 4 px gaps.
    assert grid.shape == (2 * 304 + 4, 2 * (CELL_WIDTH_PX + 4) + 4, 3)
    assert (grid[310:, 410:] == grid[-1, -1]).all()  # the fourth cell is empty


def test_cli_writes_preview_png_into_the_output_folder(tiny_coco, capsys):
    assert main(["preview", str(tiny_coco.parent), "--quiet"]) == 0
    out = tiny_coco.parent / "preview.png"
    grid = fileio.read_image(out)
    assert grid.shape[0] > 300 and f"wrote {out}" in capsys.readouterr().out
    # The instance colours of the drawn masks are present in the grid.
    for colour in palette_bgr([0, 1]).astype(int):
        close = np.abs(grid.astype(int) - colour).sum(-1) < 10
        assert close.sum() > 50


def test_cli_out_option_and_json_input(tiny_coco, tmp_path):
    out = tmp_path / "sub" / "grid.png"
    assert main(["preview", str(tiny_coco), "--num", "1", "--out", str(out)]) == 0
    assert fileio.read_image(out).shape == (308, 408, 3)


def test_cli_images_option(tiny_coco, tmp_path):
    moved = tmp_path / "pics"
    (tiny_coco.parent / "images").rename(moved)
    assert main(["preview", str(tiny_coco), "--images", str(moved), "--out", str(tmp_path / "p.png")]) == 0


@pytest.mark.parametrize("breakage, args, message", [
    ("none", ["--num", "0"], r"--num 0: expected 1..400 images"),
    ("none", ["--out", "grid.txt"], r"--out grid.txt: expected a .png or .jpg file name"),
    ("missing image", [], r"image 'img_001.png' of .* not found"),
    ("corrupt image", [], r"img_001.png cannot be decoded"),
    ("wrong size", [], r"img_001.png is 10x10 but .* says 64x48"),
    ("broken json", [], r"is not valid JSON"),
    ("none", ["--seed", "-1"], r"--seed -1: expected an integer >= 0"),
    ("none", ["--stereo"], r"--stereo: image 'img_001.png' of .* has no right_file_name and disparity_file_name: "
                           r"expected a synthgen generate --stereo dataset"),
    ("no bbox", [], r"annotation 1 \(image 1\): bbox None: expected \[x, y, w, h\] of finite numbers"),
    ("corrupt rle", [], r"annotations.json: annotation 2 \(image 1\): unusable segmentation: RLE runs cover "
                        r"100 pixels, the image has 48 x 64 = 3072"),
])
def test_cli_bad_input(tiny_coco, tmp_path, monkeypatch, capsys, breakage, args, message):
    monkeypatch.chdir(tmp_path)
    first = tiny_coco.parent / "images" / "img_001.png"
    if breakage == "missing image":
        first.unlink()
    elif breakage == "corrupt image":
        first.write_bytes(b"\x89PNG broken")
    elif breakage == "wrong size":
        cv2.imwrite(str(first), np.zeros((10, 10, 3), np.uint8))
    elif breakage == "broken json":
        tiny_coco.write_text(json.dumps({"images": 1})[:-3])
    elif breakage == "corrupt rle":  # pycocotools would draw garbage for it without a word
        data = json.loads(tiny_coco.read_text())
        data["annotations"][1]["segmentation"]["counts"] = "0T3"
        tiny_coco.write_text(json.dumps(data))
    elif breakage == "no bbox":
        data = json.loads(tiny_coco.read_text())
        del data["annotations"][0]["bbox"]
        tiny_coco.write_text(json.dumps(data))
    assert main(["preview", str(tiny_coco.parent), *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and re.search(message, err[0]), err
    assert not (tiny_coco.parent / "preview.png").exists()
