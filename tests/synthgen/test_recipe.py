"""synthgen.recipe: items too large for the canvas are bounded before they are drawn, then fitted.

Cutouts of extreme aspect (a 3 x 3000 log, a 3000 x 3 pole, a 30:1 distractor) are built in
memory; every layer ``prepare_layer`` is asked to draw is recorded.
"""

import math

import numpy as np
import pytest

import synthgen.sample_camera
import synthgen.sample_mono
from synthgen.config import GenerateConfig, rig_from_config
from synthgen.footprint import footprint_box
from synthgen.draws import category_probabilities
from synthgen.sampling import sample_recipe
from synthgen.sources import Cutout, Sources, premultiply, pyramid
from synthgen.splits import make_pools
from synthloc.config import from_dict


def solid_cutout(h, w, category):
    bgra = np.full((h, w, 4), 255, np.uint8)
    bgra[:, :, :3] = (np.random.default_rng(h * w).random((h, w, 3)) * 200).astype(np.uint8)
    bgra[0, 0, 3] = 0  # not fully opaque
    return Cutout(f"{category}/{h}x{w}.png", category, pyramid(premultiply(bgra)))


@pytest.fixture
def drawn_sizes(monkeypatch):
    """Rotated-box sizes ``(w, h)`` of every layer the recipe code draws."""
    sizes = []
    original = synthgen.sample_mono.prepare_layer

    def recording(levels, layer):
        c, s = abs(math.cos(math.radians(layer.rotation_deg))), abs(math.sin(math.radians(layer.rotation_deg)))
        sizes.append((layer.width_px * c + layer.height_px * s, layer.width_px * s + layer.height_px * c))
        return original(levels, layer)

    for module in (synthgen.sample_mono, synthgen.sample_camera):
        monkeypatch.setattr(module, "prepare_layer", recording)
    return sizes


@pytest.mark.parametrize("placement", [
    {"mode": "ground"}, {"mode": "uniform"}, {"mode": "camera"},
])
@pytest.mark.parametrize("height", [{"height_mode": "fraction", "height_range": [0.5, 1.5]},
                                    {"height_mode": "pixels", "height_range": [100, 3000]}])
def test_extreme_cutouts_are_drawn_at_most_twice_the_canvas_and_then_fit(drawn_sizes, placement, height):
    sources = Sources(("trunk",), (solid_cutout(3, 3000, "trunk"), solid_cutout(3000, 3, "trunk")), (),
                      (solid_cutout(40, 1200, None),), "in-memory")
    config = from_dict(GenerateConfig, {
        "size": [96, 64], "objects": {"min_count": 2, "max_count": 4, "negative_fraction": 0.0,
                                      "rotation_deg": 30.0, **height},
        "distractors": {"min_count": 1, "max_count": 2, **height,
                        "size_m": {"width_range_m": None, "height_range_m": [0.5, 2.0]}},
        "scene": {"depth_range_m": [0.3, 3.0]}, "placement": dict(placement, max_truncation=0.3)})
    rig = rig_from_config(config.camera, config.size) if config.uses_camera else None
    pools = make_pools([1, 1], sources.categories, 1, 1, config.splits, config.seed)
    placed = {"object": 0, "distractor": 0}
    for index in range(12):
        recipe, layers = sample_recipe(index, config, sources, pools, category_probabilities(sources, config), rig)
        for item, layer in zip(recipe.items, layers):
            row0, row1, col0, col1 = footprint_box(layer.footprint)
            assert col1 - col0 + 1 <= config.width  # scaled down (or moved farther) to fit
            if not config.uses_camera:
                assert row1 - row0 + 1 <= config.height
            placed[item.kind] += 1
    # About twice: camera mode snaps the depth to a whole base row, which at 64 rows moves it by
    # up to a few per cent.
    width, height = config.size
    assert drawn_sizes and max(w / width for w, _ in drawn_sizes) <= 2.2
    assert max(h / height for _, h in drawn_sizes) <= 2.2
    # Clipped at the border or moved, never simply dropped for being large.
    assert placed["object"] >= 12 and placed["distractor"] >= 6, placed
