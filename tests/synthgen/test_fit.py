"""synthgen fit, layout.mode empirical and stats --compare: a fitted config reproduces the photos.

The "photos" are drawn here with a known layout (one or two upright bars of known height,
centre and base line per image) and written as a COCO set; their objects are the cutouts.
"""

import json
import re

import cv2
import numpy as np
import pytest
import yaml

from synthgen.cli import main
from synthgen.compare import compare_layouts, ks_statistic
from synthgen.config import GenerateConfig
from synthgen.generate import generate
from synthgen.layout import QUANTITIES, measure_layout
from synthloc import coco
from synthloc.config import from_dict, load_config

W, H = 60, 120  # the photos' size


def write_photos(root, n=24):
    """``root/photos.json`` (COCO, category trunk), ``root/fg/trunk/*.png``, ``root/bg/*.png``."""
    rng = np.random.default_rng(7)
    dataset = coco.new_dataset(coco.categories_from_names(["trunk"]))
    (root / "fg" / "trunk").mkdir(parents=True)
    (root / "bg").mkdir()
    ann_id = 1
    for image_id in range(1, n + 1):
        dataset["images"].append({"id": image_id, "file_name": f"p{image_id}.png", "width": W, "height": H})
        centres = [0.3, 0.7] if image_id % 3 == 0 else [float(rng.uniform(0.4, 0.6))]  # a third hold two
        for centre in centres:
            height = int(rng.uniform(0.55, 0.85) * H)
            width = int(rng.integers(5, 9))
            bottom = int(rng.uniform(0.88, 0.99) * H)
            mask = np.zeros((H, W), bool)
            x0 = int(round(centre * W - width / 2))
            mask[bottom - height + 1:bottom + 1, x0:x0 + width] = True
            dataset["annotations"].append(coco.annotation_from_mask(mask, annotation_id=ann_id, image_id=image_id,
                                                                     category_id=1))
            bgra = np.zeros((height + 2, width + 2, 4), np.uint8)  # a transparent margin
            bgra[1:-1, 1:-1, :3] = (rng.random((height, width, 3)) * 60 + 40).astype(np.uint8)
            bgra[1:-1, 1:-1, 3] = 255
            cv2.imwrite(str(root / "fg" / "trunk" / f"p{image_id}_{ann_id}.png"), bgra)
            ann_id += 1
    for i in range(2):
        cv2.imwrite(str(root / "bg" / f"bg{i}.png"), (rng.random((150, 90, 3)) * 255).astype(np.uint8))
    path = root / "photos.json"
    path.write_text(json.dumps(dataset))
    return path


@pytest.fixture(scope="module")
def photos(tmp_path_factory):
    return write_photos(tmp_path_factory.mktemp("photos"))


BASE = {"num_images": 30, "objects": {"negative_fraction": 0.0, "rotation_deg": 0.0, "aspect_jitter": 0.0},
        "blending": {"hard": 1.0, "gaussian": 0.0, "poisson": 0.0, "motion": 0.0},
        "annotation": {"min_visible_px": 8, "min_visible_fraction": 0.1}}


def fitted(photos, tmp_path, capsys, name="fitted"):
    base = tmp_path / "base.yaml"
    base.write_text(yaml.safe_dump(BASE))
    out = tmp_path / f"{name}.yaml"
    assert main(["fit", "--coco", str(photos), "--config", str(base), "--out", str(out)]) == 0
    assert "wrote" in capsys.readouterr().out
    return out


def generated(photos, tmp_path, capsys, name="gen", **changes):
    data = yaml.safe_load(fitted(photos, tmp_path, capsys, name).read_text())
    data["size"] = [W, H]  # fractions: any size works; the photos' own is the smallest
    for section, values in changes.items():
        data.setdefault(section, {}).update(values)
    out = tmp_path / name
    generate(from_dict(GenerateConfig, data), photos.parent / "fg", photos.parent / "bg", out)
    return out / "annotations.json"


def assert_close(ours, theirs, quantities, tolerance=0.25, ks=0.4):
    """Quantiles 10/50/90 % within ``tolerance`` times the photos' 5-95 % spread (+ 1 %)."""
    for q in quantities:
        a, b = ours.rows[q], theirs.rows[q]
        spread = np.quantile(b, 0.95) - np.quantile(b, 0.05)
        for level in (0.1, 0.5, 0.9):
            assert abs(np.quantile(a, level) - np.quantile(b, level)) < tolerance * spread + 0.01, (q, level)
        assert ks_statistic(a, b) < ks, q


