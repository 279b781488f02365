"""synthgen generate and merge end to end: files, determinism, resume, merge, bad input.

Inputs are drawn here: RGBA cutouts in two categories, backgrounds of odd sizes, distractors.
"""

import json
import logging
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import pytest
from pycocotools.coco import COCO
from pycocotools.cocoeval import COCOeval

import synthgen.generate as generate_module
from synthgen.cli import main
from synthgen.config import GenerateConfig
from synthgen.generate import generate
from synthgen.merge import merge
from synthloc.config import from_dict
from synthloc.masks import decode_segmentation

ROOT = Path(__file__).resolve().parents[2]


def write_cutout(path, rng, h, w, hole=False):
    alpha = np.zeros((4 * h, 4 * w), np.uint8)
    polygon = np.array([[w * 1.2, 0], [w * 2.8, 0], [w * 3.8, 4 * h - 1], [w * 0.2, 4 * h - 1]], np.int32)
    cv2.fillPoly(alpha, [polygon], 255)
    if hole:
        cv2.circle(alpha, (2 * w, 2 * h), w, 0, -1)
    bgra = np.zeros((h, w, 4), np.uint8)
    bgra[:, :, 3] = cv2.resize(alpha, (w, h), interpolation=cv2.INTER_AREA)
    bgra[:, :, :3] = (rng.random((h, w, 3)) * 100 + 50).astype(np.uint8)
    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), bgra)


def write_inputs(root):
    """foregrounds/{post,trunk}/*.png, backgrounds/*.{jpg,png} of odd sizes, distractors/*.png."""
    rng = np.random.default_rng(0)
    for name, count in (("trunk", 3), ("post", 2)):
        for i in range(count):
            write_cutout(root / "fg" / name / f"{name}{i}.png", rng, int(rng.integers(30, 80)),
                         int(rng.integers(8, 24)), hole=(name == "post" and i == 0))
    (root / "bg").mkdir()
    for i, (w, h) in enumerate(((91, 67), (40, 130), (150, 97))):
        texture = cv2.GaussianBlur((rng.random((h, w, 3)) * 255).astype(np.uint8), (0, 0), 2)
        cv2.imwrite(str(root / "bg" / f"bg{i}.{'jpg' if i % 2 else 'png'}"), texture)
    for i in range(2):
        write_cutout(root / "dis" / f"d{i}.png", rng, 30, 30, hole=True)
    return root


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    return write_inputs(tmp_path_factory.mktemp("inputs"))


def small_config(**overrides):
    data = {"num_images": 12, "size": [64, 48], "save_masks": True,
            "objects": {"max_count": 4, "negative_fraction": 0.25},
            "annotation": {"min_visible_px": 8, "min_visible_fraction": 0.1},
            "splits": {"fractions": {"train": 0.75, "val": 0.25}}}
    data.update(overrides)
    return from_dict(GenerateConfig, data)


def run(inputs, out, config=None, **options):
    return generate(config or small_config(), inputs / "fg", inputs / "bg", out, inputs / "dis", **options)


def tree(folder):
    """Every file below a folder (hidden state included) -> bytes."""
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def assert_same_tree(a, b):
    ta, tb = tree(a), tree(b)
    assert sorted(ta) == sorted(tb)
    for name in ta:
        assert ta[name] == tb[name], name


# ------------------------------------------------------------------------------ determinism
def test_workers_and_shards_are_byte_identical_and_merge_equals_one_run(inputs, tmp_path):
    run(inputs, tmp_path / "one")
    run(inputs, tmp_path / "two_workers", workers=2)
    assert_same_tree(tmp_path / "one", tmp_path / "two_workers")
    shards = []
    for k in (1, 2, 3):
        shards.append(tmp_path / f"shard{k}")
        run(inputs, shards[-1], shard=(k, 3), workers=2 if k == 2 else 1)
    first = json.loads((shards[0] / "annotations.json").read_text())
    assert [im["id"] for im in first["images"]] == [1, 4, 7, 10]  # indices 0, 3, 6, 9: ids of the full run
    merge(shards, tmp_path / "merged")
    assert_same_tree(tmp_path / "one", tmp_path / "merged")
    # A partial merge is a shard set too: merged with the rest, it gives the run.
    merge(shards[:2], tmp_path / "first_two", partial=True)
    merge([shards[2], tmp_path / "first_two"], tmp_path / "merged_later")
    assert_same_tree(tmp_path / "one", tmp_path / "merged_later")


