"""Whole-tree cutouts: each object's context cut registered to it and pasted with its transform."""

import dataclasses

import cv2
import numpy as np
from pycocotools import mask as mask_utils

from synthgen.annotate import annotate
from synthgen.cli import main
from synthgen.compose import prepare_layer
from synthgen.config import GenerateConfig
from synthgen.draws import category_probabilities
from synthgen.foreground_context import place_context
from synthgen.sources import Context
from synthgen.recipe import AppearanceRecipe, BlendRecipe, ItemRecipe, LayerRecipe
from synthgen.sampling import sample_recipe
from synthgen.sources import Cutout, Sources, load_cutout, premultiply, pyramid
from synthgen.splits import make_pools
from synthloc.config import from_dict

from .test_generate import assert_same_tree


def _photo(tmp_path):
    """A trunk (RGB 128,0,0), two branches reaching it (0,128,0) and one far away."""
    photo = np.random.default_rng(0).integers(0, 255, (80, 100, 3), np.uint8)
    mask = np.zeros((80, 100, 3), np.uint8)
    mask[10:75, 45:60] = (0, 0, 128)
    mask[20:26, 5:45] = (0, 128, 0)    # touches the trunk: context
    mask[40:44, 60:95] = (0, 128, 0)   # touches the trunk: context
    mask[2:6, 0:20] = (0, 128, 0)      # far from it: not context
    for kind, image in (("photos", photo), ("masks", mask), ("bg", photo)):
        (tmp_path / kind).mkdir()
        cv2.imwrite(str(tmp_path / kind / "p0.png"), image)
    return photo, mask


def _cut(tmp_path, *extra):
    return main(["cutouts", "--images", str(tmp_path / "photos"), "--masks", str(tmp_path / "masks"),
                 "--mask-color", "128,0,0", "--out", str(tmp_path / "fg" / "trunk"), "--context-out",
                 str(tmp_path / "ctx" / "trunk"), "--context-color", "0,128,0", "--min-area", "100",
                 "--feather", "0", "--margin", "2", "--quiet", *extra])


def test_cutouts_write_the_context_registered_to_its_object(tmp_path):
    photo, mask = _photo(tmp_path)
    assert _cut(tmp_path) == 0
    obj = cv2.imread(str(tmp_path / "fg" / "trunk" / "p0_0.png"), cv2.IMREAD_UNCHANGED)
    ctx = cv2.imread(str(tmp_path / "ctx" / "trunk" / "p0_0.png"), cv2.IMREAD_UNCHANGED)
    assert obj.shape == ctx.shape == (69, 94, 4)  # rows 8..76, cols 3..96: both branches whole, no cut
    box = (slice(8, 77), slice(3, 97))
    assert np.array_equal(obj[:, :, 3] > 0, np.all(mask[box] == (0, 0, 128), axis=-1))
    assert np.array_equal(ctx[:, :, 3] > 0, np.all(mask[box] == (0, 128, 0), axis=-1))  # the far piece is out
    assert np.array_equal(ctx[:, :, :3][ctx[:, :, 3] > 0], photo[box][ctx[:, :, 3] > 0])
    # The object as generate loads it (cropped to alpha > 0) is the cutout made without a context.
    assert main(["cutouts", "--images", str(tmp_path / "photos"), "--masks", str(tmp_path / "masks"),
                 "--mask-color", "128,0,0", "--out", str(tmp_path / "alone"), "--min-area", "100",
                 "--feather", "0", "--margin", "2", "--quiet"]) == 0
    alone = load_cutout(tmp_path / "alone" / "p0_0.png", "t", "trunk")
    assert np.array_equal(load_cutout(tmp_path / "fg" / "trunk" / "p0_0.png", "t", "trunk").pyramid[0], alone.pyramid[0])


def _cutout(bgra, name, category):
    return Cutout(name, category, pyramid(premultiply(bgra)))


