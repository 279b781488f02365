"""Training recipes that combine synthetic images with real photos (docs/detect.md, "Recipes").

* mixed training at stated shares (``detect train --train REAL.json SYN.json --train-share 0.5
  0.5``): ``detect.sampling.ShareSampler``, which ``train`` uses;
* ``train_phases``: synthetic pre-training, then fine-tuning, in one run folder:
  ``detect train --pretrain SYN.json --pretrain-epochs E1 --train REAL.json --epochs E2 --out RUN``
  trains phase 1 into ``RUN/pretrain/`` (a run folder of its own) and phase 2 into ``RUN`` from
  phase 1's model, so ``RUN/best.pt`` and ``RUN/last.pt`` are the fine-tuned model.
  ``RUN/phases.yaml`` records both phases; ``--resume`` continues whichever phase was stopped.
"""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Sequence
from pathlib import Path

from synthloc import outputs
from synthloc.fileio import read_yaml, write_yaml_atomic

from .config import DetectConfig
from .train import train

PRETRAIN_DIR = "pretrain"
PHASES_FILE = "phases.yaml"


def phase_plan(pretrain_paths: Sequence[str | os.PathLike], pretrain_epochs: int,
               train_paths: Sequence[str | os.PathLike], epochs: int) -> dict:
    """What ``RUN/phases.yaml`` records: each phase's data, epochs and run folder."""
    return {"pretrain": {"train": [str(p) for p in pretrain_paths], "epochs": int(pretrain_epochs),
                         "run": PRETRAIN_DIR},
            "finetune": {"train": [str(p) for p in train_paths], "epochs": int(epochs), "run": ".",
                         "weights": f"{PRETRAIN_DIR}/last.pt"}}


def train_phases(cfg: DetectConfig, *, pretrain_paths: Sequence[str | os.PathLike], pretrain_epochs: int | None,
                 train_paths: Sequence[str | os.PathLike], out_dir: str | os.PathLike, resume: bool = False,
                 **kwargs):
    """Pre-train on ``pretrain_paths`` for ``pretrain_epochs``, then fine-tune on ``train_paths``.

    Phase 1 uses ``cfg`` with ``train.epochs = pretrain_epochs`` (default: ``cfg.train.epochs``)
    and no ``data.train_shares`` (its files are sampled by size); it runs in ``out/pretrain``.
    Phase 2 is ``cfg`` itself, starting from phase 1's ``last.pt`` (the end of its schedule),
    in ``out``. ``kwargs`` (``val_path``, ``quiet``, ``inputs``...) go to both phases.

    Resume: ``out/last.pt`` present -> phase 2 continues; else phase 1 continues (or, when it has
    all its epochs, phase 2 starts). A ``phases.yaml`` of other data or epochs is refused.

    Returns:
        Phase 2's ``TrainResult``.
    """
    out = Path(out_dir)
    epochs1 = cfg.train.epochs if pretrain_epochs is None else int(pretrain_epochs)
    if epochs1 < 1:
        raise ValueError(f"--pretrain-epochs {epochs1}: expected >= 1")
    plan = phase_plan(pretrain_paths, epochs1, train_paths, cfg.train.epochs)
    record = out / PHASES_FILE
    if resume and not out.is_dir():
        raise FileNotFoundError(f"--resume: {out} holds no pre-training run ({record} is missing)")
    out.mkdir(parents=True, exist_ok=True)
    # Under the folder's lock: of two first starts on one --out, one records its phases and the
    # other finds them (each phase's training then locks its own run folder).
    with outputs.folder_lock(out, "detect train"):
        if record.is_file():
            saved = read_yaml(record, "phases file")
            if not resume:
                raise ValueError(f"{out} already holds a pre-training run ({record}): pass --resume to continue "
                                 "it, or choose another --out")
            if saved["pretrain"] != plan["pretrain"] or saved["finetune"]["train"] != plan["finetune"]["train"]:
                raise ValueError(f"--resume: {record} records other phases ({saved}) than this call's ({plan}): "
                                 "resume with the same --pretrain, --pretrain-epochs and --train, or choose another "
                                 "--out")
        elif resume and not (out / "last.pt").is_file():
            raise FileNotFoundError(f"--resume: {out} holds no pre-training run ({record} is missing)")
        elif (out / "last.pt").exists():
            raise ValueError(f"{out} already holds a training run ({out / 'last.pt'}): choose another --out")
        write_yaml_atomic(record, plan)
    pre_dir = out / PRETRAIN_DIR
    if not (out / "last.pt").is_file():
        cfg1 = dataclasses.replace(cfg, train=dataclasses.replace(cfg.train, epochs=epochs1),
                                   data=dataclasses.replace(cfg.data, train_shares=None))
        train(cfg1, train_path=list(pretrain_paths), out_dir=pre_dir,
              resume=(pre_dir / "last.pt").is_file() or (resume and pre_dir.is_dir()), **kwargs)
    cfg2 = dataclasses.replace(cfg, model=dataclasses.replace(cfg.model, weights=str(pre_dir / "last.pt")))
    # --resume of a phase 2 stopped before it saved a checkpoint starts it again (train's rule).
    return train(cfg2, train_path=list(train_paths), out_dir=out, resume=resume or (out / "last.pt").is_file(),
                 weights_in_run=True, **kwargs)