def test_one_worker_writes_a_few_images_behind_within_a_memory_bound():
    for size, stereo, expected in (((512, 512), False, 4), ((960, 600), True, 2), ((1982, 1218), True, 1)):
        config = from_dict(GenerateConfig, {"size": list(size), "stereo": stereo})
        ahead = generate_module.write_ahead(config)
        assert ahead == expected
        assert ahead == 1 or ahead * size[0] * size[1] * (3 + 7 * stereo) <= generate_module.WRITE_AHEAD_BYTES


def test_workers_are_capped_at_the_cpus_available(inputs, tmp_path, monkeypatch, caplog):
    monkeypatch.setattr(generate_module, "available_cpus", lambda: 1)
    pools = []
    original = generate_module._run

    def recording(indices, context, workers):
        pools.append(workers)
        return original(indices, context, workers)

    monkeypatch.setattr(generate_module, "_run", recording)
    with caplog.at_level(logging.WARNING, logger="synthgen.generate"):
        run(inputs, tmp_path / "capped", config=small_config(num_images=3), workers=8)
    assert pools == [1]
    assert "--workers 8: 1 CPU(s) available, using 1 worker(s)" in caplog.text


def test_resume_continues_an_interrupted_run_identically(inputs, tmp_path):
    run(inputs, tmp_path / "whole")
    out = tmp_path / "partial"
    run(inputs, out)
    # What a kill leaves behind: some images without records, half-written temporaries, no COCO files.
    for name in ("000004", "000009", "000011"):
        (out / ".synthgen" / "records" / f"{name}.json").unlink()
    (out / "images" / "000009.png").unlink()
    (out / "images" / ".000004.png.k3x9q2ab.tmp.png").write_bytes(b"partial")
    for path in out.glob("annotations*.json"):
        path.unlink()
    summary = run(inputs, out, resume=True)
    assert summary["made"] == 3
    assert_same_tree(tmp_path / "whole", out)


def test_resume_after_a_real_kill(inputs, tmp_path):
    args = [sys.executable, "-m", "synthgen", "generate", "--foregrounds", str(inputs / "fg"),
            "--backgrounds", str(inputs / "bg"), "--distractors", str(inputs / "dis"),
            "--num-images", "150", "--size", "96x72", "--max-objects", "6", "--quiet"]
    reference = subprocess.run(args + ["--out", str(tmp_path / "reference")], cwd=ROOT, capture_output=True)
    assert reference.returncode == 0, reference.stderr
    process = subprocess.Popen(args + ["--out", str(tmp_path / "killed")], cwd=ROOT)
    records = tmp_path / "killed" / ".synthgen" / "records"
    deadline = time.monotonic() + 60
    while process.poll() is None and time.monotonic() < deadline:
        if records.is_dir() and len(os.listdir(records)) >= 10:
            process.send_signal(signal.SIGKILL)
            break
        time.sleep(0.02)
    process.wait()
    assert process.returncode == -signal.SIGKILL  # killed mid-run, not finished
    resumed = subprocess.run(args + ["--out", str(tmp_path / "killed"), "--resume"], cwd=ROOT,
                             capture_output=True, text=True)
    assert resumed.returncode == 0, resumed.stderr
    assert_same_tree(tmp_path / "reference", tmp_path / "killed")


def _generate_command(inputs, out, *extra):
    return [sys.executable, "-m", "synthgen", "generate", "--foregrounds", str(inputs / "fg"), "--backgrounds",
            str(inputs / "bg"), "--out", str(out), "--size", "64x48", "--quiet", *extra]