def test_the_context_follows_the_objects_scale_flip_and_rotation():
    whole = np.zeros((60, 50, 4), np.uint8)
    whole[5:55, 20:30] = 255                       # trunk
    whole[20:24, 30:48] = (0, 200, 0, 255)          # a branch to the right
    trunk, branch = whole.copy(), whole.copy()
    trunk[:, 30:] = 0
    branch[:, :30] = 0
    tree, obj = _cutout(whole[5:55, 20:48], "w", None), _cutout(trunk[5:55, 20:30], "t", None)
    context = Context(pyramid(premultiply(branch[20:24, 30:48])), (10.0, 15.0))  # from the trunk's box at (20, 5)
    for flip, rotation in ((False, 0.0), (True, 0.0), (False, 30.0), (True, -50.0)):
        look = (AppearanceRecipe(), BlendRecipe())
        recipe = LayerRecipe(0, 20, 100, flip, rotation, *look)  # 2x
        layer = prepare_layer(obj.pyramid, recipe)
        item = ItemRecipe("object", 1, recipe, 60, 60)
        ctx_item, ctx_layer = place_context(item, layer, context, (10, 50))
        placed = np.zeros((240, 240), np.float32)
        for it, ly in ((item, layer), (ctx_item, ctx_layer)):
            ys, xs = np.nonzero(ly.footprint)
            placed[ys + it.y_px, xs + it.x_px] = 1.0
        # The whole tree drawn at the same transform, laid where it best matches: the same shape.
        full = prepare_layer(tree.pyramid, LayerRecipe(0, 56, 100, flip, rotation, *look)).footprint
        score = cv2.matchTemplate(placed, full.astype(np.float32), cv2.TM_CCORR)
        _, _, _, (x, y) = cv2.minMaxLoc(score)
        ref = np.zeros_like(placed, bool)
        ref[y:y + full.shape[0], x:x + full.shape[1]] = full
        best = (ref & (placed > 0)).sum() / (ref | (placed > 0)).sum()
        assert best > 0.95, (flip, rotation, best)


def _sources(with_context=True):
    whole = np.zeros((60, 50, 4), np.uint8)
    whole[5:55, 20:30] = 255
    branch = np.zeros((4, 40, 4), np.uint8)
    branch[...] = (0, 200, 0, 255)
    trunk = _cutout(whole[5:55, 20:30], "trunk/t.png", "trunk")
    contexts = (Context(pyramid(premultiply(branch)), (-15.0, 15.0)),) if with_context else ()
    return Sources(("trunk",), (trunk,), (), (), "in-memory", (), ((64, 80),), contexts)


def _config():
    return from_dict(GenerateConfig, {
        "size": [64, 80], "objects": {"min_count": 1, "max_count": 1, "negative_fraction": 0.0,
                                      "height_range": [0.5, 0.7], "rotation_deg": 10.0},
        "placement": {"mode": "uniform", "max_truncation": 0.0},
        "blending": {"hard": 1.0, "gaussian": 0.0, "poisson": 0.0, "motion": 0.0},
        "annotation": {"min_visible_px": 1, "min_visible_fraction": 0.0}})


def _grid(item, layer, config):
    grid = np.zeros((config.height, config.width), bool)
    ys, xs = np.nonzero(layer.footprint)
    ys, xs = ys + item.y_px, xs + item.x_px
    keep = (ys >= 0) & (ys < config.height) & (xs >= 0) & (xs < config.width)
    grid[ys[keep], xs[keep]] = True
    return grid


