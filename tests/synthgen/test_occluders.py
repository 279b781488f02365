"""Occluders: cut from mask classes, pasted across objects, hiding exactly what they cover."""

import re

import cv2
import numpy as np
import pytest
from pycocotools import mask as mask_utils

from synthgen.annotate import annotate
from synthgen.cli import main
from synthgen.config import GenerateConfig
from synthgen.draws import category_probabilities
from synthgen.generate import generate
from synthgen.sampling import sample_recipe
from synthgen.sources import Cutout, Sources, premultiply, pyramid
from synthgen.splits import make_pools
from synthloc.config import from_dict

from .test_generate import assert_same_tree, write_inputs


def _solid(h, w, name, category):
    bgra = np.full((h, w, 4), 255, np.uint8)
    bgra[0, 0, 3] = 0  # a cutout, not a photo
    return Cutout(name, category, pyramid(premultiply(bgra)))


def _sources():
    return Sources(("trunk",), (_solid(60, 12, "trunk/t.png", "trunk"),), (), (), "in-memory",
                   (_solid(3, 40, "bar.png", None),), ((64, 80),))


def _config(**occluders):
    return from_dict(GenerateConfig, {
        "size": [64, 80], "objects": {"min_count": 1, "max_count": 1, "negative_fraction": 0.0,
                                      "height_range": [0.5, 0.7], "rotation_deg": 0.0},
        "placement": {"mode": "uniform", "max_truncation": 0.0},
        "blending": {"hard": 1.0, "gaussian": 0.0, "poisson": 0.0, "motion": 0.0},
        "annotation": {"min_visible_px": 1, "min_visible_fraction": 0.0},
        "occluders": {"probability": 1.0, "count_range": [1, 2], "size_range": [1.0, 1.0], **occluders}})


def test_occluders_cross_their_object_and_its_mask_loses_exactly_what_they_cover():
    sources, config = _sources(), _config()
    pools = make_pools([1], sources.categories, 1, 0, config.splits, config.seed)
    category_p = category_probabilities(sources, config)
    for index in range(6):
        recipe, layers = sample_recipe(index, config, sources, pools, category_p)
        kinds = [item.kind for item in recipe.items]
        assert kinds[0] == "object" and set(kinds[1:]) == {"occluder"} and 1 <= len(kinds) - 1 <= 2
        grids = []
        for item, layer in zip(recipe.items, layers):
            grid = np.zeros((config.height, config.width), bool)
            ys, xs = np.nonzero(layer.footprint)
            ys, xs = ys + item.y_px, xs + item.x_px
            keep = (ys >= 0) & (ys < config.height) & (xs >= 0) & (xs < config.width)
            grid[ys[keep], xs[keep]] = True
            grids.append(grid)
        for grid in grids[1:]:
            assert (grid & grids[0]).any()  # each occluder crosses the object
        (ann,) = annotate(recipe, layers, config)
        expected = grids[0] & ~np.logical_or.reduce(grids[1:])
        rle = mask_utils.frPyObjects(ann["segmentation"], config.height, config.width)
        decoded = mask_utils.decode(mask_utils.merge(rle) if isinstance(rle, list) else rle).astype(bool)
        truth = mask_utils.encode(np.asfortranarray(expected.astype(np.uint8)))
        assert mask_utils.iou([mask_utils.merge(rle) if isinstance(rle, list) else rle], [truth], [0])[0][0] == 1.0
        assert np.array_equal(decoded, expected)
        assert ann["area"] == expected.sum()
        assert ann["occluded_fraction"] == round((grids[0].sum() - expected.sum()) / grids[0].sum(), 4) > 0


def test_without_occluders_the_recipe_is_unchanged():
    sources = _sources()
    bare = Sources(sources.categories, sources.cutouts, (), (), "in-memory", (), sources.background_sizes)
    config = _config()
    pools = make_pools([1], sources.categories, 1, 0, config.splits, config.seed)
    category_p = category_probabilities(sources, config)
    recipe, _ = sample_recipe(3, config, bare, pools, category_p)
    assert [item.kind for item in recipe.items] == ["object"]
    crossed, _ = sample_recipe(3, config, sources, pools, category_p)
    assert crossed.items[0] == recipe.items[0] and crossed.background == recipe.background


def _mask_photos(tmp_path):
    photo = np.full((80, 100, 3), 90, np.uint8)
    mask = np.zeros((80, 100, 3), np.uint8)
    mask[5:75, 45:60] = (0, 0, 128)          # trunk, RGB 128,0,0
    mask[20:26, 0:45] = (0, 128, 0)          # branch, RGB 0,128,0
    mask[40:46, 60:100] = (0, 128, 0)        # another branch piece
    mask[60:70, 0:40] = (128, 0, 0)          # limb, RGB 0,0,128
    for kind, image in (("photos", photo), ("masks", mask)):
        (tmp_path / kind).mkdir()
        cv2.imwrite(str(tmp_path / kind / "p0.png"), image)
    return ["cutouts", "--images", str(tmp_path / "photos"), "--masks", str(tmp_path / "masks"),
            "--mask-color", "128,0,0", "--out", str(tmp_path / "fg" / "trunk"), "--min-area", "100", "--quiet"]