def test_two_runs_started_on_one_new_out(inputs, tmp_path):
    """Issue 20 item 1, two real processes with different seeds: one writes OUT, the other is refused
    (exit 2, one line); OUT is exactly the winner's run, not a mix of both."""
    out = tmp_path / "out"
    runs = {seed: subprocess.Popen(_generate_command(inputs, out, "--num-images", "20", "--seed", str(seed)),
                                   cwd=ROOT, stderr=subprocess.PIPE, text=True) for seed in (1, 2)}
    results = {seed: (p.wait(timeout=300), p.stderr.read()) for seed, p in runs.items()}
    assert sorted(code for code, _ in results.values()) == [0, 2], results
    (winner,) = [seed for seed, (code, _) in results.items() if code == 0]
    (err,) = [err for code, err in results.values() if code == 2]
    assert len(err.strip().splitlines()) == 1
    assert f"--out {out} is being written by another run (synthgen generate, pid" in err or \
        f"--out {out} already holds files" in err
    reference = subprocess.run(_generate_command(inputs, tmp_path / "reference", "--num-images", "20", "--seed",
                                                 str(winner)), cwd=ROOT, capture_output=True, text=True)
    assert reference.returncode == 0, reference.stderr
    assert_same_tree(tmp_path / "reference", out)


def test_overwrite_while_another_run_writes_out(inputs, tmp_path, capsys):
    """Issue 20 item 2: --overwrite of a folder another generate is writing is refused at once,
    naming the folder and that run; the first run finishes whole."""
    out = tmp_path / "out"
    first = subprocess.Popen(_generate_command(inputs, out, "--num-images", "80"), cwd=ROOT, stderr=subprocess.PIPE,
                             text=True)
    records = out / ".synthgen" / "records"
    deadline = time.monotonic() + 120
    while first.poll() is None and time.monotonic() < deadline and not (records.is_dir() and os.listdir(records)):
        time.sleep(0.01)
    code, _, err = cli(generate_args(inputs, out, "--overwrite"), capsys)
    assert first.wait(timeout=300) == 0, first.stderr.read()
    assert code == 2 and err.count("\n") == 1, err
    assert f"--out {out} is being written by another run (synthgen generate, pid {first.pid}" in err
    assert main(["validate", str(out / "annotations.json"), "--quiet"]) == 0
    assert len(json.loads((out / "annotations.json").read_text())["images"]) == 80
    assert sorted(p.name for p in out.iterdir() if p.name.startswith(".synthloc")) == [".synthloc-outputs.json"]


# ---------------------------------------------------------------------------- output format
def test_output_follows_the_spec_and_round_trips_through_pycocotools(inputs, tmp_path):
    out = tmp_path / "out"
    summary = run(inputs, out, config=small_config(num_images=16))
    data = json.loads((out / "annotations.json").read_text())
    assert summary["images"] == 16 and len(data["images"]) == 16
    assert data["categories"] == [{"id": 1, "name": "post", "supercategory": "post"},
                                  {"id": 2, "name": "trunk", "supercategory": "trunk"}]
    assert data["info"]["config"]["size"] == [64, 48]
    assert [im["file_name"] for im in data["images"]] == [f"{i:06d}.png" for i in range(16)]
    assert len({a["id"] for a in data["annotations"]}) == len(data["annotations"])
    with_objects = {a["image_id"] for a in data["annotations"]}
    assert 0 < len(with_objects) < 16  # negatives are kept, with zero annotations
    assert all(isinstance(a["truncated"], bool) for a in data["annotations"])
    for image in data["images"]:
        assert cv2.imread(str(out / "images" / image["file_name"])).shape == (48, 64, 3)
        ids = cv2.imread(str(out / "masks" / image["file_name"]), cv2.IMREAD_UNCHANGED)
        assert ids.dtype == np.uint16
        for ann in (a for a in data["annotations"] if a["image_id"] == image["id"]):
            assert np.array_equal(decode_segmentation(ann["segmentation"], 48, 64), ids == ann["id"])
    # Splits: disjoint images, together all of them, each file a valid COCO dataset.
    train = json.loads((out / "annotations_train.json").read_text())
    val = json.loads((out / "annotations_val.json").read_text())
    train_ids, val_ids = {im["id"] for im in train["images"]}, {im["id"] for im in val["images"]}
    assert not train_ids & val_ids and train_ids | val_ids == {im["id"] for im in data["images"]}
    assert {a["image_id"] for a in val["annotations"]} <= val_ids
    # Ground truth scored as predictions: AP 1.0 for masks and boxes.
    gt = COCO(str(out / "annotations.json"))
    predictions = [{"image_id": a["image_id"], "category_id": a["category_id"], "bbox": a["bbox"],
                    "segmentation": gt.annToRLE(a), "score": 1.0} for a in gt.dataset["annotations"]]
    for kind in ("segm", "bbox"):
        evaluation = COCOeval(gt, gt.loadRes(predictions), kind)
        evaluation.evaluate()
        evaluation.accumulate()
        evaluation.summarize()
        assert evaluation.stats[0] == pytest.approx(1.0)


