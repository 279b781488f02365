"""detect train: the run folder, every model for an epoch, exact resume, Ctrl-C, DDP."""

import csv
import json
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import torch
import yaml

import detect.train as train_module
from detect.checkpoint import load_checkpoint
from detect.config import DetectConfig
from detect.train import train
from synthloc.config import from_dict, to_dict

ROOT = Path(__file__).resolve().parents[2]
# The runs below check the training loop, not what it learns: they work at 64 px (tiny_coco is 128 x 96).
FAST = {"name": "retinanet", "backbone": "mobilenet_v3_large", "image_size": 64}


def test_run_folder_holds_everything(tiny_run, make_config):
    run = tiny_run.dir
    for name in ("config.yaml", "last.pt", "best.pt", "metrics.csv", "metrics.json", "curves.png"):
        assert (run / name).is_file(), name
    cfg = from_dict(DetectConfig, yaml.safe_load((run / "config.yaml").read_text()))
    assert cfg == make_config(train={"epochs": 2})
    rows = list(csv.DictReader((run / "metrics.csv").open()))
    assert [r["epoch"] for r in rows] == ["1", "2"]
    assert {"loss", "loss_mask", "bbox_AP", "segm_AP", "lr", "time_s"} <= set(rows[0])
    assert json.loads((run / "metrics.json").read_text())["epochs"][1]["epoch"] == 2
    assert (run / "curves.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    last = load_checkpoint(run / "last.pt")  # weights_only=True inside
    assert last["epoch"] == 2 and last["step_in_epoch"] == 0
    assert last["categories"] == [{"id": 1, "name": "trunk"}]
    assert last["model_spec"]["name"] == "maskrcnn" and last["model_spec"]["num_classes"] == 2
    assert {"optimizer", "scheduler", "scaler", "config", "history", "best"} <= set(last)
    best = load_checkpoint(run / "best.pt")
    assert best["epoch"] == tiny_run.result.best_epoch


@pytest.mark.parametrize("name,backbone,weights", [
    ("maskrcnn_v2", "mobilenet_v3_large", "none"), ("retinanet", "resnet18", "none"),
    ("retinanet_v2", "mobilenet_v3_large", "none"), ("maskrcnn_v2", "efficientnet_lite0", "DEFAULT"),
    ("retinanet_v2", "efficientnet_lite0", "none")])
def test_one_epoch_runs_for_every_model(tiny_coco, tmp_path, make_config, name, backbone, weights):
    # maskrcnn itself is the tiny_run (resnet18) and tiny_lite_run (efficientnet_lite0) fixtures' model.
    cfg = make_config(model={"name": name, "backbone": backbone, "weights": weights, "image_size": 64})
    result = train(cfg, train_path=tiny_coco.train, val_path=tiny_coco.val, out_dir=tmp_path / name, quiet=True)
    row = result.history[0]
    assert result.epochs == 1 and row["epoch"] == 1 and row["loss"] > 0
    assert 0.0 <= row["bbox_AP"] <= 1.0
    assert ("segm_AP" in row) == name.startswith("maskrcnn")
    assert (tmp_path / name / "best.pt").is_file()


def _interrupt_after(steps: int, monkeypatch):
    real = train_module.train_steps

    def interrupted(*args, **kwargs):
        for i, losses in enumerate(real(*args, **kwargs)):
            yield losses
            if i + 1 == steps:
                raise KeyboardInterrupt

    monkeypatch.setattr(train_module, "train_steps", interrupted)


def test_resume_after_ctrl_c_continues_exactly(tiny_coco, tmp_path, make_config, monkeypatch):
    cfg = make_config(model=FAST, train={"epochs": 2})
    straight = train(cfg, train_path=tiny_coco.train, out_dir=tmp_path / "straight", quiet=True)

    with monkeypatch.context() as patch:
        _interrupt_after(2, patch)
        with pytest.raises(KeyboardInterrupt):
            train(cfg, train_path=tiny_coco.train, out_dir=tmp_path / "resumed", quiet=True)
    saved = load_checkpoint(tmp_path / "resumed" / "last.pt")
    assert (saved["epoch"], saved["step_in_epoch"]) == (0, 2)

    run = train_module._Run(cfg, train_module.distributed.World(), torch.device("cpu"), [tiny_coco.train],
                            tmp_path / "resumed", None, True, True)
    assert (run.epoch, run.step_in_epoch) == (0, 2)
    _assert_same_state(run.optimizer.state_dict(), saved["optimizer"])
    assert run.scheduler.last_epoch == saved["scheduler"]["last_epoch"] == 2
    resumed = run.run()

    assert [r["epoch"] for r in resumed.history] == [1, 2]
    final = load_checkpoint(tmp_path / "resumed" / "last.pt")
    reference = load_checkpoint(tmp_path / "straight" / "last.pt")
    _assert_same_state(final["model"], reference["model"])
    _assert_same_state(final["optimizer"], reference["optimizer"])
    assert straight.epochs == resumed.epochs == 2


def test_a_real_ctrl_c_in_the_middle_of_a_batch_resumes_exactly(tiny_coco, tmp_path, make_config, monkeypatch):
    """SIGINT while a batch's forward pass is half done (its BatchNorm statistics already
    updated): the batch still finishes, last.pt is the state after it, and the resumed run ends
    with the uninterrupted run's parameters, BatchNorm buffers (num_batches_tracked included),
    optimizer state and metrics row."""
    import signal

    from torchvision.models.detection.retinanet import RetinaNetHead

    cfg = make_config(model=FAST, data={"batch_size": 1}, train={"epochs": 1})
    straight = train(cfg, train_path=tiny_coco.train, out_dir=tmp_path / "straight", quiet=True)
    real, calls = RetinaNetHead.forward, []

    def forward(self, *args, **kwargs):  # runs after the backbone, inside the third batch
        calls.append(1)
        if len(calls) == 3:
            os.kill(os.getpid(), signal.SIGINT)
        return real(self, *args, **kwargs)

    with monkeypatch.context() as patch:
        patch.setattr(RetinaNetHead, "forward", forward)
        with pytest.raises(KeyboardInterrupt):
            train(cfg, train_path=tiny_coco.train, out_dir=tmp_path / "resumed", quiet=True)
    saved = load_checkpoint(tmp_path / "resumed" / "last.pt")
    assert (saved["epoch"], saved["step_in_epoch"]) == (0, 3) and saved["running"]["count"] == 3
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # restored
    resumed = train(cfg, train_path=tiny_coco.train, out_dir=tmp_path / "resumed", resume=True, quiet=True)
    final = load_checkpoint(tmp_path / "resumed" / "last.pt")
    reference = load_checkpoint(tmp_path / "straight" / "last.pt")
    tracked = [k for k in reference["model"] if k.endswith("num_batches_tracked")]
    assert tracked and all(int(final["model"][k]) == int(reference["model"][k]) for k in tracked)
    for key in reference["model"]:  # parameters and BatchNorm statistics, bit for bit
        assert torch.equal(final["model"][key], reference["model"][key]), key
    _assert_same_state(final["optimizer"], reference["optimizer"])
    row, expected = resumed.history[0], straight.history[0]
    assert {k: v for k, v in row.items() if "time" not in k and k != "images_per_s"} == \
        {k: v for k, v in expected.items() if "time" not in k and k != "images_per_s"}


def _assert_same_state(a, b):
    if isinstance(a, torch.Tensor):
        torch.testing.assert_close(a, b, rtol=1e-5, atol=1e-6)
    elif isinstance(a, dict):
        assert a.keys() == b.keys()
        for key in a:
            _assert_same_state(a[key], b[key])
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b)
        for x, y in zip(a, b):
            _assert_same_state(x, y)
    else:
        assert a == b