def test_a_fitted_config_reproduces_the_photos_layout(photos, tmp_path, capsys):
    config = load_config(GenerateConfig, fitted(photos, tmp_path, capsys))
    assert config.layout.mode == "empirical" and len(config.layout.objects) == 32
    assert config.size == (320, 640)  # the photos' aspect 1:2 with the default size's longer side
    assert config.objects.max_count == 8 and config.blending.hard == 1.0  # the base's keys are kept
    ours = measure_layout(coco.load_dataset(generated(photos, tmp_path, capsys)))
    theirs = measure_layout(coco.load_dataset(photos))
    assert len(ours.counts) == 30
    assert abs(np.mean(ours.counts == 2) - np.mean(theirs.counts == 2)) < 0.25
    assert_close(ours, theirs, ("height_frac", "x_center_frac", "base_frac"))
    # width: cutout pairs a row's height with another object's aspect: the widths' spread grows.
    assert_close(ours, theirs, ("width_frac", "aspect"), tolerance=0.6, ks=0.5)
    observed = generated(photos, tmp_path, capsys, "observed", layout={"width": "observed"})
    assert_close(measure_layout(coco.load_dataset(observed)), theirs, QUANTITIES)
    # Without the fitted layout (the same file, layout off) the positions are the base's: anywhere.
    off = measure_layout(coco.load_dataset(generated(photos, tmp_path, capsys, "off", layout={"mode": "ranges"})))
    assert max(ks_statistic(off.rows[q], theirs.rows[q]) for q in QUANTITIES) > 0.4


def test_the_empirical_layout_is_deterministic_across_workers_and_shards(photos, tmp_path, capsys):
    config = from_dict(GenerateConfig, yaml.safe_load(fitted(photos, tmp_path, capsys).read_text())
                       | {"size": [W, H], "num_images": 6})
    generate(config, photos.parent / "fg", photos.parent / "bg", tmp_path / "one")
    generate(config, photos.parent / "fg", photos.parent / "bg", tmp_path / "two", workers=2)
    generate(config, photos.parent / "fg", photos.parent / "bg", tmp_path / "shard", shard=(2, 2))
    for name in ("000001.png", "000003.png", "000005.png"):
        one = (tmp_path / "one" / "images" / name).read_bytes()
        assert one == (tmp_path / "two" / "images" / name).read_bytes()
        assert one == (tmp_path / "shard" / "images" / name).read_bytes()


def test_layout_config_errors_name_the_key():
    with pytest.raises(ValueError, match=r"^layout.mode: got 'empirical', expected ranges, or empirical with non-empty"):
        from_dict(GenerateConfig, {"layout": {"mode": "empirical"}})
    with pytest.raises(ValueError, match=r"^layout.objects\[0\]: got "):
        from_dict(GenerateConfig, {"layout": {"objects": [[0.5, -1, 0.5, 1.0]]}})
    with pytest.raises(ValueError, match=r"^layout.mode: got 'empirical', expected ranges with placement.mode camera"):
        from_dict(GenerateConfig, {"placement": {"mode": "camera"},
                                   "layout": {"mode": "empirical", "counts": [1], "objects": [[0.5, 0.1, 0.5, 1.0]]}})


@pytest.mark.parametrize("case, message", [
    ("missing", r"missing.json"),
    ("no_annotations", r"no annotation with a non-empty bbox"),
    ("category", r"--category 'post': no such category \(categories: trunk\)"),
    ("exists", r"exists: pass --overwrite"),
])
def test_fit_bad_input_exits_2_with_one_line(photos, tmp_path, capsys, case, message):
    path = photos
    if case == "missing":
        path = tmp_path / "missing.json"
    elif case == "no_annotations":
        data = json.loads(photos.read_text())
        data["annotations"] = []
        path = tmp_path / "empty.json"
        path.write_text(json.dumps(data))
    out = tmp_path / "fitted.yaml"
    if case == "exists":
        out.write_text("seed: 1\n")
    extra = ["--category", "post"] if case == "category" else []
    assert main(["fit", "--coco", str(path), "--out", str(out), *extra]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and re.search(message, err), err
    assert case == "exists" or not out.exists()


def test_stats_compare_prints_writes_json_and_plots(photos, tmp_path, capsys):
    annotations = generated(photos, tmp_path, capsys)
    out, plot = tmp_path / "stats.json", tmp_path / "layout.png"
    assert main(["stats", str(annotations), "--compare", str(photos), "--json", str(out), "--plot", str(plot)]) == 0
    printed = capsys.readouterr().out
    assert "layout against" in printed and "base line" in printed and "KS" in printed
    compare = json.loads(out.read_text())["compare"]
    assert sorted(compare) == sorted(["count", *QUANTITIES])
    assert compare["count"]["photos"]["n"] == 24 and 0 <= compare["height_frac"]["ks"] <= 1
    assert set(compare["base_frac"]["generated"]["quantiles"]) == {"q05", "q25", "q50", "q75", "q95"}
    image = cv2.imread(str(plot))
    assert image is not None and image.shape[0] > 200
    assert main(["stats", str(annotations), "--plot", str(plot)]) == 2
    assert "needs --compare" in capsys.readouterr().err


def test_ks_statistic_and_a_set_against_itself(photos):
    assert ks_statistic(np.array([0.0, 1.0]), np.array([2.0, 3.0])) == 1.0
    assert ks_statistic(np.array([]), np.array([1.0])) is None
    layout = measure_layout(coco.load_dataset(photos))
    assert all(entry["ks"] == 0.0 for entry in compare_layouts(layout, layout).values())


def test_help_has_worked_examples(capsys):
    for command in ("fit", "stats"):
        assert main([command, "--help"]) == 0
        assert "example:\n  synthgen " + command in capsys.readouterr().out
