"""Annotation exactness, property-tested over random configs (synthgen.recipe + annotate).

Images are sampled and rendered in memory from tiny drawn cutouts; every annotation must
rasterise (pycocotools) onto exactly the visible mask, and the visible mask must be exactly
where the object's share of the drawn colour is above one half.
"""

import cv2
import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from synthgen.annotate import annotate, first_annotation_id, visible_masks
from synthgen.compose import prepare_layer, render_background, render_image
from synthgen.config import BLEND_MODES, GenerateConfig
from synthgen.footprint import inside_count
from synthgen.draws import category_probabilities
from synthgen.sampling import sample_recipe
from synthgen.sources import Cutout, Sources, premultiply, pyramid
from synthgen.splits import make_pools
from synthloc.config import from_dict
from synthloc.masks import decode_segmentation


def drawn_cutout(rng, category, hole=False):
    """A tapered, soft-edged RGBA shape (optionally with a hole), as a ``Cutout``."""
    h, w = int(rng.integers(20, 70)), int(rng.integers(8, 30))
    big = np.zeros((4 * h, 4 * w), np.uint8)
    top, bottom = rng.uniform(0.2, 0.45) * w * 4, rng.uniform(0.0, 0.15) * w * 4
    polygon = np.array([[top, 0], [4 * w - top, 0], [4 * w - bottom, 4 * h - 1], [bottom, 4 * h - 1]], np.int32)
    cv2.fillPoly(big, [polygon], 255)
    if hole:
        cv2.circle(big, (2 * w, 2 * h), max(3, w), 0, -1)
    bgra = np.zeros((h, w, 4), np.uint8)
    bgra[:, :, 3] = cv2.resize(big, (w, h), interpolation=cv2.INTER_AREA)
    bgra[:, :, :3] = (rng.random((h, w, 3)) * 120 + 40).astype(np.uint8)
    return Cutout(f"{category}/{rng.integers(1 << 30)}.png", category, pyramid(premultiply(bgra)))


def tiny_sources(seed, occluders=False):
    rng = np.random.default_rng(seed)
    cutouts = [drawn_cutout(rng, "post", hole=True), drawn_cutout(rng, "post")]
    cutouts += [drawn_cutout(rng, "trunk") for _ in range(3)]
    distractors = [drawn_cutout(rng, None, hole=True), drawn_cutout(rng, None)]
    crossing = (drawn_cutout(rng, None), drawn_cutout(rng, None, hole=True)) if occluders else ()
    return Sources(("post", "trunk"), tuple(cutouts), (), tuple(distractors), "in-memory", crossing, ((53, 37),))


@st.composite
def configs(draw):
    weights = {mode: draw(st.sampled_from([0.0, 1.0])) for mode in BLEND_MODES}
    if not any(weights.values()):
        weights["hard"] = 1.0
    data = {
        "seed": draw(st.integers(0, 2**31)),
        "size": [draw(st.integers(24, 96)), draw(st.integers(24, 96))],
        "mask_format": draw(st.sampled_from(["polygon", "rle"])),
        "objects": {"min_count": 0, "max_count": draw(st.integers(1, 8)),
                    "negative_fraction": draw(st.sampled_from([0.0, 0.3])),
                    "height_range": [0.2, draw(st.floats(0.3, 1.5))],
                    "rotation_deg": draw(st.sampled_from([0.0, 20.0]))},
        "distractors": {"max_count": draw(st.integers(0, 3))},
        "blending": weights,
        "placement": {"mode": draw(st.sampled_from(["uniform", "ground"])),
                      "perspective": draw(st.booleans()),
                      "ground_band": [0.5, draw(st.sampled_from([1.0, 1.2]))],
                      "max_occlusion": draw(st.floats(0.0, 1.0)),
                      "max_truncation": draw(st.floats(0.0, 0.8))},
        "annotation": {"min_visible_px": draw(st.integers(1, 40)),
                       "min_visible_fraction": draw(st.floats(0.0, 0.5))},
        "occluders": {"probability": draw(st.sampled_from([0.5, 1.0])), "count_range": [1, draw(st.integers(1, 3))],
                      "size_range": [0.5, draw(st.floats(0.5, 2.0))]},
    }
    return from_dict(GenerateConfig, data)