def test_resume_extends_a_finished_run_from_its_epoch(any_run, tmp_path, detect_cli):
    tiny_run = any_run
    run = tmp_path / "run"
    shutil.copytree(tiny_run.dir, run)
    code, out, err = detect_cli("train", "--train", tiny_run.data.train, "--out", run, "--resume",
                                "--epochs", "3", "--quiet")
    assert code == 0, err
    last = load_checkpoint(run / "last.pt")
    assert last["epoch"] == 3 and [h["epoch"] for h in last["history"]] == [1, 2, 3]
    assert yaml.safe_load((run / "config.yaml").read_text())["train"]["epochs"] == 3


def test_two_training_files_train_as_one_set(tiny_coco, tmp_path, detect_cli):
    code, out, err = detect_cli("train", "--train", tiny_coco.train, tiny_coco.val, "--out", tmp_path / "both",
                                "--model", "retinanet", "--backbone", "resnet18", "--weights", "none",
                                "--image-size", "64", "--epochs", "1", "--batch-size", "4", "--workers", "0",
                                "--quiet")
    assert code == 0, err
    images = sum(len(json.loads(p.read_text())["images"]) for p in (tiny_coco.train, tiny_coco.val))
    history = load_checkpoint(tmp_path / "both" / "last.pt")["history"]
    assert len(history) == 1 and history[0]["images_per_s"] is not None
    assert load_checkpoint(tmp_path / "both" / "last.pt")["step_in_epoch"] == 0
    assert math.ceil(images / 4) == len_steps(tmp_path / "both")


