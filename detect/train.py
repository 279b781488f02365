"""``detect train``: the training run, its checkpoints and its run folder.

The run folder (``--out RUN``) holds ``config.yaml`` (the resolved config), ``last.pt`` (after
every epoch), ``best.pt`` (the epoch with the best validation value: segm AP for mask models,
bbox AP for box models, the lowest training loss without ``--val``), ``metrics.csv``,
``metrics.json`` and ``curves.png``.

Reproducibility: the sample order of epoch e comes from ``(seed, e)`` and the RNG is reseeded
from ``(seed, e, rank)`` when the epoch starts, so ``--resume`` from ``last.pt`` repeats what an
uninterrupted run would have done (up to non-deterministic GPU kernels). Ctrl-C writes
``last.pt`` with the batches done so far in the current epoch and the RNG state; resuming from
it continues with the next batch of the same order (exactly so with ``data.workers: 0`` in one
process; worker processes restart their augmentation streams).

Under ``torchrun --nproc_per_node N`` the same call trains with DistributedDataParallel: each
process trains on its share of every epoch, validation is split across processes, and only rank
0 writes files or shows a progress bar.
"""

from __future__ import annotations

import logging
import math
import os
import shutil
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import DataLoader, DistributedSampler, Sampler

from synthloc.cli import progress
from synthloc.config import to_dict
from synthloc.fileio import atomic_path, write_yaml_atomic

from . import distributed
from .checkpoint import category_names, load_checkpoint, save_checkpoint, spec_of
from .config import DetectConfig
from .data import CocoDetection, category_ids_by_name, collate, load_coco_images
from .depth_head import DepthOnlyImages
from .engine import RunningMean, make_optimizer, make_scheduler, resolve_device, train_steps
from .evaluate import evaluate_predictor
from .history import flatten_metrics, write_history
from .models import build_model, get_family
from .predict import Predictor
from .transforms import train_transforms
from .weights import initial_model, resolve_weights

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class TrainResult:
    """What a finished (or already complete) run reports."""

    run_dir: Path
    epochs: int
    best_epoch: int | None
    best_value: float | None
    monitor: str
    history: list[dict]
    stopped_early: bool = False


class _Skip(Sampler):
    """The indices of another sampler, less the first ``count`` (resuming inside an epoch)."""

    def __init__(self, sampler: Sampler, count: int) -> None:
        self.sampler, self.count = sampler, count

    def __iter__(self) -> Iterator[int]:
        iterator = iter(self.sampler)
        for _ in range(self.count):
            next(iterator, None)
        return iterator

    def __len__(self) -> int:
        return max(0, len(self.sampler) - self.count)


def epoch_seed(seed: int, epoch: int, rank: int) -> int:
    """The RNG seed of one process at the start of one epoch."""
    return int(np.random.SeedSequence([seed, epoch, rank]).generate_state(1)[0])


def train(cfg: DetectConfig, *, train_path: str | os.PathLike, out_dir: str | os.PathLike,
          val_path: str | os.PathLike | None = None, resume: bool = False, quiet: bool = False,
          depth_labels: str | os.PathLike | None = None, depth_images: str | os.PathLike | None = None) -> TrainResult:
    """Train a detector; the Python form of ``detect train``.

    Args:
        cfg: the resolved config.
        train_path: training COCO file.
        out_dir: the run folder.
        val_path: validation COCO file (validated with COCOeval after every epoch).
        resume: continue from ``out_dir/last.pt``.
        quiet: no progress bar.
        depth_labels: a folder of depth labels (``<image stem>.pfm``) of the training images
            and of ``depth_images``, for a model with a depth head (``model.depth_head``).
        depth_images: a folder of images without annotations whose labels are in
            ``depth_labels``: each step adds a batch of them to the depth head's loss only.

    Raises:
        FileNotFoundError: missing data, or ``resume`` without ``last.pt``.
        ValueError: bad data or config, a run folder that already holds a run (without
            ``resume``), a checkpoint of another model, CUDA asked for where there is none.
        KeyboardInterrupt: after ``last.pt`` has been written.
    """
    world = distributed.world_from_env()
    device = resolve_device(cfg.train.device, world.local_rank)
    distributed.init(world, device)
    try:
        return _Run(cfg, world, device, Path(train_path), Path(out_dir),
                    Path(val_path) if val_path is not None else None, resume, quiet, depth_labels, depth_images).run()
    finally:
        distributed.shutdown(world)


