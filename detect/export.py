"""``detect export``: TorchScript or ONNX files of a trained detector, checked against PyTorch.

The exported model takes one image and returns plain tensors:

- input ``image``: (3, H, W) float32 RGB in 0..1, any H and W;
- outputs ``boxes`` (N, 4) float32 ``x0, y0, x1, y1`` pixels, ``labels`` (N,) int64 model labels
  (label i is the i-th entry of the ``categories`` metadata), ``scores`` (N,) float32, and for
  mask models ``masks`` (N, H, W) float32 mask probabilities (threshold at 0.5).

The file carries its metadata as JSON (``categories``, ``model_spec``, the input and output
description): TorchScript in the extra file ``synthloc.json`` (``torch.jit.load(path,
_extra_files={"synthloc.json": ""})``), ONNX in ``metadata_props["synthloc"]``.

Before the file is renamed into place, the exported model is loaded back (TorchScript) or run in
onnxruntime (ONNX) on a check image and its outputs are compared with PyTorch's; a mismatch
leaves no file behind. ONNX needs the optional extra: ``pip install 'synthloc[onnx]'``.
"""

from __future__ import annotations

import json
import logging
import os
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch import Tensor, nn

from synthloc.config import to_dict
from synthloc.fileio import atomic_path

from .models import ModelSpec

log = logging.getLogger(__name__)

FORMATS = ("torchscript", "onnx")
ONNX_OPSET = 17
# Exported and PyTorch outputs agree when within these (boxes in pixels, scores and masks in 0..1).
TOLERANCES = {"boxes": 1e-2, "scores": 1e-4, "masks": 1e-3}


class BoxOutputs(nn.Module):
    """A detector as one-image-in, tensors-out module (box models)."""

    def __init__(self, model: nn.Module) -> None:
        super().__init__()
        self.model = model

    def detections(self, image: Tensor) -> dict[str, Tensor]:
        if torch.jit.is_scripting():
            _, outputs = self.model([image])
        else:
            outputs = self.model([image])
        return outputs[0]

    def forward(self, image: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        out = self.detections(image)
        return out["boxes"], out["labels"], out["scores"]


class MaskOutputs(BoxOutputs):
    """As ``BoxOutputs``, plus (N, H, W) mask probabilities."""

    def forward(self, image: Tensor) -> tuple[Tensor, Tensor, Tensor, Tensor]:  # type: ignore[override]
        out = self.detections(image)
        return out["boxes"], out["labels"], out["scores"], out["masks"][:, 0]


@dataclass(frozen=True)
class ExportReport:
    """What ``export_model`` wrote and checked."""

    path: Path
    format: str
    detections_compared: int
    max_abs_diff: dict[str, float]


def output_names(spec: ModelSpec) -> list[str]:
    return ["boxes", "labels", "scores"] + (["masks"] if spec.has_masks else [])


def metadata(spec: ModelSpec, categories: list[dict], fmt: str) -> dict:
    return {
        "format": fmt,
        "model_spec": to_dict(spec),
        "categories": [{"id": int(c["id"]), "name": c["name"]} for c in categories],
        "input": "image: (3, H, W) float32 RGB in 0..1",
        "outputs": {
            "boxes": "(N, 4) float32 x0, y0, x1, y1 in pixels",
            "labels": "(N,) int64 model labels; label i is categories[i - 1]",
            "scores": "(N,) float32",
            **({"masks": "(N, H, W) float32 mask probabilities"} if spec.has_masks else {}),
        },
    }


def export_model(model: nn.Module, spec: ModelSpec, categories: list[dict], fmt: str,
                 out_path: str | os.PathLike, check_image: Tensor) -> ExportReport:
    """Export a detector and check the exported outputs against PyTorch's.

    Args:
        model: the detector (any device; exported on CPU in eval mode).
        spec: its architecture.
        categories: its ``[{"id", "name"}]`` in label order.
        fmt: ``"torchscript"`` or ``"onnx"``.
        out_path: the file to write (atomically, only after the check passes).
        check_image: (3, H, W) float32 RGB in 0..1 to compare outputs on.

    Raises:
        ValueError: unknown format, or ONNX without the onnx/onnxruntime packages.
        RuntimeError: the exported model's outputs differ from PyTorch's.
    """
    if fmt not in FORMATS:
        raise ValueError(f"export format {fmt!r}: expected one of {', '.join(FORMATS)}")
    if fmt == "onnx":
        _require_onnx()
    wrapper = (MaskOutputs if spec.has_masks else BoxOutputs)(model.cpu().eval()).eval()
    image = check_image.detach().float().cpu()
    with torch.inference_mode():
        expected = [t.numpy() for t in wrapper(image)]
    info = metadata(spec, categories, fmt)
    out_path = Path(out_path)
    with atomic_path(out_path) as tmp:
        if fmt == "torchscript":
            got = _export_torchscript(wrapper, tmp, image, info)
        else:
            got = _export_onnx(wrapper, tmp, image, info, output_names(spec))
        diffs = compare_outputs(output_names(spec), expected, got)
    log.info("exported %s (%s); outputs match PyTorch on %d detections (max |diff| %s)", out_path, fmt,
             len(expected[0]), {k: f"{v:.2g}" for k, v in diffs.items()})
    return ExportReport(out_path, fmt, len(expected[0]), diffs)


def compare_outputs(names: list[str], expected: list[np.ndarray], got: list[np.ndarray]) -> dict[str, float]:
    """Largest absolute differences per output; raises RuntimeError beyond ``TOLERANCES``.

    Detections are paired one to one (same label, score and box within tolerance), so that
    detections of equal score listed in another order still match.
    """
    want = dict(zip(names, expected))
    have = {n: np.asarray(g) for n, g in zip(names, got)}
    if len(have["scores"]) != len(want["scores"]):
        raise RuntimeError(f"the exported model gives {len(have['scores'])} detections, "
                           f"PyTorch {len(want['scores'])}")
    unmatched = list(range(len(have["scores"])))
    pairs = []
    for i in range(len(want["scores"])):
        candidates = [j for j in unmatched if have["labels"][j] == want["labels"][i]
                      and abs(float(have["scores"][j]) - float(want["scores"][i])) <= TOLERANCES["scores"]
                      and np.max(np.abs(have["boxes"][j] - want["boxes"][i])) <= TOLERANCES["boxes"]]
        if not candidates:
            raise RuntimeError(f"PyTorch's detection {i} (label {int(want['labels'][i])}, score "
                               f"{float(want['scores'][i]):.4f}, box {np.round(want['boxes'][i], 2).tolist()}) "
                               "has no counterpart among the exported model's")
        j = min(candidates, key=lambda j: float(np.max(np.abs(have["boxes"][j] - want["boxes"][i]))))
        unmatched.remove(j)
        pairs.append((i, j))
    diffs: dict[str, float] = {}
    for name in names:
        if name == "labels":
            continue
        if want[name].shape[1:] != have[name].shape[1:]:
            raise RuntimeError(f"exported model's {name!r} has shape {have[name].shape}, PyTorch's {want[name].shape}")
        diff = max((float(np.max(np.abs(want[name][i].astype(np.float64) - have[name][j]))) for i, j in pairs),
                   default=0.0)
        diffs[name] = diff
        if diff > TOLERANCES[name]:
            raise RuntimeError(f"exported model's {name!r} differ from PyTorch's by up to {diff:.3g} "
                               f"(tolerance {TOLERANCES[name]})")
    return diffs


def _export_torchscript(wrapper: nn.Module, path: Path, image: Tensor, info: dict) -> list[np.ndarray]:
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=r".*\(Losses, Detections\)")
        warnings.filterwarnings("ignore", category=FutureWarning, message=".*torch.jit")  # deprecated, still works
        scripted = torch.jit.script(wrapper)
        torch.jit.save(scripted, str(path), _extra_files={"synthloc.json": json.dumps(info)})
        loaded = torch.jit.load(str(path), map_location="cpu")
        with torch.inference_mode():
            return [t.numpy() for t in loaded(image)]


