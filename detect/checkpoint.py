"""Checkpoints: one self-describing ``.pt`` file per saved state, written atomically.

A checkpoint is a plain dict (so that ``torch.load(..., weights_only=True)`` reads it without
running any pickled code) with these keys:

- ``format``: ``"synthloc.detect.checkpoint"``, ``version``: 1
- ``model_spec``: ``ModelSpec`` fields (the architecture, anchors and input normalisation
  included), ``categories``: the training dataset's ``[{"id", "name"}]`` in label order (label i
  is ``categories[i - 1]``). A spec field that an older checkpoint lacks takes the value those
  models were built with (``ModelSpec`` resolves it from the backbone).
- ``model``: the state dict
- ``config``: the resolved training config, ``epoch``: completed epochs,
  ``step_in_epoch``: batches done in the epoch after that (non-zero only for a checkpoint
  written on Ctrl-C), ``optimizer``, ``scheduler``, ``scaler``, ``rng`` (torch CPU RNG),
  ``history`` (per-epoch metrics), ``best`` (monitored value, its epoch, epochs without
  improvement), ``running`` (written on Ctrl-C only: the interrupted epoch's loss sums, batch
  count and time so far, so that its metrics row covers the whole epoch)

``eval``, ``predict``, ``export`` and the Python API need only the first four.
"""

from __future__ import annotations

import os
import pickle
from pathlib import Path
from typing import Any

import torch
from torch import nn

from synthloc.config import from_dict
from synthloc.fileio import atomic_path

from .models import ModelSpec, build_model

FORMAT = "synthloc.detect.checkpoint"
VERSION = 1


def torch_load(path: str | os.PathLike, what: str) -> Any:
    """``torch.load`` of an untrusted file: tensors and plain containers only (``weights_only``).

    Raises:
        FileNotFoundError: no such file.
        ValueError: not a torch file, or one that would need arbitrary code to unpickle.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{what} {path} does not exist")
    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except (pickle.UnpicklingError, RuntimeError, EOFError, ValueError, AttributeError, IndexError) as e:
        detail = " ".join(str(e).split())[:160]
        raise ValueError(f"{what} {path} cannot be read as a torch state dict or checkpoint ({detail})") from None


def is_checkpoint(obj: Any) -> bool:
    """Whether a loaded object is one of our checkpoints."""
    return isinstance(obj, dict) and obj.get("format") == FORMAT


def save_checkpoint(path: str | os.PathLike, payload: dict) -> None:
    """Write a checkpoint dict atomically (the previous file stays whole until the rename)."""
    payload = {"format": FORMAT, "version": VERSION, **payload}
    with atomic_path(path) as tmp, open(tmp, "wb") as f:
        # Through a Python file, a full disk is an OSError (ENOSPC) that atomic_path reports with
        # the checkpoint's name; torch's own file writer turns it into an opaque RuntimeError.
        torch.save(payload, f)
        f.flush()
        os.fsync(f.fileno())


def load_checkpoint(path: str | os.PathLike) -> dict:
    """Read and check one of our checkpoints.

    Raises:
        FileNotFoundError: no such file.
        ValueError: not a detect checkpoint (a bare state dict, another tool's file, a newer
            version), or one whose model description is invalid.
    """
    ckpt = torch_load(path, "checkpoint")
    if not is_checkpoint(ckpt):
        raise ValueError(f"{path} is not a detect checkpoint (expected a file written by 'detect train', "
                         "e.g. RUN/best.pt)")
    if ckpt.get("version") != VERSION:
        raise ValueError(f"checkpoint {path} has version {ckpt.get('version')}: this detect reads version {VERSION}")
    for key in ("model_spec", "categories", "model"):
        if key not in ckpt:
            raise ValueError(f"checkpoint {path} lacks {key!r}: it was not written by 'detect train'")
    categories = ckpt["categories"]
    if not (isinstance(categories, list) and categories and all(isinstance(c, dict) and isinstance(c.get("id"), int)
                                                                and isinstance(c.get("name"), str) for c in categories)):
        raise ValueError(f"checkpoint {path}: categories {str(categories)[:60]}: expected a list of "
                         "{'id', 'name'} records, as detect train writes them")
    if not isinstance(ckpt["model_spec"], dict):
        raise ValueError(f"checkpoint {path}: model_spec {str(ckpt['model_spec'])[:60]}: expected the model's "
                         "settings as a mapping, as detect train writes them")
    if not (isinstance(ckpt["model"], dict) and all(isinstance(v, torch.Tensor) for v in ckpt["model"].values())):
        raise ValueError(f"checkpoint {path}: 'model' is not a state dict of tensors, as detect train writes it")
    ids, names = [c["id"] for c in categories], [c["name"] for c in categories]
    if len(set(ids)) != len(ids) or len(set(names)) != len(names):
        raise ValueError(f"checkpoint {path}: categories {str(categories)[:80]} repeat an id or a name: expected "
                         "one record per category, as detect train writes them")
    spec = spec_of(ckpt, path)  # the fields' ranges, before anything is built from them
    if spec.num_classes != len(categories) + 1:
        raise ValueError(f"checkpoint {path}: model_spec num_classes {spec.num_classes} does not fit its "
                         f"{len(categories)} categories: expected num_classes = categories + 1 (background)")
    return ckpt


def spec_of(ckpt: dict, path: str | os.PathLike = "checkpoint") -> ModelSpec:
    """The ``ModelSpec`` stored in a checkpoint."""
    try:
        return from_dict(ModelSpec, ckpt["model_spec"], "model_spec")
    except ValueError as e:
        raise ValueError(f"checkpoint {path}: {e}") from None


def category_names(ckpt: dict) -> list[str]:
    """Category names in label order (label i is entry i - 1)."""
    return [c["name"] for c in ckpt["categories"]]


def model_from_checkpoint(ckpt: dict, path: str | os.PathLike = "checkpoint") -> tuple[nn.Module, ModelSpec]:
    """Rebuild the network of a checkpoint and load its weights (CPU, eval mode).

    The model is first built on the meta device (no memory) and its state dict's names and
    shapes compared with the file's: a spec that does not describe the weights is refused
    before anything of its size is allocated.

    Raises:
        ValueError: an invalid spec, or weights of another shape than the spec's model.
    """
    spec = spec_of(ckpt, path)
    with torch.device("meta"):
        expected = {k: tuple(v.shape) for k, v in build_model(spec).state_dict().items()}
    weights = {k: tuple(v.shape) for k, v in ckpt["model"].items()}
    wrong = sorted(k for k in expected.keys() & weights.keys() if expected[k] != weights[k])
    missing, extra = sorted(expected.keys() - weights.keys()), sorted(weights.keys() - expected.keys())
    if wrong or missing or extra:
        detail = (f"{wrong[0]} is {list(weights[wrong[0]])} in the file but {list(expected[wrong[0]])} in the model"
                  if wrong else f"{'missing' if missing else 'unexpected'} {(missing or extra)[0]}")
        raise ValueError(f"checkpoint {path}: its weights do not fit its model_spec ({spec.name}/{spec.backbone}, "
                         f"num_classes {spec.num_classes}): {detail}; {len(wrong) + len(missing) + len(extra)} "
                         "tensor(s) differ: expected a checkpoint written by detect train, unchanged")
    model = build_model(spec)
    try:
        model.load_state_dict(ckpt["model"])
    except RuntimeError as e:
        detail = " ".join(str(e).split())[:200]
        raise ValueError(f"checkpoint {path}: weights do not fit {spec.name}/{spec.backbone} ({detail})") from None
    return model.eval(), spec
