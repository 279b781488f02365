"""detect's recipes: mixed training at stated shares, pre-training then fine-tuning, pseudo-labels."""

import json
import shutil
from collections import Counter

import numpy as np
import pytest
import yaml

from detect.checkpoint import load_checkpoint
from detect.data import CocoDetection
from detect.sampling import ShareSampler
from synthloc.boxes import mask_bbox_xywh
from synthloc.coco import load_dataset
from synthloc.masks import decode_segmentation

# A fast model for the runs below: RetinaNet would have no masks to pseudo-label, so resnet18 Mask R-CNN.
TINY_FLAGS = ["--device", "cpu", "--workers", "0", "--image-size", "96", "--backbone", "resnet18", "--weights", "none",
              "--batch-size", "2", "--set", "model.proposals_train=50", "--set", "model.roi_samples_per_image=16",
              "--quiet"]


def test_shares_set_each_files_part_of_an_epoch_whatever_its_size():
    sampler = ShareSampler([10, 300], [0.5, 0.5], seed=3)
    indices = list(sampler)
    assert len(indices) == len(sampler) == 310
    real = [i for i in indices if i < 10]
    assert len(real) == 155 and set(Counter(real).values()) <= {15, 16}  # every photo as often, ~15 times
    assert len({i for i in indices if i >= 10}) == 155  # the synthetic part is covered in part, without repeats
    assert list(ShareSampler([10, 300], [0.5, 0.5], seed=3)) == indices  # (seed, epoch) fix the order
    sampler.set_epoch(1)
    assert list(sampler) != indices
    halves = [list(ShareSampler([10, 300], [1, 3], seed=3, num_replicas=2, rank=r)) for r in (0, 1)]
    assert len(halves[0]) == len(halves[1]) == 155 and sum(i < 10 for i in halves[0] + halves[1]) == 78  # 1/4 of 310
    with pytest.raises(ValueError, match="2 shares for 3 --train files"):
        ShareSampler([1, 2, 3], [1, 1])


def test_train_share_trains_and_is_one_per_file(detect_cli, tiny_coco, tmp_path):
    code, _, err = detect_cli("train", "--train", tiny_coco.train, tiny_coco.val, "--train-share", "0.8", "0.2",
                              "--out", tmp_path / "run", "--epochs", "1", *TINY_FLAGS)
    assert code == 0, err
    assert yaml.safe_load((tmp_path / "run" / "config.yaml").read_text())["data"]["train_shares"] == [0.8, 0.2]
    code, _, err = detect_cli("train", "--train", tiny_coco.train, "--train-share", "0.8", "0.2",
                              "--out", tmp_path / "other", *TINY_FLAGS)
    assert code == 2 and "2 shares for 1 --train files" in err


def test_pretrain_then_finetune_in_one_run_folder(detect_cli, tiny_coco, tmp_path):
    run = tmp_path / "run"
    args = ["train", "--pretrain", tiny_coco.train, "--pretrain-epochs", "1", "--train", tiny_coco.val, "--epochs", "1",
            "--out", run, *TINY_FLAGS]
    code, _, err = detect_cli(*args)
    assert code == 0, err
    phases = yaml.safe_load((run / "phases.yaml").read_text())
    assert phases["pretrain"]["epochs"] == 1 and phases["finetune"]["train"] == [str(tiny_coco.val)]
    pre, fine = load_checkpoint(run / "pretrain" / "last.pt"), load_checkpoint(run / "last.pt")
    assert pre["epoch"] == 1 and fine["epoch"] == 1 and (run / "best.pt").is_file()
    assert fine["config"]["model"]["weights"] == str(run / "pretrain" / "last.pt")  # phase 2 started from phase 1
    code, _, err = detect_cli(*args)
    assert code == 2 and "already holds a pre-training run" in err and "--resume" in err
    code, _, err = detect_cli(*args[:4], "2", *args[5:], "--resume")  # another --pretrain-epochs
    assert code == 2 and "records other phases" in err
    # A run stopped after phase 1 (phase 2's files gone): --resume trains phase 2 only.
    for name in ("last.pt", "best.pt", "config.yaml"):
        (run / name).unlink()
    code, _, err = detect_cli(*args, "--resume")
    assert code == 0, err
    assert load_checkpoint(run / "pretrain" / "last.pt")["history"] == pre["history"]
    assert load_checkpoint(run / "last.pt")["epoch"] == 1
    code, _, err = detect_cli("train", "--train", tiny_coco.val, "--pretrain-epochs", "1", "--out", tmp_path / "x",
                              *TINY_FLAGS)
    assert code == 2 and "without --pretrain" in err


def test_pseudo_labels_are_the_confident_masks_as_a_training_set(detect_cli, tiny_run, tmp_path):
    photos = tmp_path / "photos"
    shutil.copytree(tiny_run.data.images, photos / "images")
    out = photos / "pseudo.json"
    code, stdout, err = detect_cli("pseudo-label", "--checkpoint", tiny_run.dir / "last.pt", "--images",
                                   photos / "images", "--out", out, "--min-score", "0", "--min-area", "20",
                                   "--device", "cpu", "--workers", "0", "--quiet")
    assert code == 0, err
    data = load_dataset(out)  # a valid COCO file whose images resolve (images/ beside it)
    assert data["images"] and data["annotations"] and "pseudo-labels on" in stdout
    by_id = {im["id"]: im for im in data["images"]}
    for ann in data["annotations"]:
        image = by_id[ann["image_id"]]
        mask = decode_segmentation(ann["segmentation"], image["height"], image["width"])
        assert ann["bbox"] == mask_bbox_xywh(mask) and ann["area"] == int(np.count_nonzero(mask)) >= 20
    student_set = CocoDetection(out)  # what detect train --train reads: every image found, every mask decoded
    assert len(student_set) == len(data["images"]) and student_set[0][1]["masks"].shape[0] >= 1
    code, _, err = detect_cli("pseudo-label", "--checkpoint", tiny_run.dir / "last.pt", "--images", photos / "images",
                              "--out", tmp_path / "elsewhere" / "p.json", "--device", "cpu", "--workers", "0")
    assert code == 2 and "write the pseudo-labels beside the images folder" in err
    code, _, err = detect_cli("pseudo-label", "--checkpoint", tiny_run.dir / "last.pt", "--images", photos / "images",
                              "--out", photos / "none.json", "--min-score", "1", "--device", "cpu", "--workers", "0")
    assert code == 2 and "no pseudo-labels written" in err and not (photos / "none.json").exists()
    assert json.loads(out.read_text())["info"]["min_score"] == 0