def _export_onnx(wrapper: nn.Module, path: Path, image: Tensor, info: dict, names: list[str]) -> list[np.ndarray]:
    import onnx
    import onnxruntime

    dynamic = {"image": {1: "height", 2: "width"}, **{n: {0: "detections"} for n in names}}
    if "masks" in names:
        dynamic["masks"] = {0: "detections", 1: "height", 2: "width"}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the TorchScript-based exporter's tracer warnings
        torch.onnx.export(wrapper, (image,), str(path), dynamo=False, opset_version=ONNX_OPSET,
                          input_names=["image"], output_names=names, dynamic_axes=dynamic)
    proto = onnx.load(str(path))
    entry = proto.metadata_props.add()
    entry.key, entry.value = "synthloc", json.dumps(info)
    onnx.save(proto, str(path))
    session = onnxruntime.InferenceSession(str(path), providers=["CPUExecutionProvider"])
    return session.run(names, {"image": image.numpy()})


def _require_onnx() -> None:
    try:
        import onnx  # noqa: F401
        import onnxruntime  # noqa: F401
    except ImportError:
        raise ValueError("--format onnx needs the optional onnx packages: pip install 'synthloc[onnx]' "
                         "(onnx, onnxruntime), or export --format torchscript") from None


def synthetic_check_image(size: int, seed: int = 0) -> Tensor:
    """A deterministic (3, 3*size/4, size) float32 RGB image: textured vertical bars on noise.

    Used when ``detect export`` is given no ``--image``; bars resemble trunks closely enough
    for a trained trunk model to fire on some of them.
    """
    rng = np.random.default_rng(seed)
    h, w = max(32, size * 3 // 4), size
    image = rng.normal(0.45, 0.08, (h, w, 3)) + np.linspace(0.15, -0.15, h)[:, None, None]
    for x0 in rng.choice(np.arange(w // 10, w - w // 5), size=3, replace=False):
        width = int(rng.integers(max(3, w // 20), max(4, w // 8)))
        bark = 0.25 + 0.06 * rng.standard_normal((h, width))
        image[h // 6:, x0:x0 + width] = (bark[h // 6:, :, None] * np.array([1.0, 0.75, 0.5]))[:, : w - x0]
    return torch.from_numpy(np.clip(image, 0, 1).astype(np.float32)).permute(2, 0, 1).contiguous()


def read_torchscript_metadata(path: str | os.PathLike) -> dict:
    """The ``synthloc.json`` metadata of an exported TorchScript file."""
    extra = {"synthloc.json": ""}
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", category=FutureWarning, message=".*torch.jit")
        torch.jit.load(str(path), map_location="cpu", _extra_files=extra)
    return json.loads(extra["synthloc.json"])