def test_jpeg_round_trip_changes_pixels_only(inputs, tmp_path):
    plain = run(inputs, tmp_path / "plain", config=small_config(num_images=6))
    config = small_config(num_images=6, jpeg={"probability": 1.0, "quality_range": [30, 40]})
    run(inputs, tmp_path / "jpeg", config=config)
    run(inputs, tmp_path / "jpeg_again", config=config, workers=2)
    assert_same_tree(tmp_path / "jpeg", tmp_path / "jpeg_again")  # deterministic, whatever the workers
    a = json.loads((tmp_path / "plain" / "annotations.json").read_text())
    b = json.loads((tmp_path / "jpeg" / "annotations.json").read_text())
    assert a["annotations"] == b["annotations"] and plain["images"] == 6  # same layout, same masks
    for image in a["images"]:
        before = cv2.imread(str(tmp_path / "plain" / "images" / image["file_name"])).astype(np.int16)
        after = cv2.imread(str(tmp_path / "jpeg" / "images" / image["file_name"])).astype(np.int16)
        assert 0 < np.abs(after - before).mean() < 20  # compressed, not another picture
    with pytest.raises(ValueError, match=r"jpeg.quality_range.*1 <= low <= high <= 100"):
        small_config(jpeg={"quality_range": [90, 101]})


def test_rle_mask_format_writes_rle_everywhere(inputs, tmp_path):
    run(inputs, tmp_path / "rle", config=small_config(mask_format="rle", num_images=4))
    data = json.loads((tmp_path / "rle" / "annotations.json").read_text())
    assert data["annotations"] and all(isinstance(a["segmentation"]["counts"], str) for a in data["annotations"])


# ----------------------------------------------------------------------------- the CLI
def cli(args, capsys):
    code = main(args)
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def generate_args(inputs, out, *extra):
    return ["generate", "--foregrounds", str(inputs / "fg"), "--backgrounds", str(inputs / "bg"),
            "--out", str(out), "--num-images", "3", "--size", "48x40", "--quiet", *extra]


def test_cli_generates_with_overrides_and_writes_the_resolved_config(inputs, tmp_path, capsys):
    config = tmp_path / "c.yaml"
    config.write_text("placement:\n  mode: uniform\nobjects:\n  max_count: 2\n")
    code, out, err = cli(generate_args(inputs, tmp_path / "o", "--config", str(config), "--max-objects", "3",
                                       "--seed", "5", "--mask-format", "rle", "--split", "a=0.5,b=0.5"), capsys)
    assert code == 0, err
    assert "3 images" in out and "annotations_a.json" in out
    resolved = (tmp_path / "o" / "config.yaml").read_text()
    assert "mode: uniform" in resolved and "max_count: 3" in resolved and "seed: 5" in resolved


def test_an_existing_output_is_left_alone_unless_overwrite(inputs, tmp_path, capsys):
    out = tmp_path / "o"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    code, _, err = cli(generate_args(inputs, out), capsys)
    assert code == 2 and "already holds files: pass --overwrite" in err and str(out) in err
    assert sorted(p.name for p in out.iterdir()) == ["notes.txt"]
    assert cli(generate_args(inputs, out, "--overwrite"), capsys)[0] == 0
    assert (out / "notes.txt").read_text() == "mine" and len(list((out / "images").iterdir())) == 3
    code, _, err = cli(generate_args(inputs, out, "--overwrite", "--num-images", "2"), capsys)
    assert code == 0 and len(list((out / "images").iterdir())) == 2  # the old images are gone
    code, _, err = cli(generate_args(inputs, out, "--resume", "--seed", "9"), capsys)
    assert code == 2 and "--resume" in err and "seed" in err
    # A folder that is no synthgen output keeps its own images/ even with --overwrite.
    theirs = tmp_path / "theirs"
    (theirs / "images").mkdir(parents=True)
    (theirs / "images" / "holiday.jpg").write_bytes(b"jpeg")
    code, _, err = cli(generate_args(inputs, theirs, "--overwrite"), capsys)
    assert code == 2 and "holds images but is no synthgen generate output" in err
    assert (theirs / "images" / "holiday.jpg").read_bytes() == b"jpeg"


