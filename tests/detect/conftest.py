"""Tiny data and tiny trained models shared by the detect tests (session-scoped, CPU, seconds).

``tiny_coco`` makes a 9-image 128 x 96 dataset with ``synthgen assets`` and ``synthgen generate``
(train/val splits, at least one negative image in train). ``tiny_run`` trains a Mask R-CNN
(resnet18 FPN, from scratch) on it once for the tests of evaluation, prediction, resume and export;
``tiny_lite_run`` the same on a pretrained EfficientNet-Lite0, and ``any_run`` is each in turn.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import pytest
import yaml

from synthloc.config import from_dict

WIDTH, HEIGHT = 128, 96
TINY = {
    "model": {"name": "maskrcnn", "backbone": "resnet18", "weights": "none", "image_size": 128,
              # score 0: a barely trained model still returns detections for predict/export to check
              "score_threshold": 0.0, "proposals_train": 200, "proposals_test": 100,
              "roi_samples_per_image": 64},
    "data": {"batch_size": 2, "workers": 0, "augment": {"scale_range": [1.0, 1.0], "photometric_prob": 0.0}},
    "optim": {"lr": 0.01, "warmup_iters": 5, "schedule": "constant"},
    "train": {"epochs": 1, "device": "cpu", "seed": 0},
}
SYNTHGEN = {
    "num_images": 9,
    "size": [WIDTH, HEIGHT],
    "objects": {"min_count": 1, "max_count": 3, "negative_fraction": 0.2, "height_range": [0.6, 1.0]},
    "annotation": {"min_visible_px": 40},
    "blending": {"poisson": 0.0},
    "splits": {"fractions": {"train": 0.67, "val": 0.33}},
}


def tiny_config(**sections):
    """A ``DetectConfig`` for tiny CPU runs; ``sections`` update TINY's sections."""
    from detect.config import DetectConfig

    data = {k: dict(v) for k, v in TINY.items()}
    for section, values in sections.items():
        data[section].update(values)
    return from_dict(DetectConfig, data)


@dataclass(frozen=True)
class TinyCoco:
    root: Path  # synthgen's output folder (images/ inside)
    train: Path
    val: Path

    @property
    def images(self) -> Path:
        return self.root / "images"

    def file_names(self, split: str) -> list[str]:
        path = self.train if split == "train" else self.val
        return [im["file_name"] for im in json.loads(path.read_text())["images"]]


def _negatives(path: Path) -> int:
    data = json.loads(path.read_text())
    annotated = {a["image_id"] for a in data["annotations"]}
    return sum(1 for im in data["images"] if im["id"] not in annotated)


@pytest.fixture(scope="session")
def tiny_coco(tmp_path_factory) -> TinyCoco:
    from synthgen.cli import main as synthgen

    root = tmp_path_factory.mktemp("synthgen")
    assert synthgen(["assets", "--out", str(root / "assets"), "--seed", "0", "--quiet"]) == 0
    (root / "config.yaml").write_text(yaml.safe_dump(SYNTHGEN))
    for seed in range(10):  # the first seed whose split has a negative and objects to find
        out = root / f"data_{seed}"
        assert synthgen(["generate", "--foregrounds", str(root / "assets" / "foregrounds"),
                         "--backgrounds", str(root / "assets" / "backgrounds"),
                         "--distractors", str(root / "assets" / "distractors"), "--out", str(out),
                         "--config", str(root / "config.yaml"), "--seed", str(seed), "--quiet"]) == 0
        data = TinyCoco(out, out / "annotations_train.json", out / "annotations_val.json")
        val = json.loads(data.val.read_text())
        if _negatives(data.train) >= 1 and len(val["annotations"]) >= 2 and _negatives(data.train) <= 2:
            return data
    raise AssertionError("synthgen made no split with a negative training image in 10 seeds")


@dataclass(frozen=True)
class TinyRun:
    dir: Path
    data: TinyCoco
    result: object


@pytest.fixture(scope="session")
def tiny_run(tiny_coco, tmp_path_factory) -> TinyRun:
    """A 2-epoch Mask R-CNN resnet18 run on tiny_coco (validation included)."""
    from detect.train import train

    out = tmp_path_factory.mktemp("run") / "maskrcnn"
    result = train(tiny_config(train={"epochs": 2}), train_path=tiny_coco.train, val_path=tiny_coco.val,
                   out_dir=out, quiet=True)
    return TinyRun(out, tiny_coco, result)


@pytest.fixture(scope="session")
def tiny_lite_run(tiny_coco, tmp_path_factory) -> TinyRun:
    """tiny_run's 2 epochs on EfficientNet-Lite0 from its ImageNet weights (``--weights DEFAULT``)."""
    from detect.train import train

    out = tmp_path_factory.mktemp("run") / "maskrcnn_lite0"
    cfg = tiny_config(model={"backbone": "efficientnet_lite0", "weights": "DEFAULT"}, train={"epochs": 2})
    result = train(cfg, train_path=tiny_coco.train, val_path=tiny_coco.val, out_dir=out, quiet=True)
    return TinyRun(out, tiny_coco, result)


@pytest.fixture(params=["tiny_run", "tiny_lite_run"])
def any_run(request) -> TinyRun:
    """Each tiny trained run in turn (resnet18 from scratch, pretrained EfficientNet-Lite0)."""
    return request.getfixturevalue(request.param)


def run_detect(argv, capsys) -> tuple[int, str, str]:
    """Run ``detect`` in-process; returns (exit code, stdout, stderr)."""
    from detect.cli import main

    code = main([str(a) for a in argv])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


@pytest.fixture
def detect_cli(capsys):
    return lambda *argv: run_detect(argv, capsys)


@pytest.fixture(scope="session")
def make_config():
    """``tiny_config`` as a fixture (test modules cannot import conftest under importlib mode)."""
    return tiny_config