def len_steps(run):
    """Optimiser steps of a finished one-epoch run, from its scheduler's step count."""
    return load_checkpoint(run / "last.pt")["scheduler"]["last_epoch"]


def test_early_stopping(tiny_coco, tmp_path, make_config):
    # Nothing counts as better than the first epoch, so patience 1 stops after epoch 2.
    cfg = make_config(model=FAST, train={"epochs": 5, "early_stopping_patience": 1, "min_delta": 1e9})
    result = train(cfg, train_path=tiny_coco.train, out_dir=tmp_path / "early", quiet=True)
    assert result.stopped_early and result.epochs == 2 and result.best_epoch == 1
    # best.pt still holds epoch 1 after last.pt was replaced by epoch 2.
    assert load_checkpoint(tmp_path / "early" / "best.pt")["epoch"] == 1
    assert load_checkpoint(tmp_path / "early" / "last.pt")["epoch"] == 2


def test_resuming_a_run_from_before_the_warmup_bound_keeps_its_warmup(tiny_coco, tmp_path, make_config):
    # Runs saved before optim.warmup_fraction existed warmed up for warmup_iters however short the
    # run was; resumed, they go on with that schedule rather than jump to the bounded one.
    cfg = make_config(model=FAST, optim={"warmup_iters": 50, "warmup_fraction": None}, train={"epochs": 1})
    train(cfg, train_path=tiny_coco.train, out_dir=tmp_path / "old", quiet=True)
    last = tmp_path / "old" / "last.pt"
    ckpt = torch.load(last, weights_only=True)
    del ckpt["config"]["optim"]["warmup_fraction"]  # what an older detect saved
    torch.save(ckpt, last)
    saved = yaml.safe_load((tmp_path / "old" / "config.yaml").read_text())
    del saved["optim"]["warmup_fraction"]
    (tmp_path / "old" / "config.yaml").write_text(yaml.safe_dump(saved))

    resumed_cfg = from_dict(DetectConfig, dict(saved, train=dict(saved["train"], epochs=2)))
    assert resumed_cfg.optim.warmup_fraction == 0.1  # a config without the key reads as bounded...
    run = train_module._Run(resumed_cfg, train_module.distributed.World(), torch.device("cpu"), [tiny_coco.train],
                            tmp_path / "old", None, True, True)
    assert run.cfg.optim.warmup_fraction is None  # ...but this run keeps its own warm-up
    step = run.scheduler.last_epoch
    assert step == 3 and run.scheduler.lr_lambdas[0](step) == pytest.approx(0.001 + 0.999 * step / 50)
    run.run()
    assert yaml.safe_load((tmp_path / "old" / "config.yaml").read_text())["optim"]["warmup_fraction"] is None


@pytest.mark.slow
def test_torchrun_ddp_with_gloo_on_two_processes(tiny_coco, tmp_path, make_config):
    cfg = to_dict(make_config(model=FAST))
    (tmp_path / "cfg.yaml").write_text(yaml.safe_dump(cfg))
    env = dict(os.environ, OMP_NUM_THREADS="1", PYTHONPATH=str(ROOT))
    command = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node", "2",
               "-m", "detect", "train", "--train", str(tiny_coco.train), "--val", str(tiny_coco.val),
               "--out", str(tmp_path / "ddp"), "--config", str(tmp_path / "cfg.yaml"), "--quiet"]
    result = subprocess.run(command, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600)
    assert result.returncode == 0, result.stderr[-3000:]
    last = load_checkpoint(tmp_path / "ddp" / "last.pt")
    assert last["epoch"] == 1
    # 6 images over 2 processes at batch 2: 2 steps each, and the scheduler counted them once.
    assert last["scheduler"]["last_epoch"] == 2
    assert 0.0 <= last["history"][0]["bbox_AP"] <= 1.0
    assert not any(k.startswith("module.") for k in last["model"])