def bad_input(root, kind):
    """Make ``root`` hold one kind of bad input; returns (extra CLI args, message regex)."""
    fg, bg = root / "fg", root / "bg"
    if kind == "corrupt background":
        (bg / "broken.jpg").write_bytes(b"\xff\xd8 not really a jpeg")
        return [], r"image .*broken\.jpg cannot be decoded"
    if kind == "corrupt cutout":
        (fg / "trunk" / "broken.png").write_bytes(b"\x89PNG\r\n\x1a\n truncated")
        return [], r"image .*broken\.png cannot be decoded"
    if kind == "cutout without alpha":
        cv2.imwrite(str(fg / "trunk" / "rgb.png"), np.full((20, 10, 3), 90, np.uint8))
        return [], r"cutout .*rgb\.png has no alpha channel \(3 channel\(s\)\): expected an RGBA PNG"
    if kind == "opaque cutout":
        cv2.imwrite(str(fg / "trunk" / "opaque.png"), np.full((20, 10, 4), 255, np.uint8))
        return [], r"cutout .*opaque\.png is fully opaque"
    if kind == "transparent cutout":
        cv2.imwrite(str(fg / "post" / "empty.png"), np.zeros((20, 10, 4), np.uint8))
        return [], r"cutout .*empty\.png is fully transparent"
    if kind == "empty category":
        (fg / "empty").mkdir()
        return [], r"category folder .*empty holds no images"
    if kind == "loose foreground":
        cv2.imwrite(str(fg / "loose.png"), np.zeros((4, 4, 4), np.uint8))
        return [], r"holds images directly \(loose\.png"
    if kind == "empty backgrounds":
        for path in bg.iterdir():
            path.unlink()
        return [], r"backgrounds folder .*bg holds no images"
    if kind == "missing distractors":
        return ["--distractors", str(root / "nowhere")], r"distractors folder .*nowhere does not exist"
    if kind == "missing foregrounds":
        return ["--foregrounds", str(root / "nothing")], r"foregrounds folder .*nothing does not exist"
    if kind == "unknown config key":
        (root / "c.yaml").write_text("placement:\n  mdoe: uniform\n")
        return ["--config", str(root / "c.yaml")], r"c\.yaml: placement\.mdoe: got an unknown key, expected one of the keys"
    if kind == "bad config value":
        (root / "c.yaml").write_text("blending:\n  poisson: lots\n")
        return ["--config", str(root / "c.yaml")], r"c\.yaml: blending\.poisson: got 'lots', expected a number"
    if kind == "missing config":
        return ["--config", str(root / "none.yaml")], r"config file .*none\.yaml does not exist"
    raise AssertionError(kind)


BAD_INPUTS = ["corrupt background", "corrupt cutout", "cutout without alpha", "opaque cutout", "transparent cutout",
              "empty category", "loose foreground", "empty backgrounds", "missing distractors",
              "missing foregrounds", "unknown config key", "bad config value", "missing config"]


@pytest.mark.parametrize("kind", BAD_INPUTS)
def test_bad_input_exits_2_with_one_line_naming_it_and_writes_nothing(tmp_path, capsys, kind):
    root = write_inputs(tmp_path / "in")
    extra, message = bad_input(root, kind)
    out = tmp_path / "out"
    args = generate_args(root, out)
    for flag in ("--foregrounds", "--distractors"):  # a later flag of the same name wins
        if flag in extra:
            args = [a for i, a in enumerate(args) if not (a == flag or (i and args[i - 1] == flag))]
    code, _, err = cli(args + extra, capsys)
    assert code == 2
    assert err.count("\n") == 1 and "Traceback" not in err
    assert re.search(message, err), err
    assert not out.exists()