def shares(layers, positions, k, width, height):
    """Float64 reference: object k's share of the final colour at every pixel."""
    share = np.zeros((height, width))
    for j, (layer, (x, y)) in enumerate(zip(layers, positions)):
        alpha = np.zeros((height, width))
        ys, xs = slice(max(y, 0), min(y + layer.shape[0], height)), slice(max(x, 0), min(x + layer.shape[1], width))
        if ys.start < ys.stop and xs.start < xs.stop:
            alpha[ys, xs] = layer.alpha[ys.start - y: ys.stop - y, xs.start - x: xs.stop - x]
        share = share * (1 - alpha) + (alpha if j == k else 0)
    return share


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(config=configs(), source_seed=st.integers(0, 3), occluders=st.booleans())
def test_annotations_are_exactly_the_visible_masks(config, source_seed, occluders):
    sources = tiny_sources(source_seed, occluders)
    pools = make_pools([sources.category_id(c) for c in sources.cutouts], sources.categories, 1,
                       len(sources.distractors), config.splits, config.seed)
    category_p = category_probabilities(sources, config)
    width, height = config.size
    background = (np.random.default_rng(1).random((37, 53, 3)) * 255).astype(np.uint8)
    for index in (0, 1, 7):
        recipe, layers = sample_recipe(index, config, sources, pools, category_p)
        again, _ = sample_recipe(index, config, sources, pools, category_p)
        assert again == recipe  # a pure function of (seed, index)
        for item, layer in zip(recipe.items, layers):  # render needs only the recipe
            pool = {"object": sources.cutouts, "distractor": sources.distractors, "occluder": sources.occluders}[item.kind]
            fresh = prepare_layer(pool[item.layer.source].pyramid, item.layer)
            assert np.array_equal(layer.alpha, fresh.alpha)
            assert np.array_equal(layer.premultiplied_bgr, fresh.premultiplied_bgr)
        assert sum(item.kind == "object" for item in recipe.items) <= config.objects.max_count
        positions = [(item.x_px, item.y_px) for item in recipe.items]
        image = render_image(render_background(background, recipe.background, width, height), layers, positions)
        assert image.shape == (height, width, 3)
        id_mask = np.zeros((height, width), np.uint16)
        annotations = annotate(recipe, layers, config, id_mask)
        visible = visible_masks(layers, positions, width, height)
        by_item = iter(annotations)
        ids = []
        assert occluders or all(item.kind != "occluder" for item in recipe.items)
        for k, item in enumerate(recipe.items):
            rows = np.flatnonzero(layers[k].footprint.any(axis=1))
            cols = np.flatnonzero(layers[k].footprint.any(axis=0))
            if item.kind != "occluder":  # occluders cross their object, however far they reach
                assert rows[-1] - rows[0] < height and cols[-1] - cols[0] < width  # too large: scaled down
                assert inside_count(layers[k].footprint, *positions[k], width, height) >= \
                    (1 - config.placement.max_truncation - 1e-9) * layers[k].footprint.sum()
            full = np.zeros((height, width), bool)
            if visible[k] is not None:
                rows, cols, mask = visible[k]
                full[rows, cols] = mask
            share = shares(layers, positions, k, width, height)
            undecided = np.abs(share - 0.5) < 1e-4
            assert not ((full != (share > 0.5)) & ~undecided).any()
            if item.kind != "object":
                continue
            visible_px, whole_px = int(full.sum()), int(layers[k].footprint.sum())
            shown = visible_px >= config.annotation.min_visible_px and \
                visible_px >= config.annotation.min_visible_fraction * whole_px
            if not shown:
                continue  # hidden or too small: no annotation, no phantom box
            ann = next(by_item)
            assert ann["category_id"] == item.category_id
            assert np.array_equal(decode_segmentation(ann["segmentation"], height, width), full)
            assert (id_mask == ann["id"]).sum() == visible_px and (id_mask[full] == ann["id"]).all()
            x, y, w, h = ann["bbox"]
            assert x >= 0 and y >= 0 and x + w <= width and y + h <= height
            assert ann["area"] == visible_px
            assert 0 < ann["visible_fraction"] <= 1 and ann["occluded_fraction"] >= 0
            assert ann["visible_fraction"] + ann["occluded_fraction"] <= 1 + 1e-3
            assert ann["truncated"] == (inside_count(layers[k].footprint, *positions[k], width, height) < whole_px)
            if config.mask_format == "rle":
                assert isinstance(ann["segmentation"], dict)
            ids.append(ann["id"])
        assert next(by_item, None) is None
        first = first_annotation_id(index, config)
        assert ids == list(range(first, first + len(ids)))
        assert (id_mask == 0).sum() == height * width - sum(a["area"] for a in annotations)


def test_recipes_draw_only_from_their_split_pool():
    sources = tiny_sources(0)
    config = from_dict(GenerateConfig, {
        "size": [64, 48], "objects": {"max_count": 6, "negative_fraction": 0.0},
        "distractors": {"min_count": 1, "max_count": 2},
        "splits": {"fractions": {"train": 0.5, "val": 0.5}, "disjoint_sources": True}})
    pools = make_pools([sources.category_id(c) for c in sources.cutouts], sources.categories, 4,
                       len(sources.distractors), config.splits, config.seed)
    category_p = category_probabilities(sources, config)
    seen = {"train": set(), "val": set()}
    for index in range(30):
        recipe, _ = sample_recipe(index, config, sources, pools, category_p)
        pool = pools[recipe.split]
        assert recipe.background.source in pool.backgrounds
        for item in recipe.items:
            allowed = pool.cutouts_by_category[item.category_id - 1] if item.kind == "object" else pool.distractors
            assert item.layer.source in allowed
            if item.kind == "object":
                seen[recipe.split].add(item.layer.source)
    assert seen["train"] and seen["val"] and not seen["train"] & seen["val"]
