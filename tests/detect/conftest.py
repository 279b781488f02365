"""Tiny data and tiny trained models shared by the detect tests (session-scoped, CPU, seconds).

``tiny_coco`` writes a handful of 96 x 72 images with textured vertical "trunks" and their exact
masks (through synthloc.coco), plus a negative image, as train/val COCO files in one folder.
``tiny_run`` trains a Mask R-CNN (resnet18 FPN, from scratch) on it once for the tests of
evaluation, prediction, resume and export.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import pytest

from synthloc.coco import annotation_from_mask, categories_from_names, new_dataset
from synthloc.config import from_dict

WIDTH, HEIGHT = 96, 72
TINY = {
    "model": {"name": "maskrcnn", "backbone": "resnet18", "weights": "none", "image_size": 96,
              "proposals_train": 200, "proposals_test": 100, "roi_samples_per_image": 64},
    "data": {"batch_size": 2, "workers": 0, "augment": {"scale_range": [1.0, 1.0], "photometric_prob": 0.0}},
    "optim": {"lr": 0.01, "warmup_iters": 5, "schedule": "constant"},
    "train": {"epochs": 1, "device": "cpu", "seed": 0},
}


def tiny_config(**sections):
    """A ``DetectConfig`` for tiny CPU runs; ``sections`` update TINY's sections."""
    from detect.config import DetectConfig

    data = {k: dict(v) for k, v in TINY.items()}
    for section, values in sections.items():
        data[section].update(values)
    return from_dict(DetectConfig, data)


def draw_scene(rng: np.random.Generator, num_trunks: int) -> tuple[np.ndarray, list[np.ndarray]]:
    """A (H, W, 3) uint8 BGR forest-ish image and the visible mask of each trunk, back to front."""
    base = rng.integers(60, 140, size=3)
    image = np.clip(base + rng.normal(0, 18, (HEIGHT, WIDTH, 3)), 0, 255).astype(np.uint8)
    image = cv2.GaussianBlur(image, (5, 5), 0)
    masks: list[np.ndarray] = []
    lefts = rng.choice(np.arange(4, WIDTH - 24, 6), size=num_trunks, replace=False)
    for x0 in lefts:
        width = int(rng.integers(10, 18))
        top, bottom = int(rng.integers(0, 20)), int(rng.integers(HEIGHT - 6, HEIGHT + 1))
        taper = int(rng.integers(0, 3))
        polygon = np.array([[x0 + taper, top], [x0 + width - taper, top], [x0 + width, bottom],
                            [x0, bottom]], dtype=np.int32)
        mask = np.zeros((HEIGHT, WIDTH), dtype=np.uint8)
        cv2.fillPoly(mask, [polygon], 1)
        mask = mask.astype(bool)
        bark = rng.integers(25, 70) + rng.normal(0, 12, (HEIGHT, WIDTH))
        bark += 10 * np.sin(np.arange(WIDTH) * 1.3)[None, :]  # vertical bark furrows
        colour = np.stack([bark * 0.55, bark * 0.8, bark * 1.0], axis=2)
        image[mask] = np.clip(colour[mask], 0, 255).astype(np.uint8)
        for earlier in masks:
            earlier &= ~mask  # occlusion: only visible pixels stay in earlier masks
        masks.append(mask)
    return image, masks


def write_tiny_coco(root: Path, num_images: int, seed: int, name: str, negatives: int = 1,
                    category: str = "trunk") -> Path:
    """Write ``root/images/<name>_<i>.png`` and ``root/<name>.json``; returns the JSON path."""
    rng = np.random.default_rng(seed)
    (root / "images").mkdir(parents=True, exist_ok=True)
    dataset = new_dataset(categories_from_names([category]))
    ann_id = 1
    for i in range(num_images):
        count = 0 if i >= num_images - negatives else int(rng.integers(1, 4))
        image, masks = draw_scene(rng, count)
        file_name = f"{name}_{i:02d}.png"
        cv2.imwrite(str(root / "images" / file_name), image)
        image_id = i + 1
        dataset["images"].append({"id": image_id, "file_name": file_name, "width": WIDTH, "height": HEIGHT})
        for mask in masks:
            if mask.sum() < 20:
                continue
            dataset["annotations"].append(annotation_from_mask(
                mask, annotation_id=ann_id, image_id=image_id, category_id=1,
                mask_format="rle" if ann_id % 2 else "polygon"))
            ann_id += 1
    path = root / f"{name}.json"
    path.write_text(json.dumps(dataset))
    return path


@dataclass(frozen=True)
class TinyCoco:
    root: Path
    train: Path
    val: Path


@pytest.fixture(scope="session")
def tiny_coco(tmp_path_factory) -> TinyCoco:
    root = tmp_path_factory.mktemp("tiny_coco")
    return TinyCoco(root, write_tiny_coco(root, 6, seed=1, name="train"),
                    write_tiny_coco(root, 3, seed=2, name="val"))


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