class _Run:
    """One training run's state; ``run()`` is the epoch loop."""

    def __init__(self, cfg: DetectConfig, world: distributed.World, device: torch.device, train_path: Path,
                 out_dir: Path, val_path: Path | None, resume: bool, quiet: bool, depth_labels=None,
                 depth_images=None) -> None:
        self.cfg, self.world, self.device, self.out, self.quiet = cfg, world, device, out_dir, quiet
        last = out_dir / "last.pt"
        ckpt = None
        if resume:
            if not last.is_file():
                raise FileNotFoundError(f"--resume: no checkpoint {last} to resume from "
                                        f"(train without --resume to start a run in {out_dir})")
            ckpt = load_checkpoint(last)
        elif last.exists():
            raise ValueError(f"{out_dir} already holds a training run ({last}): pass --resume to continue it, "
                             "or choose another --out")
        family = get_family(cfg.model.name)
        if (depth_labels is not None or depth_images is not None) and cfg.model.depth_head == "none":
            raise ValueError("--depth-labels/--depth-images train a depth head: pass --depth-head inverse (or metres)")
        if depth_images is not None and depth_labels is None:
            raise ValueError(f"--depth-images {depth_images} needs --depth-labels (the folder of their depth maps)")
        transforms = train_transforms(cfg.data.augment, cfg.model.image_size)
        self.train_set = CocoDetection(train_path, with_masks=family.has_masks, transforms=transforms,
                                       depth_dir=depth_labels)
        self.depth_set = None if depth_images is None else DepthOnlyImages(depth_images, depth_labels, transforms,
                                                                            with_masks=family.has_masks)
        if cfg.model.depth_head != "none" and depth_labels is None:
            log.warning("model.depth_head %s without --depth-labels: the depth head is not trained",
                        cfg.model.depth_head)
        self.categories = self.train_set.categories
        names = self.train_set.category_names
        self.val = load_coco_images(val_path) if val_path is not None else None
        if self.val is not None:  # categories checked now rather than after the first epoch
            category_ids_by_name(names, self.val.categories, str(val_path))
        if ckpt is not None:
            self.spec = spec_of(ckpt, last)
            if (self.spec.name, self.spec.backbone) != (cfg.model.name, cfg.model.backbone):
                raise ValueError(f"{last} is a checkpoint of {self.spec.name}/{self.spec.backbone}, but the config "
                                 f"asks for {cfg.model.name}/{cfg.model.backbone}: resume with the run's own "
                                 "model (drop --model/--backbone) or start a new run")
            saved = {k: v for k, v in ckpt.get("config", {}).get("model", {}).items() if k != "weights"}
            changed = sorted(k for k, v in to_dict(cfg.model).items() if k in saved and saved[k] != v)
            if changed:
                keys = ", ".join(f"model.{k}" for k in changed)
                raise ValueError(f"--resume keeps the run's model settings, but {keys} differ from {last}'s: "
                                 "drop those options or start a new run")
            if category_names(ckpt) != names:
                raise ValueError(f"{last} was trained on categories {category_names(ckpt)}, but {train_path} has "
                                 f"{names}: resume on the same training data")
            self.model = build_model(self.spec)
            self.model.load_state_dict(ckpt["model"])
        else:
            weights = resolve_weights(cfg.model.weights, cfg.model.name, cfg.model.backbone, names)
            torch.manual_seed(cfg.train.seed)  # the same initial heads on every process
            spec_fields = {k: v for k, v in to_dict(cfg.model).items() if k != "weights"}
            self.model, self.spec = initial_model(weights, num_classes=len(names) + 1, **spec_fields)
        self.model.to(device)
        self.ddp = self.model
        if world.distributed:
            self.ddp = torch.nn.parallel.DistributedDataParallel(
                self.model, device_ids=[device.index] if device.type == "cuda" else None)
        self.optimizer = make_optimizer(self.model, cfg.optim)
        per_process = math.ceil(len(self.train_set) / world.size)
        self.steps_per_epoch = math.ceil(per_process / cfg.data.batch_size)
        self.scheduler = make_scheduler(self.optimizer, cfg.optim, self.steps_per_epoch, cfg.train.epochs)
        self.use_amp = cfg.optim.amp and device.type == "cuda"
        self.scaler = torch.amp.GradScaler(device.type, enabled=self.use_amp)
        self.monitor = ("segm_AP" if family.has_masks else "bbox_AP") if self.val is not None else "loss"
        self.epoch, self.step_in_epoch = 0, 0
        self.history: list[dict] = []
        self.best = {"value": None, "epoch": None, "stale": 0}
        self.resumed_rng = None
        if ckpt is not None:
            self.optimizer.load_state_dict(ckpt["optimizer"])
            self.scheduler.load_state_dict(ckpt["scheduler"])
            self.scaler.load_state_dict(ckpt["scaler"])
            self.epoch, self.step_in_epoch = int(ckpt["epoch"]), int(ckpt.get("step_in_epoch", 0))
            self.history = list(ckpt.get("history", []))
            self.best = dict(ckpt.get("best", self.best))
            self.resumed_rng = ckpt.get("rng") if world.size == 1 else None
            log.info("resuming %s at epoch %d%s", last, self.epoch + 1,
                     f", batch {self.step_in_epoch + 1}" if self.step_in_epoch else "")
        log.info("training %s/%s on %d images (%d without objects) of %s, %d categories, on %s%s",
                 self.spec.name, self.spec.backbone, len(self.train_set), self.train_set.num_negatives,
                 train_path, len(names), device, f" x {world.size} processes" if world.distributed else "")

    # ------------------------------------------------------------------------------ the loop
    def run(self) -> TrainResult:
        cfg, world = self.cfg, self.world
        if world.is_main:
            self.out.mkdir(parents=True, exist_ok=True)
            write_yaml_atomic(self.out / "config.yaml", to_dict(cfg))
        if self.epoch >= cfg.train.epochs:
            log.info("%s already has %d of %d epochs: raise --epochs to train on", self.out, self.epoch,
                     cfg.train.epochs)
        stopped_early = False
        while self.epoch < cfg.train.epochs:
            row = self._train_epoch()
            if self.val is not None:
                started = time.perf_counter()
                metrics = self._validate()
                row.update(flatten_metrics(metrics))
                row["val_time_s"] = round(time.perf_counter() - started, 2)
            self.history.append(row)
            improved = self._update_best(row)
            self.epoch, self.step_in_epoch = self.epoch + 1, 0
            if world.is_main:
                self._save(self.out / "last.pt")
                if improved or not (self.out / "best.pt").exists():
                    _copy_atomic(self.out / "last.pt", self.out / "best.pt")
                write_history(self.out, self.history)
            log.info("epoch %d/%d: %s", self.epoch, cfg.train.epochs, _summary(row, self.monitor, improved))
            patience = cfg.train.early_stopping_patience
            if patience is not None and self.best["stale"] >= patience and self.epoch < cfg.train.epochs:
                log.info("early stopping: no better %s for %d epochs (best %.4f at epoch %d)", self.monitor,
                         patience, self.best["value"], self.best["epoch"])
                stopped_early = True
                break
        distributed.barrier(world)
        return TrainResult(self.out, self.epoch, self.best["epoch"], self.best["value"], self.monitor,
                           list(self.history), stopped_early)

    def _train_epoch(self) -> dict:
        cfg, world, epoch = self.cfg, self.world, self.epoch
        sampler = DistributedSampler(self.train_set, num_replicas=world.size, rank=world.rank, shuffle=True,
                                     seed=cfg.train.seed)
        sampler.set_epoch(epoch)
        skip = self.step_in_epoch
        seed = epoch_seed(cfg.train.seed, epoch, world.rank)
        if skip and self.resumed_rng is not None:
            torch.set_rng_state(self.resumed_rng)  # where the interrupted epoch had got to
        else:
            torch.manual_seed(seed)
        self.resumed_rng = None
        loader = DataLoader(self.train_set, batch_size=cfg.data.batch_size,
                            sampler=_Skip(sampler, skip * cfg.data.batch_size), num_workers=cfg.data.workers,
                            collate_fn=collate, pin_memory=self.device.type == "cuda",
                            generator=torch.Generator().manual_seed(seed))
        bar = progress(loader, quiet=self.quiet or not world.is_main, total=len(loader),
                       desc=f"epoch {epoch + 1}/{cfg.train.epochs}", unit="batch")
        running = RunningMean()
        self.ddp.train()
        started = time.perf_counter()
        try:
            for losses in train_steps(self.ddp, self.optimizer, self.scheduler, self.scaler, bar, self.device,
                                      amp=self.use_amp, grad_clip_norm=cfg.optim.grad_clip_norm,
                                      extra_losses=self._depth_only_losses(seed)):
                self.step_in_epoch += 1
                running.add(losses)
                bar.set_postfix(running.short(), refresh=False)
        except KeyboardInterrupt:
            if world.is_main and self.step_in_epoch > 0:
                self._save(self.out / "last.pt")
                log.warning("interrupted in epoch %d after %d of %d batches: saved %s; continue with --resume",
                            epoch + 1, self.step_in_epoch, self.steps_per_epoch, self.out / "last.pt")
            raise
        finally:
            bar.close()
        elapsed = time.perf_counter() - started
        losses = distributed.mean(world, running.means())
        images = running.count * cfg.data.batch_size * world.size
        return {"epoch": epoch + 1, "lr": self.optimizer.param_groups[0]["lr"], "time_s": round(elapsed, 2),
                "images_per_s": round(images / elapsed, 3) if elapsed > 0 else None,
                **{k: round(v, 5) for k, v in losses.items()}}

    def _depth_only_losses(self, seed: int):
        """Per step, the depth loss of the next batch of ``--depth-images`` (cycling), or None."""
        if self.depth_set is None or len(self.depth_set) == 0:
            return None
        generator = torch.Generator().manual_seed(seed + 1)

        def batches():
            while True:
                yield from DataLoader(self.depth_set, batch_size=self.cfg.data.batch_size, shuffle=True,
                                      num_workers=0, collate_fn=collate, generator=generator)

        stream = batches()

        def losses() -> dict:
            images, targets = next(stream)
            images = [image.to(self.device, non_blocking=True) for image in images]
            targets = [{k: v.to(self.device) if isinstance(v, torch.Tensor) else v for k, v in t.items()}
                       for t in targets]
            return self.model.depth_losses(images, targets)

        return losses

    def _validate(self) -> dict:
        predictor = Predictor(self.model, self.spec, self.categories, device=self.device,
                              score_threshold=self.spec.score_threshold, batch_size=self.cfg.data.batch_size)
        wrap = None
        if self.world.is_main and not self.quiet:
            wrap = lambda it, total: progress(it, total=total, desc="validation", unit="batch")  # noqa: E731
        try:
            return evaluate_predictor(predictor, self.val, world=self.world, workers=self.cfg.data.workers,
                                      wrap=wrap)
        finally:
            self.model.train()

    def _update_best(self, row: dict) -> bool:
        value = row.get(self.monitor)
        if value is None:
            self.best["stale"] += 1
            return False
        lower_better = self.monitor == "loss"
        best = self.best["value"]
        delta = self.cfg.train.min_delta
        improved = best is None or (value < best - delta if lower_better else value > best + delta)
        if improved:
            self.best = {"value": value, "epoch": row["epoch"], "stale": 0}
        else:
            self.best["stale"] += 1
        return improved

    def _save(self, path: Path) -> None:
        save_checkpoint(path, {
            "model_spec": to_dict(self.spec),
            "categories": self.categories,
            "model": self.model.state_dict(),
            "config": to_dict(self.cfg),
            "epoch": self.epoch,
            "step_in_epoch": self.step_in_epoch,
            "optimizer": self.optimizer.state_dict(),
            "scheduler": self.scheduler.state_dict(),
            "scaler": self.scaler.state_dict(),
            "rng": torch.get_rng_state(),
            "history": self.history,
            "best": self.best,
            "monitor": self.monitor,
        })


def _copy_atomic(source: Path, target: Path) -> None:
    """Make ``target`` hold ``source``'s bytes: a hard link where the filesystem allows one.

    ``last.pt`` is only ever replaced by a rename, never rewritten in place, so a link keeps this
    epoch's checkpoint under ``best.pt`` when ``last.pt`` moves on, without copying it.
    """
    with atomic_path(target) as tmp:
        tmp.unlink()
        try:
            os.link(source, tmp)
        except OSError:  # no hard links here (some network and FAT filesystems)
            shutil.copyfile(source, tmp)


def _summary(row: dict, monitor: str, improved: bool) -> str:
    parts = [f"loss {row['loss']:.4f}"]
    for key in ("bbox_AP", "segm_AP"):
        if key in row:
            parts.append(f"{key.replace('_', ' ')} " + ("-" if row[key] is None else f"{row[key]:.4f}"))
    parts.append(f"{row['time_s']:.1f} s")
    if improved:
        parts.append(f"best {monitor} so far")
    return ", ".join(parts)