def test_cli_cuts_one_occluder_per_piece_of_each_colour(tmp_path, capsys):
    args = _mask_photos(tmp_path) + ["--occluders-out", str(tmp_path / "occ"), "--occluder-color", "0,128,0",
                                     "--occluder-color", "0,0,128"]
    assert main(args) == 0
    assert "wrote 3 occluders to" in capsys.readouterr().out
    names = sorted(p.name for p in (tmp_path / "occ").glob("*.png"))
    assert names == ["p0_000080_0.png", "p0_008000_0.png", "p0_008000_1.png"]
    piece = cv2.imread(str(tmp_path / "occ" / "p0_008000_0.png"), cv2.IMREAD_UNCHANGED)
    assert piece.shape[2] == 4 and (piece[:, :, 3] == 255).sum() > 0


def test_the_matte_keeps_what_differs_from_the_background_behind_the_band():
    from synthgen.cutouts import CutoutOptions
    from synthgen.occluder_cutouts import MatteOptions, _matted_cutout, difference_matte

    photo = np.full((40, 60, 3), (230, 160, 90), np.uint8)  # sky
    band = np.zeros((40, 60), bool)
    band[15:25, 5:55] = True          # the label: 10 px wide
    photo[19:21, 5:55] = (30, 40, 50)  # the branch: 2 px
    alpha = difference_matte(photo, np.full_like(photo, (230, 160, 90)), MatteOptions(enabled=True))
    cut = _matted_cutout(photo, alpha, band, CutoutOptions(margin_px=0, feather_px=0))
    assert cut.shape[:2] == (10, 50)
    assert (cut[4:6, :, 3] == 255).all() and (cut[:4, :, 3] == 0).all() and (cut[6:, :, 3] == 0).all()


@pytest.mark.parametrize("extra, message", [
    (["--occluders-out", "{tmp}/occ"], r"--occluders-out needs --occluder-color R,G,B"),
    (["--occluders-out", "{tmp}/occ", "--occluder-color", "0,300,0"], r"--occluder-color '0,300,0': expected R,G,B"),
    (["--occluder-color", "0,128,0"], r"--occluder-color and --occluder-matte go with --occluders-out DIR"),
    (["--occluders-out", "{tmp}/fg/trunk/o", "--occluder-color", "0,128,0"], r"--occluders-out .* and --out .* overlap"),
    (["--occluders-out", "{tmp}/occ", "--occluder-color", "9,9,9"], r"no piece of --occluder-color 9,9,9"),
])
def test_cutouts_bad_occluder_options_exit_2_in_one_line(tmp_path, capsys, extra, message):
    args = _mask_photos(tmp_path) + [e.format(tmp=tmp_path) for e in extra]
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert re.search(message, err) and len(err.splitlines()) == 1, err
    assert not (tmp_path / "occ").exists()


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    return write_inputs(tmp_path_factory.mktemp("inputs"))


def test_generate_with_occluders_is_byte_identical_for_any_workers(inputs, tmp_path):
    config = from_dict(GenerateConfig, {"num_images": 6, "size": [64, 48], "save_masks": True,
                                        "objects": {"max_count": 3}, "occluders": {"probability": 1.0}})
    one = generate(config, inputs / "fg", inputs / "bg", tmp_path / "a", inputs / "dis", occluders=inputs / "dis")
    two = generate(config, inputs / "fg", inputs / "bg", tmp_path / "b", inputs / "dis", occluders=inputs / "dis",
                   workers=2)
    assert one["annotations"] == two["annotations"]
    assert_same_tree(tmp_path / "a", tmp_path / "b")
    generate(config, inputs / "fg", inputs / "bg", tmp_path / "c", inputs / "dis")
    images = sorted((tmp_path / "a" / "images").iterdir())
    assert any(p.read_bytes() != (tmp_path / "c" / "images" / p.name).read_bytes() for p in images)


@pytest.mark.parametrize("extra, message", [
    (["--occluders", "{tmp}/missing"], r"occluders folder .*missing"),
    (["--occluders", "{inputs}/dis", "--stereo"], r"--occluders with placement.mode camera \(or --stereo\)"),
])
def test_generate_bad_occluders_exit_2_in_one_line(inputs, tmp_path, capsys, extra, message):
    out = tmp_path / "out"
    args = ["generate", "--foregrounds", str(inputs / "fg"), "--backgrounds", str(inputs / "bg"), "--out", str(out),
            "--num-images", "2", "--size", "48x40", "--quiet", *[e.format(tmp=tmp_path, inputs=inputs) for e in extra]]
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert re.search(message, err) and len(err.splitlines()) == 1, err
    assert not out.exists()