def awkward_input(root, kind):
    """Make ``root`` hold valid but awkward input; returns extra CLI args."""
    fg, bg, dis = root / "fg", root / "bg", root / "dis"
    if kind == "hidden files":  # macOS resource forks and thumbnail folders are not inputs
        for folder in (fg, fg / "trunk", bg, dis):
            (folder / "._x.png").write_bytes(b"\0\5\26\7 AppleDouble")
        (fg / ".thumbnails").mkdir()
        (fg / ".thumbnails" / "t.png").write_bytes(b"not an image")
        return []
    if kind == "tiny backgrounds":
        for path in bg.iterdir():
            path.unlink()
        for name, (h, w) in (("a.png", (1, 1)), ("b.jpg", (3, 2)), ("c.png", (2, 3))):
            cv2.imwrite(str(bg / name), np.full((h, w, 3), 90, np.uint8))
        return []
    if kind == "extreme cutouts":  # a 3 x 3000 log, a 3000 x 3 pole, a 30:1 distractor, drawn large
        for path, (h, w) in ((fg / "trunk" / "log.png", (3, 3000)), (fg / "post" / "pole.png", (3000, 3)),
                             (dis / "log.png", (40, 1200))):
            bgra = np.full((h, w, 4), 200, np.uint8)
            bgra[0, 0, 3] = 0
            cv2.imwrite(str(path), bgra)
        (root / "c.yaml").write_text("objects:\n  height_mode: pixels\n  height_range: [10, 3000]\n"
                                     "  rotation_deg: 20\ndistractors:\n  height_range: [0.5, 2.0]\n")
        return ["--config", str(root / "c.yaml")]
    raise AssertionError(kind)


@pytest.mark.parametrize("stereo", [[], ["--stereo"]])
@pytest.mark.parametrize("kind", ["hidden files", "tiny backgrounds", "extreme cutouts"])
def test_awkward_but_valid_inputs_give_a_working_run(tmp_path, capsys, kind, stereo):
    root = write_inputs(tmp_path / "in")
    extra = awkward_input(root, kind)
    out = tmp_path / "out"
    code, _, err = cli(generate_args(root, out, "--distractors", str(root / "dis"), "--num-images", "4", *extra,
                                     *stereo), capsys)
    assert code == 0, err
    data = json.loads((out / "annotations.json").read_text())
    assert len(data["images"]) == 4 and (data["annotations"] or stereo)  # 48x40 stereo: objects of a few px
    if kind == "hidden files":  # exactly the run without them
        clean = write_inputs(tmp_path / "clean")
        assert cli(generate_args(clean, tmp_path / "clean_out", "--distractors", str(clean / "dis"),
                                 "--num-images", "4", *stereo), capsys)[0] == 0
        assert_same_tree(tmp_path / "clean_out", out)


@pytest.mark.parametrize("extra, message", [
    (["--size", "64x"], r"--size '64x': expected WIDTHxHEIGHT"),
    (["--size", "0x40"], r"--size '0x40': width and height must be positive"),
    (["--size", "8x8"], r"--size \(size\[0\]\): got 8, expected a value in \[16, 16384\]"),
    (["--split", "train=0.9,val=0.2"], r"--split 'train=0.9,val=0.2': fractions sum to 1.1"),
    (["--split", "train"], r"--split 'train': bad part 'train'"),
    (["--shard", "0/2"], r"--shard '0/2': expected I/N with 1 <= I <= N"),
    (["--shard", "3/2"], r"--shard '3/2'"),
    (["--shard", "one/two"], r"--shard 'one/two': expected I/N with integers"),
    (["--num-images", "0"], r"--num-images \(num_images\): got 0, expected a value in \[1, 1000000\]"),
    (["--num-images", "1000000000000"], r"--num-images \(num_images\): got 1000000000000, expected a value in \[1, 1000000\]"),
    (["--workers", "0"], r"--workers: got 0, expected an integer >= 1"),
    (["--save-masks", "--num-images", "9000"], r"exceed 65535: expected at most 8191 images per run with "
                                                r"--max-objects 8"),
    (["--resume", "--overwrite"], r"--resume and --overwrite"),
])
def test_bad_options_exit_2_naming_the_value(inputs, tmp_path, capsys, extra, message):
    code, _, err = cli(generate_args(inputs, tmp_path / "out") + extra, capsys)
    assert code == 2 and err.count("\n") == 1
    assert re.search(message, err), err
    assert not (tmp_path / "out").exists()


