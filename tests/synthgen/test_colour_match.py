"""colour_match: pasted items' colour pulled toward the background; masks exactly unchanged."""

import json

import cv2
import numpy as np
import pytest

from synthgen.colour_match import match_layer
from synthgen.compose import Layer
from synthgen.config import GenerateConfig
from synthgen.generate import generate
from synthloc.config import from_dict

from .test_generate import tree, write_inputs


def lab_mean(bgr, where):
    lab = cv2.cvtColor(bgr.astype(np.float32) / 255, cv2.COLOR_BGR2LAB)
    return lab[where].mean(axis=0)


def test_match_layer_moves_the_colour_by_the_strength_and_keeps_the_alpha():
    background = np.zeros((60, 60, 3), np.uint8)
    background[:] = (200, 120, 40)  # blue sky (BGR)
    background[::2] += 10  # some texture: a std to match
    alpha = np.zeros((20, 10), np.float32)
    alpha[2:18, 2:8] = 1.0
    colour = np.zeros((20, 10, 3), np.float32)
    colour[alpha > 0] = (30, 60, 120)  # a brown trunk
    layer = Layer(colour * alpha[:, :, None], alpha)
    inside = alpha > 0.5
    before = lab_mean(colour, inside)
    target = lab_mean(background[:20, :10], np.ones((20, 10), bool))
    for strength in (0.0, 0.5, 1.0):
        out = match_layer(background, layer, 25, 20, strength, context=0.5)
        assert out.alpha is layer.alpha  # colour only: the same alpha array
        straight = out.premultiplied_bgr[inside] / out.alpha[inside][:, None]
        after = lab_mean(straight[None], np.ones((1, len(straight)), bool))
        np.testing.assert_allclose(after, before + strength * (target - before), atol=1.5)
        assert not out.premultiplied_bgr[~(alpha > 0)].any()  # nothing outside the object


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    return write_inputs(tmp_path_factory.mktemp("inputs"))


def config(**changes):
    data = {"num_images": 6, "size": [64, 48], "save_masks": True,
            "objects": {"max_count": 4, "negative_fraction": 0.0},
            "annotation": {"min_visible_px": 8, "min_visible_fraction": 0.1}, **changes}
    return from_dict(GenerateConfig, data)


def test_colour_match_changes_pixels_only_and_is_deterministic(inputs, tmp_path):
    run = lambda name, c, **kw: generate(c, inputs / "fg", inputs / "bg", tmp_path / name, inputs / "dis", **kw)
    run("plain", config())
    matched = config(colour_match={"probability": 1.0, "strength_range": [0.5, 1.0]})
    run("matched", matched)
    run("again", matched, workers=2)
    run("shard", matched, shard=(2, 2))
    assert tree(tmp_path / "matched") == tree(tmp_path / "again")
    a = json.loads((tmp_path / "plain" / "annotations.json").read_text())
    b = json.loads((tmp_path / "matched" / "annotations.json").read_text())
    assert a["annotations"] and a["annotations"] == b["annotations"]  # same layout, same masks
    changed = 0
    for image in a["images"]:
        name = image["file_name"]
        assert (tmp_path / "plain" / "masks" / name).read_bytes() == (tmp_path / "matched" / "masks" / name).read_bytes()
        before = cv2.imread(str(tmp_path / "plain" / "images" / name)).astype(np.int16)
        after = cv2.imread(str(tmp_path / "matched" / "images" / name)).astype(np.int16)
        changed += int(np.abs(after - before).max() > 0)
        if image["id"] % 2 == 0:  # the shard's images are the full run's
            assert (tmp_path / "shard" / "images" / name).read_bytes() == (tmp_path / "matched" / "images" / name).read_bytes()
    assert changed >= len(a["images"]) - 1  # (an image may hold nothing but a tiny sliver)


def test_colour_match_config_errors_name_the_key():
    with pytest.raises(ValueError, match=r"^colour_match.probability: got 1.5, expected a value in \[0, 1\]$"):
        config(colour_match={"probability": 1.5})
    with pytest.raises(ValueError, match=r"^colour_match.strength_range: got \[0.5, 1.5\]"):
        config(colour_match={"strength_range": [0.5, 1.5]})