def test_the_objects_mask_is_the_object_minus_its_context_exactly():
    sources, config = _sources(), _config()
    pools = make_pools([1], sources.categories, 1, 0, config.splits, config.seed)
    category_p = category_probabilities(sources, config)
    crossed = 0
    for index in range(8):
        recipe, layers = sample_recipe(index, config, sources, pools, category_p)
        assert [item.kind for item in recipe.items] == ["object", "context"]
        obj, ctx = recipe.items
        assert (ctx.layer.flip, ctx.layer.rotation_deg, ctx.layer.appearance) == \
               (obj.layer.flip, obj.layer.rotation_deg, obj.layer.appearance)
        grids = [_grid(item, layer, config) for item, layer in zip(recipe.items, layers)]
        (ann,) = annotate(recipe, layers, config)
        expected = grids[0] & ~grids[1]
        crossed += int((grids[0] & grids[1]).any())
        rle = mask_utils.frPyObjects(ann["segmentation"], config.height, config.width)
        rle = mask_utils.merge(rle) if isinstance(rle, list) else rle
        truth = mask_utils.encode(np.asfortranarray(expected.astype(np.uint8)))
        assert mask_utils.iou([rle], [truth], [0])[0][0] == 1.0
        assert np.array_equal(mask_utils.decode(rle).astype(bool), expected)
    assert crossed > 0  # the branch crosses the trunk in some images


def test_without_a_context_the_recipe_is_unchanged():
    config = _config()
    bare, sources = _sources(False), _sources()
    pools = make_pools([1], bare.categories, 1, 0, config.splits, config.seed)
    category_p = category_probabilities(bare, config)
    for index in range(4):
        alone, _ = sample_recipe(index, config, bare, pools, category_p)
        with_context, _ = sample_recipe(index, config, sources, pools, category_p)
        assert with_context.items[0] == alone.items[0] and dataclasses.replace(with_context, items=()) == \
               dataclasses.replace(alone, items=())


def test_generate_with_contexts_is_deterministic_across_workers_and_shards(tmp_path):
    _photo(tmp_path)
    assert _cut(tmp_path) == 0
    common = ["generate", "--foregrounds", str(tmp_path / "fg"), "--backgrounds", str(tmp_path / "bg"),
              "--num-images", "4", "--size", "64x48", "--save-masks", "--quiet",
              "--foreground-context", str(tmp_path / "ctx")]
    assert main(common + ["--out", str(tmp_path / "a")]) == 0
    assert main(common + ["--out", str(tmp_path / "b"), "--workers", "2"]) == 0
    assert_same_tree(tmp_path / "a", tmp_path / "b")
    assert main(common + ["--out", str(tmp_path / "d"), "--shard", "2/2"]) == 0
    shard = sorted((tmp_path / "d" / "images").glob("*.png"))
    assert shard and all((tmp_path / "a" / "images" / p.name).read_bytes() == p.read_bytes() for p in shard)
    assert main(common[:-2] + ["--out", str(tmp_path / "c")]) == 0  # off: other images
    name = sorted((tmp_path / "a" / "images").glob("*.png"))[0].name
    assert (tmp_path / "a" / "images" / name).read_bytes() != (tmp_path / "c" / "images" / name).read_bytes()


def test_the_context_matte_keeps_the_wood_of_a_wide_branch_label(tmp_path):
    from synthgen.context_cutouts import cutouts_with_context
    from synthgen.cutouts import CutoutOptions
    from synthgen.occluder_cutouts import MatteOptions

    photo = np.full((80, 100, 3), (230, 160, 90), np.uint8)  # sky
    mask = np.zeros((80, 100, 3), np.uint8)
    mask[10:75, 45:60] = (0, 0, 128)
    photo[10:75, 45:60] = (40, 60, 80)
    mask[20:30, 5:45] = (0, 128, 0)   # the label: 10 px wide
    photo[24:26, 5:45] = (30, 40, 50)  # the branch: 2 px
    for kind, image in (("photos", photo), ("masks", mask)):
        (tmp_path / kind).mkdir()
        cv2.imwrite(str(tmp_path / kind / "p0.png"), image)
    options = CutoutOptions(mode="color", mask_color_rgb=(128, 0, 0), min_area_px=100, margin_px=0, feather_px=0)
    ((_, _, plain),) = cutouts_with_context(tmp_path / "photos", tmp_path / "masks", [(0, 128, 0)], options)
    ((_, _, matted),) = cutouts_with_context(tmp_path / "photos", tmp_path / "masks", [(0, 128, 0)], options,
                                             matte=MatteOptions(enabled=True))
    assert (plain[:, :, 3] > 0).sum() == 400 and (matted[:, :, 3] > 127).sum() == 80
