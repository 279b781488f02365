"""synthgen assets: procedural trunks, backgrounds and distractors, deterministic per seed."""

import re

import numpy as np
import pytest

from synthgen import assets
from synthgen.assets import distractors, forest, trunks
from synthgen.cli import main
from synthloc import fileio


def _trunk(seed, k):
    return trunks.render_trunk(trunks.sample_trunk(assets.asset_rng(seed, "trunk", k)))


@pytest.mark.parametrize("k", range(8))
def test_trunk_cutouts_are_upright_soft_edged_and_stand_on_the_bottom_row(k):
    trunk = _trunk(3, k)
    assert trunk.dtype == np.uint8 and trunk.ndim == 3 and trunk.shape[2] == 4
    h, w = trunk.shape[:2]
    alpha = trunk[..., 3]
    assert h > 2 * w  # upright and elongated
    # Cropped to the object, the base on the bottom row: the bottom row's middle is opaque.
    assert alpha[-1].max() == 255 and alpha[:, 0].any() and alpha[:, -1].any() and alpha[0].any()
    assert alpha[-1, w // 2 - 2: w // 2 + 3].min() > 200
    # Transparent outside, soft (anti-aliased) edge, and no colour hidden under alpha 0.
    assert (alpha == 0).mean() > 0.02 and (alpha == 255).mean() > 0.3
    soft = (alpha > 0) & (alpha < 255)
    assert soft.sum() > h  # at least about one partial pixel per row along the two sides
    assert not trunk[alpha == 0, :3].any()
    # Bark is textured: the opaque interior is far from a flat colour.
    interior = trunk[alpha == 255, :3].astype(float)
    assert interior.std(axis=0).mean() > 8


def test_trunks_vary_in_shape_bark_and_top():
    recipes = [trunks.sample_trunk(assets.asset_rng(0, "trunk", k)) for k in range(24)]
    assert len({r.bark for r in recipes}) >= 3 and len({r.top for r in recipes}) == 3
    widths = [r.radius_px / r.height_px for r in recipes]
    assert max(widths) > 1.8 * min(widths)
    assert any(r.knots for r in recipes) and any(r.flare > 0 for r in recipes)


def test_asset_k_depends_only_on_seed_and_index():
    np.testing.assert_array_equal(_trunk(5, 2), _trunk(5, 2))
    assert _trunk(5, 2).shape != _trunk(6, 2).shape or (_trunk(5, 2) != _trunk(6, 2)).any()
    few = dict(assets.asset_set(5, trunks=3, backgrounds=0, distractors=0))
    np.testing.assert_array_equal(few["foregrounds/trunk/trunk_002.png"], _trunk(5, 2))


@pytest.mark.parametrize("kind", distractors.DISTRACTOR_KINDS)
def test_every_distractor_kind_renders_an_object_resting_on_the_bottom_row(kind):
    image = distractors.render_distractor(distractors.sample_distractor(np.random.default_rng(1), kind))
    assert image.dtype == np.uint8 and image.shape[2] == 4
    alpha = image[..., 3]
    assert alpha[-1].max() > 200 and (alpha == 0).any() and (alpha == 255).any()


def test_unknown_distractor_kind_is_refused():
    with pytest.raises(ValueError, match=r"distractor kind 'car': expected one of tank, post"):
        distractors.sample_distractor(np.random.default_rng(0), "car")


def test_backgrounds_are_varied_forest_scenes():
    images = [forest.render_forest(forest.sample_forest(assets.asset_rng(0, "background", k)))
              for k in range(2)]
    for image in images:
        assert image.dtype == np.uint8 and image.ndim == 3 and image.shape[2] == 3
        assert (image.shape[1], image.shape[0]) in forest.BACKGROUND_SIZES
        assert image.std() > 15
        # Mostly vegetation and ground: green and brown dominate, blue the sky only.
        green_or_brown = (image[..., 1] >= image[..., 0]).mean()
        assert green_or_brown > 0.4


def test_negative_counts_are_refused():
    with pytest.raises(ValueError, match="number of trunks -1: expected >= 0"):
        assets.asset_set(0, trunks=-1)


def _run_assets(out, *extra):
    return main(["assets", "--out", str(out), "--num-trunks", "2", "--num-backgrounds", "1",
                 "--num-distractors", "6", "--quiet", *extra])


def test_cli_writes_byte_identical_sets_for_a_seed(tmp_path):
    assert _run_assets(tmp_path / "a", "--seed", "7") == 0
    assert _run_assets(tmp_path / "b", "--seed", "7") == 0
    files_a = sorted(p.relative_to(tmp_path / "a") for p in (tmp_path / "a").rglob("*") if p.is_file())
    files_b = sorted(p.relative_to(tmp_path / "b") for p in (tmp_path / "b").rglob("*") if p.is_file())
    assert files_a == files_b and len(files_a) == 9 + 3  # and each folder's record of what assets wrote
    for rel in files_a:
        assert (tmp_path / "a" / rel).read_bytes() == (tmp_path / "b" / rel).read_bytes(), rel
    trunk = fileio.read_image(tmp_path / "a/foregrounds/trunk/trunk_000.png", -1)
    assert trunk.shape[2] == 4
    assert {p.name.split("_")[0] for p in _visible(tmp_path / "a/distractors")} == set(distractors.DISTRACTOR_KINDS)


def _visible(folder):
    """A folder's files without the hidden record of what assets wrote there."""
    return [p for p in folder.iterdir() if not p.name.startswith(".")]


def test_cli_refuses_to_replace_assets_without_overwrite(tmp_path, capsys):
    out = tmp_path / "set"
    assert main(["assets", "--out", str(out), "--num-trunks", "1", "--num-backgrounds", "0",
                 "--num-distractors", "0", "--quiet"]) == 0
    before = (out / "foregrounds/trunk/trunk_000.png").read_bytes()
    assert main(["assets", "--out", str(out), "--seed", "1", "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "already holds files: pass --overwrite" in err and len(err.strip().splitlines()) == 1
    assert (out / "foregrounds/trunk/trunk_000.png").read_bytes() == before
    # An image assets did not write (the user's own cutout) is refused by --overwrite, never removed.
    (out / "foregrounds/trunk/mine.png").write_bytes(b"my own cutout")
    again = ["assets", "--out", str(out), "--seed", "1", "--num-trunks", "1", "--num-backgrounds", "0",
             "--num-distractors", "0", "--overwrite", "--quiet"]
    assert main(again) == 2
    err = capsys.readouterr().err
    assert "holds mine.png, which no earlier synthgen assets run wrote there" in err
    assert (out / "foregrounds/trunk/mine.png").read_bytes() == b"my own cutout"
    assert (out / "foregrounds/trunk/trunk_000.png").read_bytes() == before
    (out / "foregrounds/trunk/mine.png").unlink()
    assert main(again) == 0
    assert sorted(p.name for p in (out / "foregrounds/trunk").iterdir() if not p.name.startswith(".")) == \
        ["trunk_000.png"]
    assert (out / "foregrounds/trunk/trunk_000.png").read_bytes() != before


@pytest.mark.parametrize("args, message", [
    (["--seed", "-1"], r"--seed -1: expected an integer >= 0"),
    (["--num-trunks", "-2"], r"--num-trunks -2: expected an integer >= 0 \(0 leaves DIR/foregrounds/trunk as it is\)"),
    (["--num-backgrounds", "-1"], r"--num-backgrounds -1: expected an integer >= 0"),
    (["--num-trunks", "0", "--num-backgrounds", "0", "--num-distractors", "0"],
     r"are all 0: expected at least one asset to write"),
])
def test_cli_bad_flags_name_the_flag_and_leave_nothing(tmp_path, capsys, args, message):
    out = tmp_path / "new" / "set"
    assert main(["assets", "--out", str(out), *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and re.search(message, err[0]), err
    assert list(tmp_path.iterdir()) == []  # not even the folders --out names
    with pytest.raises(ValueError, match="seed -1: expected an integer >= 0"):
        assets.asset_set(-1)


def test_cli_out_is_a_file(tmp_path, capsys):
    file = tmp_path / "file.txt"
    file.write_text("x")
    assert main(["assets", "--out", str(file)]) == 2
    assert "is a file: expected a folder" in capsys.readouterr().err


def test_a_kind_asked_zero_times_is_neither_written_nor_touched(tmp_path, capsys):
    out = tmp_path / "set"
    assert main(["assets", "--out", str(out), "--num-trunks", "1", "--num-backgrounds", "0",
                 "--num-distractors", "1", "--quiet"]) == 0
    assert sorted(p.name for p in out.iterdir()) == ["distractors", "foregrounds"]  # no empty backgrounds/
    assert "wrote 1 trunks to" in capsys.readouterr().out
    # Backgrounds for one's own cutouts: the existing trunks stay as they are, no --overwrite needed.
    trunk = (out / "foregrounds/trunk/trunk_000.png").read_bytes()
    assert main(["assets", "--out", str(out), "--num-trunks", "0", "--num-backgrounds", "1",
                 "--num-distractors", "0", "--seed", "4", "--quiet"]) == 0
    assert (out / "foregrounds/trunk/trunk_000.png").read_bytes() == trunk
    assert [p.name for p in _visible(out / "backgrounds")] == ["forest_000.jpg"]


def test_a_failing_asset_leaves_no_folder_behind(tmp_path, monkeypatch, capsys):
    def broken(recipe):
        raise ValueError("cannot draw this distractor")

    monkeypatch.setattr(assets, "render_distractor", broken)
    out = tmp_path / "new" / "set"
    assert main(["assets", "--out", str(out), "--num-trunks", "1", "--num-backgrounds", "0",
                 "--num-distractors", "1", "--quiet"]) == 2
    assert "cannot draw this distractor" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_interrupted_run_leaves_no_partial_set(tmp_path, monkeypatch):
    calls = []
    real = fileio.write_image_atomic

    def flaky(path, image, params=None):
        calls.append(path)
        if len(calls) == 2:
            raise KeyboardInterrupt
        real(path, image, params)

    monkeypatch.setattr(fileio, "write_image_atomic", flaky)
    out = tmp_path / "set"
    assert _run_assets(out) == 130
    assert not out.exists()  # nothing staged remains, nor the folders the run created
    out.mkdir()
    (out / "keep.txt").write_text("mine")
    calls.clear()
    assert _run_assets(out) == 130
    assert [p.name for p in out.iterdir()] == ["keep.txt"]  # a folder that was there stays


def test_write_assets_is_the_command_from_python(tmp_path, capsys):
    from synthgen.assets.write import write_assets

    counts = write_assets(tmp_path / "py", seed=2, trunks=1, backgrounds=0, distractors=0, quiet=True)
    assert counts == {"trunks": 1, "backgrounds": 0, "distractors": 0} and capsys.readouterr().out == ""
    assert main(["assets", "--out", str(tmp_path / "cli"), "--seed", "2", "--num-trunks", "1", "--num-backgrounds",
                 "0", "--num-distractors", "0", "--quiet"]) == 0
    name = "foregrounds/trunk/trunk_000.png"
    assert (tmp_path / "py" / name).read_bytes() == (tmp_path / "cli" / name).read_bytes()
    assert not (tmp_path / "py" / "backgrounds").exists()
    with pytest.raises(ValueError, match="--seed -1: expected an integer >= 0"):
        write_assets(tmp_path / "x", seed=-1)
