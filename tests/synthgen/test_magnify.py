"""background.max_magnification: small backgrounds are left out, zooms capped, deterministically."""

import logging
import re
from pathlib import Path

import cv2
import numpy as np
import pytest

from synthgen.cli import main
from synthgen.config import GenerateConfig
from synthgen.draws import category_probabilities
from synthgen.magnify import capped_zoom, cover_scale, usable_backgrounds
from synthgen.sampling import sample_recipe
from synthgen.sources import Sources
from synthgen.splits import make_pools
from synthloc.config import from_dict

from .test_annotate import drawn_cutout


def _sources(sizes):
    rng = np.random.default_rng(0)
    return Sources(("trunk",), (drawn_cutout(rng, "trunk"),), tuple(Path(f"bg{k}.png") for k in range(len(sizes))),
                   (), "in-memory", (), tuple(sizes))


def _config(bound, zoom=(1.0, 3.0)):
    return from_dict(GenerateConfig, {"size": [100, 200], "background": {"max_magnification": bound,
                                                                         "zoom_range": list(zoom)}})


def test_too_small_backgrounds_are_left_out_with_a_warning(caplog):
    sources = _sources([(100, 200), (40, 200), (60, 150)])  # cover scales 1, 2.5, 1.67
    with caplog.at_level(logging.WARNING):
        kept = usable_backgrounds(sources, _config(2.0), 100, 200)
    assert [p.name for p in kept.backgrounds] == ["bg0.png", "bg2.png"]
    assert kept.background_sizes == ((100, 200), (60, 150))
    assert "1 of 3 backgrounds are smaller than 50x100 px and are left out: bg1.png" in caplog.text
    assert usable_backgrounds(sources, _config(None), 100, 200) is sources
    with pytest.raises(ValueError, match=r"background.max_magnification 1.2: every background of --backgrounds is "
                                         r"smaller than 83x167 px \(the largest is 60x150\)"):
        usable_backgrounds(_sources([(40, 200), (60, 150)]), _config(1.2), 100, 200)


def test_zoom_is_capped_so_that_no_background_pixel_grows_past_the_bound():
    assert capped_zoom(3.0, (50, 100), 100, 200, None) == 3.0
    assert capped_zoom(3.0, (50, 100), 100, 200, 3.0) == 1.5
    assert capped_zoom(1.2, (400, 800), 100, 200, 2.0) == 1.2
    sources = _sources([(100, 200), (80, 160), (300, 600)])
    config = _config(1.5)
    pools = make_pools([1], sources.categories, 3, 0, config.splits, config.seed)
    zooms = []
    for index in range(40):
        recipe, _ = sample_recipe(index, config, sources, pools, category_probabilities(sources, config))
        size = sources.background_sizes[recipe.background.source]
        assert cover_scale(size, 100, 200) * recipe.background.zoom <= 1.5 + 1e-9
        zooms.append(recipe.background.zoom)
        assert sample_recipe(index, config, sources, pools, category_probabilities(sources, config))[0] == recipe
    assert max(zooms) > 1.5  # the large background keeps zooms the bound allows it
    with pytest.raises(ValueError, match=r"^background.max_magnification: got 0.5, expected a factor 1 <= value <= 100"):
        _config(0.5)


def test_generate_refuses_backgrounds_all_too_small_in_one_line(tmp_path, capsys):
    for kind in ("fg/trunk", "bg"):
        (tmp_path / kind).mkdir(parents=True)
    cutout = np.zeros((30, 10, 4), np.uint8)
    cutout[2:28, 2:8] = 200
    cv2.imwrite(str(tmp_path / "fg" / "trunk" / "t.png"), cutout)
    cv2.imwrite(str(tmp_path / "bg" / "b.png"), np.full((20, 10, 3), 99, np.uint8))
    (tmp_path / "c.yaml").write_text("background:\n  max_magnification: 2\n")
    args = ["generate", "--foregrounds", str(tmp_path / "fg"), "--backgrounds", str(tmp_path / "bg"),
            "--out", str(tmp_path / "out"), "--num-images", "2", "--size", "48x40", "--config",
            str(tmp_path / "c.yaml"), "--quiet"]
    assert main(args) == 2
    err = capsys.readouterr().err.strip()
    assert re.search(r"every background of --backgrounds .*bg is smaller than 24x20 px", err), err
    assert len(err.splitlines()) == 1 and not (tmp_path / "out").exists()
