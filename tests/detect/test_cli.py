"""detect's command line: help with examples, and every kind of bad input as exit 2 + one line."""

import json
import shutil
import urllib.error

import pytest
import torch


def one_line_error(code, err, *fragments):
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("detect: error:"), err
    for fragment in fragments:
        assert fragment in lines[0], lines[0]


@pytest.mark.parametrize("command", ["train", "eval", "predict", "pseudo-label", "export"])
def test_help_has_a_worked_example(detect_cli, command):
    code, out, _ = detect_cli(command, "--help")
    assert code == 0 and f"example:\n  detect {command} " in out


def _train(detect_cli, tiny_coco, tmp_path, *extra):
    return detect_cli("train", "--train", tiny_coco.train, "--out", tmp_path / "run", "--device", "cpu",
                      "--workers", "0", "--image-size", "128", "--backbone", "mobilenet_v3_large",
                      "--model", "retinanet", "--quiet", *extra)


def test_missing_and_malformed_coco_files(detect_cli, tiny_coco, tmp_path):
    code, _, err = detect_cli("train", "--train", tmp_path / "nope.json", "--out", tmp_path / "run")
    one_line_error(code, err, "nope.json does not exist")
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"images": [], "annotations": {}}))
    code, _, err = detect_cli("eval", "--predictions", bad, "--data", bad)
    one_line_error(code, err, "bad.json", "'annotations'")


def test_missing_image_and_no_categories(detect_cli, tiny_coco, tmp_path):
    data = json.loads(tiny_coco.train.read_text())
    data["images"][1]["file_name"] = "gone.png"
    broken = tiny_coco.root / "gone.json"
    broken.write_text(json.dumps(data))
    code, _, err = detect_cli("train", "--train", broken, "--out", tmp_path / "run")
    one_line_error(code, err, "image 'gone.png' of", "not found")
    data = json.loads(tiny_coco.train.read_text())
    data["categories"], data["annotations"] = [], []
    empty = tiny_coco.root / "empty.json"
    empty.write_text(json.dumps(data))
    code, _, err = detect_cli("train", "--train", empty, "--out", tmp_path / "run")
    one_line_error(code, err, "has no categories")


def test_unknown_model_backbone_and_config_key(detect_cli, tiny_coco, tmp_path):
    code, _, err = detect_cli("train", "--train", tiny_coco.train, "--out", tmp_path / "run", "--model", "yolo")
    one_line_error(code, err, "unknown model 'yolo'", "maskrcnn, maskrcnn_v2, retinanet, retinanet_v2")
    code, _, err = detect_cli("train", "--train", tiny_coco.train, "--out", tmp_path / "run", "--backbone", "vgg")
    one_line_error(code, err, "unknown backbone 'vgg'", "resnet18, resnet34, resnet50, resnet101, mobilenet_v3_large")
    code, _, err = detect_cli("train", "--train", tiny_coco.train, "--out", tmp_path / "run",
                              "--set", "optim.lrate=0.1")
    one_line_error(code, err, "optim.lrate: got an unknown key", "expected one of the keys name, lr,")


def test_resume_needs_a_checkpoint(detect_cli, tiny_coco, tmp_path):
    code, _, err = _train(detect_cli, tiny_coco, tmp_path, "--resume")
    one_line_error(code, err, "--resume: no checkpoint", "last.pt")


def test_checkpoint_of_another_model_family(detect_cli, tiny_run, tmp_path):
    run = tmp_path / "run"
    shutil.copytree(tiny_run.dir, run)
    code, _, err = detect_cli("train", "--train", tiny_run.data.train, "--out", run, "--resume",
                              "--model", "retinanet")
    one_line_error(code, err, "checkpoint of maskrcnn/resnet18", "asks for retinanet/resnet18")
    code, _, err = detect_cli("train", "--train", tiny_run.data.train, "--out", run, "--resume",
                              "--image-size", "256")
    one_line_error(code, err, "--resume keeps the run's model settings, but model.image_size differ")
    code, _, err = detect_cli("train", "--train", tiny_run.data.train, "--out", tmp_path / "new",
                              "--model", "retinanet", "--backbone", "resnet18", "--weights", run / "best.pt")
    one_line_error(code, err, "is a checkpoint of maskrcnn/resnet18", "--model maskrcnn --backbone resnet18")


def test_an_existing_run_is_not_overwritten(detect_cli, tiny_run, tmp_path):
    run = tmp_path / "run"
    shutil.copytree(tiny_run.dir, run)
    code, _, err = detect_cli("train", "--train", tiny_run.data.train, "--out", run)
    one_line_error(code, err, "already holds a training run", "--resume")


def test_files_that_are_not_checkpoints(detect_cli, tiny_coco, tmp_path):
    text = tmp_path / "notes.pt"
    text.write_text("not a checkpoint")
    code, _, err = detect_cli("predict", "--checkpoint", text, "--images", tiny_coco.images,
                              "--out", tmp_path / "p.json")
    one_line_error(code, err, "notes.pt cannot be read")
    state = tmp_path / "state.pt"
    torch.save({"weight": torch.zeros(2)}, state)
    code, _, err = detect_cli("export", "--checkpoint", state, "--format", "torchscript", "--out", tmp_path / "m.pt")
    one_line_error(code, err, "state.pt is not a detect checkpoint")
    code, _, err = detect_cli("eval", "--data", tiny_coco.val)
    one_line_error(code, err, "--checkpoint CKPT", "--predictions FILE")


@pytest.mark.skipif(torch.cuda.is_available(), reason="this machine has CUDA")
def test_cuda_asked_for_where_there_is_none(detect_cli, tiny_coco, tmp_path):
    code, _, err = detect_cli("train", "--train", tiny_coco.train, "--out", tmp_path / "run", "--device", "cuda")
    one_line_error(code, err, "--device cuda: CUDA is not available", "--device cpu")


def test_default_weights_offline_say_how_to_proceed(detect_cli, tiny_coco, tmp_path, monkeypatch):
    def offline(*args, **kwargs):
        raise urllib.error.URLError("[Errno -3] Temporary failure in name resolution")

    monkeypatch.setenv("TORCH_HOME", str(tmp_path / "torch_home"))
    monkeypatch.setattr(torch.hub, "urlopen", offline)
    code, _, err = _train(detect_cli, tiny_coco, tmp_path, "--weights", "DEFAULT")
    one_line_error(code, err, "--weights DEFAULT for retinanet/mobilenet_v3_large needs https://",
                   "could not be downloaded", str(tmp_path / "torch_home"), "--weights PATH", "--weights none")


def test_train_precedence_flags_beat_yaml_beat_defaults(tmp_path):
    from detect.cli import build_parser, train_config

    path = tmp_path / "c.yaml"
    path.write_text("optim:\n  lr: 1e-3\n  momentum: 0.8\ntrain:\n  epochs: 3\n  seed: 5\n")  # 1e-3: a number
    base = ["train", "--train", "t.json", "--out", str(tmp_path / "run"), "--config", str(path)]
    cfg = train_config(build_parser().parse_args(base + ["--epochs", "4", "--set", "train.seed=6",
                                                         "--set", "optim.weight_decay=5e-5"]))
    assert cfg.train.epochs == 4 and cfg.train.seed == 6 and cfg.optim.weight_decay == 5e-5  # flags beat the YAML
    assert cfg.optim.lr == 1e-3 and cfg.optim.momentum == 0.8  # the YAML beats the defaults
    assert cfg.data.batch_size == 2  # the default
    assert train_config(build_parser().parse_args(base + ["--lr", "0.5", "--set", "optim.lr=0.25"])).optim.lr == 0.25