def test_cli_help_has_a_worked_example_and_the_limits(capsys):
    assert main(["generate", "--help"]) == 0
    text = capsys.readouterr().out
    assert "example:\n  synthgen generate --foregrounds" in text
    assert "at most 65535 // K images (8191 with the default 8)" in " ".join(text.split())
    assert main(["merge", "--help"]) == 0
    assert "--partial" in capsys.readouterr().out


# ---------------------------------------------------------------------------------- merge
def test_merge_refuses_what_is_not_shards_of_one_run(inputs, tmp_path, capsys):
    a, b = tmp_path / "a", tmp_path / "b"
    run(inputs, a, shard=(1, 2))
    run(inputs, b, config=small_config(seed=1), shard=(2, 2))
    code, _, err = cli(["merge", str(a), str(b), "--out", str(tmp_path / "m")], capsys)
    assert code == 2 and "come from different runs (seed" in err
    code, _, err = cli(["merge", str(a), str(a), "--out", str(tmp_path / "m")], capsys)
    assert code == 2 and "expected disjoint shards" in err
    (tmp_path / "plain").mkdir()
    code, _, err = cli(["merge", str(a), str(tmp_path / "plain"), "--out", str(tmp_path / "m")], capsys)
    assert code == 2 and "is not a synthgen generate output" in err
    code, _, err = cli(["merge", str(a), "--out", str(a)], capsys)
    assert code == 2 and f"--out {a / 'images'} lies inside the input folder {a}" in err
    next((a / ".synthgen" / "records").iterdir()).unlink()
    code, _, err = cli(["merge", str(a), "--out", str(tmp_path / "m")], capsys)
    assert code == 2 and "is incomplete" in err and "--resume" in err
    assert not (tmp_path / "m").exists()


def test_merge_of_some_shards_is_refused_unless_partial(inputs, tmp_path, capsys):
    a = tmp_path / "a"
    run(inputs, a, shard=(2, 3))
    code, _, err = cli(["merge", str(a), "--out", str(tmp_path / "m"), "--quiet"], capsys)
    assert code == 2 and err.count("\n") == 1
    assert "4 of the run's 12 images are in the inputs; missing: shards 1/3, 3/3" in err and "--partial" in err
    assert not (tmp_path / "m").exists()
    code, _, err = cli(["merge", str(a), "--out", str(tmp_path / "m"), "--partial", "--quiet"], capsys)
    assert code == 0, err
    assert "WARNING" in err and "missing: shards 1/3, 3/3" in err
    data = json.loads((tmp_path / "m" / "annotations.json").read_text())
    assert [im["id"] for im in data["images"]] == [2, 5, 8, 11]
    b = tmp_path / "b"
    run(inputs, b, shard=(1, 6))  # shards of different N: the missing images are named
    code, _, err = cli(["merge", str(a), str(b), "--out", str(tmp_path / "m2"), "--quiet"], capsys)
    assert code == 2 and "6 of the run's 12 images are in the inputs; missing: images 2, 3, 5, 8, 9, ..." in err


def test_outputs_of_another_synthgen_version_are_refused_naming_the_settings(inputs, tmp_path, capsys):
    a, b = tmp_path / "a", tmp_path / "b"
    run(inputs, a, shard=(1, 2))
    run(inputs, b, shard=(2, 2))
    manifest_path = a / ".synthgen" / "manifest.json"
    manifest = json.loads(manifest_path.read_text())
    for section in ("camera", "scene"):  # what a config of a version before --stereo lacked
        del manifest["config"][section]
    del manifest["config"]["objects"]["size_m"]
    manifest["config"]["placement"]["retired_knob"] = 1
    manifest_path.write_text(json.dumps(manifest))
    with pytest.raises(ValueError, match=re.escape(
            "was made by another synthgen version (its config has no objects.size_m, camera, scene; it has "
            "placement.retired_knob, unknown to this version): it cannot be continued")):
        run(inputs, a, shard=(1, 2), resume=True)
    code, _, err = cli(["merge", str(a), str(b), "--out", str(tmp_path / "m")], capsys)
    assert code == 2 and "were made by different synthgen versions (only one of their configs has" in err
    assert "camera, scene" in err
