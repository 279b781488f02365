"""detect export: TorchScript and ONNX files whose outputs match PyTorch's."""

import json

import pytest
import torch

from detect.checkpoint import load_checkpoint, model_from_checkpoint
from detect.data import load_rgb
from detect.export import export_model, read_torchscript_metadata


def _val_image(tiny_run):
    return tiny_run.data.images / tiny_run.data.file_names("val")[0]


def _check_image(tiny_run):
    return load_rgb(_val_image(tiny_run)).as_subclass(torch.Tensor).float() / 255


def test_torchscript_export_matches(any_run, tmp_path, detect_cli):
    out = tmp_path / "model.pt"
    code, stdout, err = detect_cli("export", "--checkpoint", any_run.dir / "best.pt", "--format", "torchscript",
                                   "--out", out, "--image", _val_image(any_run))
    assert code == 0, err
    assert "outputs match PyTorch" in stdout
    meta = read_torchscript_metadata(out)
    assert meta["categories"] == [{"id": 1, "name": "trunk"}] and meta["model_spec"]["name"] == "maskrcnn"
    ckpt = load_checkpoint(any_run.dir / "best.pt")
    assert meta["model_spec"] == ckpt["model_spec"]  # normalisation and anchors included
    with pytest.warns(FutureWarning):  # torch.jit is deprecated, but still loads
        scripted = torch.jit.load(str(out))
    boxes, labels, scores, masks = scripted(_check_image(any_run))
    assert boxes.shape[0] > 0 and masks.shape[1:] == (96, 128)


def test_onnx_export_matches(any_run, tmp_path):
    onnx = pytest.importorskip("onnx")
    pytest.importorskip("onnxruntime")
    ckpt = load_checkpoint(any_run.dir / "best.pt")
    model, spec = model_from_checkpoint(ckpt)
    report = export_model(model, spec, ckpt["categories"], "onnx", tmp_path / "model.onnx", _check_image(any_run))
    assert report.detections_compared > 0
    assert report.max_abs_diff["boxes"] <= 1e-2 and report.max_abs_diff["masks"] <= 1e-3
    proto = onnx.load(str(tmp_path / "model.onnx"))
    meta = json.loads({p.key: p.value for p in proto.metadata_props}["synthloc"])
    assert [o.name for o in proto.graph.output] == ["boxes", "labels", "scores", "masks"]
    assert meta["categories"][0]["name"] == "trunk"


def test_a_mismatch_leaves_no_file(tiny_run, tmp_path, monkeypatch):
    import numpy as np

    import detect.export as export

    def scripted_wrongly(wrapper, path, image, info):
        path.write_bytes(b"half-checked model")
        return [np.zeros((1, 4), np.float32), np.ones(1, np.int64), np.ones(1, np.float32),
                np.zeros((1, 96, 128), np.float32)]

    monkeypatch.setattr(export, "_export_torchscript", scripted_wrongly)
    ckpt = load_checkpoint(tiny_run.dir / "best.pt")
    model, spec = model_from_checkpoint(ckpt)
    with pytest.raises(RuntimeError, match="exported model gives 1 detections, PyTorch [0-9]+|no counterpart"):
        export_model(model, spec, ckpt["categories"], "torchscript", tmp_path / "bad.pt", _check_image(tiny_run))
    assert list(tmp_path.iterdir()) == []


def test_compare_outputs_pairs_reordered_detections():
    import numpy as np

    from detect.export import compare_outputs

    names = ["boxes", "labels", "scores"]
    want = [np.array([[0, 0, 5, 5], [1, 1, 9, 9]], np.float32), np.array([1, 1]), np.array([0.5, 0.5], np.float32)]
    got = [want[0][::-1].copy(), want[1][::-1].copy(), want[2][::-1].copy()]
    assert compare_outputs(names, want, got) == {"boxes": 0.0, "scores": 0.0}
    got[0][0, 0] += 0.5
    with pytest.raises(RuntimeError, match="no counterpart"):
        compare_outputs(names, want, got)