# --------------------------------------------------------------- issue 20: the run folder
def test_a_full_disk_keeps_last_pt_and_says_what_resume_continues_from(tiny_coco, tmp_path, make_config, monkeypatch):
    """Item 12: ENOSPC while saving epoch 2 is one error naming last.pt and that the disk is full;
    last.pt stays epoch 1's whole checkpoint (no temporary left), and --resume continues from it."""
    import errno

    import detect.checkpoint as checkpoint_module
    from synthloc.errors import DiskFullError

    cfg = make_config(model=FAST, train={"epochs": 2})
    real, saves = torch.save, []

    def save(obj, f, *args, **kwargs):
        saves.append(1)
        if len(saves) == 2:  # epoch 2's last.pt
            f.write(b"part of a checkpoint")
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(obj, f, *args, **kwargs)

    monkeypatch.setattr(checkpoint_module.torch, "save", save)
    run = tmp_path / "run"
    with pytest.raises(DiskFullError, match=rf"cannot write {run / 'last.pt'}: the disk is full .*epoch 2 is not "
                                            rf"saved and {run / 'last.pt'} is unchanged; .*--resume"):
        train(cfg, train_path=tiny_coco.train, out_dir=run, quiet=True)
    monkeypatch.undo()
    assert load_checkpoint(run / "last.pt")["epoch"] == 1
    assert sorted(p.name for p in run.iterdir() if p.name.startswith(".")) == [".synthloc-outputs.json"]
    assert train(cfg, train_path=tiny_coco.train, out_dir=run, resume=True, quiet=True).epochs == 2


def test_a_double_ctrl_c_before_any_save_resumes_from_the_start(tiny_coco, tmp_path, make_config, monkeypatch,
                                                                 caplog):
    """Item 17: the message after a double Ctrl-C and what --resume then does agree."""
    import signal

    from torchvision.models.detection.retinanet import RetinaNetHead

    cfg = make_config(model=FAST, data={"batch_size": 1}, train={"epochs": 1})
    real = RetinaNetHead.forward

    def forward(self, *args, **kwargs):  # two Ctrl-C in the first batch: stop at once, nothing saved
        os.kill(os.getpid(), signal.SIGINT)
        os.kill(os.getpid(), signal.SIGINT)
        return real(self, *args, **kwargs)

    run = tmp_path / "run"
    with monkeypatch.context() as patch:
        patch.setattr(RetinaNetHead, "forward", forward)
        with pytest.raises(KeyboardInterrupt):
            train(cfg, train_path=tiny_coco.train, out_dir=run, quiet=True)
    assert not (run / "last.pt").exists()
    assert "--resume starts the run again from epoch 1" in caplog.text
    result = train(cfg, train_path=tiny_coco.train, out_dir=run, resume=True, quiet=True)
    assert result.epochs == 1 and load_checkpoint(run / "last.pt")["epoch"] == 1


def test_a_run_folder_is_a_run_by_its_record(tiny_coco, tmp_path, make_config):
    """Item 4: without last.pt, best.pt, config.yaml and the metrics are still a run's: never replaced."""
    cfg = make_config(model=FAST)
    run = tmp_path / "run"
    train(cfg, train_path=tiny_coco.train, out_dir=run, quiet=True)
    (run / "last.pt").unlink()
    before = {p.name: p.read_bytes() for p in run.iterdir()}
    with pytest.raises(ValueError, match=rf"{run} already holds a training run \(config.yaml, best.pt, metrics.csv"):
        train(cfg, train_path=tiny_coco.train, out_dir=run, quiet=True)
    (run / ".synthloc-outputs.json").unlink()  # nor are they when no record says whose they are
    with pytest.raises(FileExistsError, match=r"holds config.yaml, best.pt, .* but no record of a detect train run"):
        train(cfg, train_path=tiny_coco.train, out_dir=run, quiet=True)
    before.pop(".synthloc-outputs.json")
    assert {p.name: p.read_bytes() for p in run.iterdir()} == before


@pytest.mark.slow
def test_two_trainings_started_on_one_run_folder(tiny_coco, tmp_path, make_config):
    """Item 3, two real processes: one trains, the other is refused (exit 2) naming the folder; the
    run folder holds one whole run."""
    (tmp_path / "cfg.yaml").write_text(yaml.safe_dump(to_dict(make_config(model=FAST))))
    env = dict(os.environ, OMP_NUM_THREADS="1", PYTHONPATH=str(ROOT))
    command = [sys.executable, "-m", "detect", "train", "--train", str(tiny_coco.train), "--out", str(tmp_path / "run"),
               "--config", str(tmp_path / "cfg.yaml"), "--quiet"]
    runs = [subprocess.Popen(command, env=env, stderr=subprocess.PIPE, text=True) for _ in range(2)]
    results = [(p.wait(timeout=600), p.stderr.read()) for p in runs]
    assert sorted(code for code, _ in results) == [0, 2], results
    (err,) = [err for code, err in results if code == 2]
    assert len(err.strip().splitlines()) == 1 and f"{tmp_path / 'run'}" in err
    assert "is being written by another run (detect train, pid" in err or "already holds a training run" in err
    assert load_checkpoint(tmp_path / "run" / "last.pt")["epoch"] == 1
