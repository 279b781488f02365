"""``detect train``: the training run, its checkpoints and its run folder.

The run folder (``--out RUN``) holds ``config.yaml`` (the resolved config), ``last.pt`` (after
every epoch), ``best.pt`` (the epoch with the best validation value: segm AP for mask models,
bbox AP for box models, the lowest training loss without ``--val``), ``metrics.csv``,
``metrics.json`` and ``curves.png``.

Reproducibility: the sample order of epoch e comes from ``(seed, e)`` and the RNG is reseeded
from ``(seed, e, rank)`` when the epoch starts, so ``--resume`` from ``last.pt`` repeats what an
uninterrupted run would have done (up to non-deterministic GPU kernels). Ctrl-C lets the batch
in progress finish, then writes ``last.pt`` as it stands after that batch: the batches done in
the current epoch, the RNG state, and the epoch's running losses and time. Resuming from it
continues with the next batch of the same order, so parameters, BatchNorm statistics,
optimizer state and the epoch's row of metrics.csv (but its time) equal an uninterrupted run's
exactly with ``data.workers: 0``; worker processes restart their augmentation streams, so with
workers > 0 the same images follow in the same order, augmented with other random draws. A
second Ctrl-C stops at once and saves nothing (``last.pt`` stays as saved before; a run that
saved none yet starts again from epoch 1 with ``--resume``). The run folder is locked while a
run writes it, and its record (``synthloc.outputs``) lists the files above: a folder holds a run
when the record says so (or, from before the record, when it has ``last.pt``), and its files
are never replaced by a new run. Temporary files a killed save leaves (``.last.pt.*.tmp.pt``)
are removed when the run starts again. A full disk stops the run with a line naming the file
and the epoch that ``--resume`` continues from.

Under ``torchrun --nproc_per_node N`` the same call trains with DistributedDataParallel: each
process trains on its share of every epoch, validation is split across processes, and only rank
0 writes files or shows a progress bar.
"""

from __future__ import annotations

import contextlib
import logging
import math
import os
import shutil
import signal
import threading
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import DataLoader, DistributedSampler, Sampler

from synthloc import outputs
from synthloc.config import to_dict
from synthloc.errors import DiskFullError
from synthloc.fileio import atomic_path, check_outputs_apart, write_yaml_atomic
from synthloc.progress import progress

from . import distributed, run_folder
from .checkpoint import category_names, load_checkpoint, save_checkpoint, spec_of
from .config import DetectConfig, resumed_config
from .data import CocoDetectionSets, DepthOnlyImages, category_ids_by_name, collate, load_coco_images, worker_errors
from .depth_head import check_label_owners, label_folders
from .engine import RunningMean, make_optimizer, make_scheduler, resolve_device, train_steps
from .evaluate import evaluate_predictor
from .history import flatten_metrics, write_history
from .models import build_model, get_family
from .predict import Predictor
from .sampling import ShareSampler
from .transforms import train_transforms
from .weights import KEYWORDS, initial_model, parse_weights, resolve_weights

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


def train(cfg: DetectConfig, *, train_path: str | os.PathLike | Sequence[str | os.PathLike],
          out_dir: str | os.PathLike,
          val_path: str | os.PathLike | None = None, resume: bool = False, quiet: bool = False,
          depth_labels: str | os.PathLike | Sequence[str | os.PathLike] | None = None,
          depth_images: str | os.PathLike | None = None,
          inputs: Sequence[tuple[str, str | os.PathLike | None]] = (), weights_in_run: bool = False) -> TrainResult:
    """Train a detector; the Python form of ``detect train``.

    Args:
        cfg: the resolved config.
        train_path: training COCO file, or several (trained on as one set: synthetic images
            and real photos, say; same categories in each).
        out_dir: the run folder.
        val_path: validation COCO file (validated with COCOeval after every epoch).
        resume: continue from ``out_dir/last.pt``.
        quiet: no progress bar.
        depth_labels: for a model with a depth head (``model.depth_head``), the folder of depth
            labels of the training images and of ``depth_images``, or one folder per source
            (each ``train_path``, then ``depth_images``; ``"none"``: a source without labels).
            A label is named by its image's path relative to its source with the suffix
            ``.pfm``; one label file that two images would share is refused.
        depth_images: a folder of images without annotations, with labels: each step adds a
            batch of them to the depth head's loss only.
        inputs: ``(option, path)`` of further files the run is made from (its ``--config``),
            which, like the data and ``--weights``, the run folder must not hold.
        weights_in_run: ``model.weights`` is phase 1 of this run (``RUN/pretrain/last.pt``,
            ``detect.recipes.train_phases``), which this training never writes: the run
            folder may hold it.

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
        paths = [train_path] if isinstance(train_path, (str, os.PathLike)) else list(train_path)
        # The run folder is locked for the run (rank 0 writes it); its record says a run is here.
        with run_folder.open_run_folder(out_dir, resume, lock=world.is_main) as folder:
            return _Run(cfg, world, device, [Path(p) for p in paths], Path(out_dir),
                        Path(val_path) if val_path is not None else None, resume, quiet, depth_labels,
                        depth_images, inputs, weights_in_run, folder).run()
    finally:
        distributed.shutdown(world)


class _Run:
    """One training run's state; ``run()`` is the epoch loop."""

    def __init__(self, cfg: DetectConfig, world: distributed.World, device: torch.device, train_paths: list[Path],
                 out_dir: Path, val_path: Path | None, resume: bool, quiet: bool, depth_labels=None,
                 depth_images=None, inputs: Sequence[tuple[str, str | os.PathLike | None]] = (),
                 weights_in_run: bool = False, folder: outputs.OutputFolder | None = None) -> None:
        self.cfg, self.world, self.device, self.out, self.quiet = cfg, world, device, out_dir, quiet
        self.folder = folder  # the opened run folder (None: the caller vouches for it)
        last = out_dir / "last.pt"
        ckpt = self._checkpoint_to_resume(last, resume)  # may take settings from the resumed run's config
        family = get_family(self.cfg.model.name)
        train_path = ", ".join(str(p) for p in train_paths)  # for messages
        self._load_data(train_paths, val_path, family.has_masks, depth_labels, depth_images, inputs, weights_in_run)
        if not resume and world.is_main:  # (other ranks could see what rank 0 has begun to write)
            run_folder.refuse_an_earlier_run(self.out, self.folder)
        if ckpt is not None:
            self._rebuild_model(ckpt, last, train_path)
        else:
            self._initial_model()
        self._distribute()
        self._optimisation()
        self.monitor = ("segm_AP" if family.has_masks else "bbox_AP") if self.val is not None else "loss"
        self.epoch, self.step_in_epoch = 0, 0
        self.history: list[dict] = []
        self.best = {"value": None, "epoch": None, "stale": 0}
        self.resumed_rng = None
        self.resumed_running = None
        if ckpt is not None:
            self._restore_state(ckpt, last)
        log.info("training %s/%s on %d images (%d without objects) of %s, %d categories, on %s%s",
                 self.spec.name, self.spec.backbone, len(self.train_set), self.train_set.num_negatives,
                 train_path, len(self.train_set.category_names), device,
                 f" x {world.size} processes" if world.distributed else "")

    def _checkpoint_to_resume(self, last: Path, resume: bool) -> dict | None:
        """``last.pt`` when resuming (None: a new run, or one to start again).

        A run folder is one whose record says a detect train run wrote it (or, from before the
        record, one with ``last.pt``); ``--resume`` of a run that saved no checkpoint yet (stopped
        by a second Ctrl-C in its first epoch) starts it again from epoch 1.
        """
        recorded = self.folder is not None and self.folder.recorded
        if resume:
            if last.is_file():
                ckpt = load_checkpoint(last)
                self.cfg = resumed_config(self.cfg, ckpt.get("config", {}))
                return ckpt
            if recorded:
                log.warning("--resume: the run in %s saved no checkpoint yet: starting it again from epoch 1", self.out)
                return None
            raise FileNotFoundError(f"--resume: no checkpoint {last} to resume from "
                                    f"(train without --resume to start a run in {self.out})")
        return None

    def _load_data(self, train_paths: list[Path], val_path: Path | None, with_masks: bool, depth_labels, depth_images,
                   inputs: Sequence[tuple[str, str | os.PathLike | None]] = (), weights_in_run: bool = False) -> None:
        """The training set (with depth labels when given), the depth-only images, and the
        validation set (its categories checked now rather than after the first epoch); the run
        folder, which gets config.yaml, checkpoints and metrics, must hold none of them."""
        cfg = self.cfg
        if (depth_labels is not None or depth_images is not None) and cfg.model.depth_head == "none":
            raise ValueError("--depth-labels/--depth-images train a depth head: pass --depth-head inverse (or metres)")
        if depth_images is not None and depth_labels is None:
            raise ValueError(f"--depth-images {depth_images} needs --depth-labels (the folder of their depth maps)")
        transforms = train_transforms(cfg.data.augment, cfg.model.image_size)
        folders = self._load_training_sets(train_paths, with_masks, transforms, depth_labels, depth_images)
        if cfg.model.depth_head != "none" and depth_labels is None:
            log.warning("model.depth_head %s without --depth-labels: the depth head is not trained",
                        cfg.model.depth_head)
        self.categories = self.train_set.categories
        shares = cfg.data.train_shares
        if shares is not None and len(shares) != len(train_paths):
            raise ValueError(f"--train-share {' '.join(map(str, shares))}: {len(shares)} shares for {len(train_paths)} "
                             "--train files: expected one share per file, in the same order")
        self.val = load_coco_images(val_path) if val_path is not None else None
        if self.val is not None:
            category_ids_by_name(self.train_set.category_names, self.val.categories, str(val_path))
        weights_file = None if parse_weights(cfg.model.weights) in KEYWORDS or weights_in_run else cfg.model.weights
        check_outputs_apart(
            [*(("--train", p) for p in train_paths), ("--val", val_path), ("--weights", weights_file),
             *(("--depth-labels", f) for f in folders), ("--depth-images", depth_images), *inputs]
            + [("image", p) for part in self.train_set.sets for p in part.source.image_paths]
            + [("image", p) for p in (self.val.image_paths if self.val is not None else ())],
            folders=[("--out", self.out)])

    def _load_training_sets(self, train_paths: list[Path], with_masks: bool, transforms, depth_labels,
                            depth_images) -> list[Path | None]:
        """``train_set`` and ``depth_set``, each source with its depth label folder (one for all,
        or one per source: the ``--train`` files, then ``--depth-images``); a label file that two
        images would share, across sources too, is refused. Returns the folders."""
        sources = [f"--train {p}" for p in train_paths]
        sources += [] if depth_images is None else [f"--depth-images {depth_images}"]
        folders = label_folders(depth_labels, sources)
        self.train_set = CocoDetectionSets(train_paths, with_masks=with_masks, transforms=transforms,
                                           depth_dirs=folders[:len(train_paths)])
        self.depth_set = None
        labelled = [(what, part.records, part.depth_files) for what, part in zip(sources, self.train_set.sets)
                    if part.depth_files is not None]
        if depth_images is not None:
            if folders[-1] is None:
                raise ValueError(f"--depth-images {depth_images}: its --depth-labels folder is 'none': expected the "
                                 "folder of their depth maps")
            self.depth_set = DepthOnlyImages(depth_images, folders[-1], transforms, with_masks=with_masks)
            labelled.append((sources[-1], [r for r, _ in self.depth_set.items], [f for _, f in self.depth_set.items]))
        check_label_owners(labelled)
        return folders

    def _rebuild_model(self, ckpt: dict, last: Path, train_path: Path) -> None:
        """The resumed run's model, after checking that the config and data are the run's own."""
        cfg, names = self.cfg, self.train_set.category_names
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

    def _initial_model(self) -> None:
        """A new run's model from ``model.weights`` (the same initial heads on every process)."""
        cfg, names = self.cfg, self.train_set.category_names
        weights = resolve_weights(cfg.model.weights, cfg.model.name, cfg.model.backbone, names)
        torch.manual_seed(cfg.train.seed)
        spec_fields = {k: v for k, v in to_dict(cfg.model).items() if k != "weights"}
        self.model, self.spec = initial_model(weights, num_classes=len(names) + 1, **spec_fields)

    def _distribute(self) -> None:
        """The model on its device, wrapped in DistributedDataParallel under torchrun."""
        self.model.to(self.device)
        self.ddp = self.model
        if self.world.distributed:
            self.ddp = torch.nn.parallel.DistributedDataParallel(
                self.model, device_ids=[self.device.index] if self.device.type == "cuda" else None)

    def _optimisation(self) -> None:
        """Optimiser, per-iteration schedule and AMP scaler."""
        cfg = self.cfg
        self.optimizer = make_optimizer(self.model, cfg.optim)
        per_process = math.ceil(len(self.train_set) / self.world.size)
        self.steps_per_epoch = math.ceil(per_process / cfg.data.batch_size)
        self.scheduler = make_scheduler(self.optimizer, cfg.optim, self.steps_per_epoch, cfg.train.epochs)
        self.use_amp = cfg.optim.amp and self.device.type == "cuda"
        self.scaler = torch.amp.GradScaler(self.device.type, enabled=self.use_amp)

    def _restore_state(self, ckpt: dict, last: Path) -> None:
        """Optimiser, schedule, scaler, position, history and best value of the resumed run."""
        self.optimizer.load_state_dict(ckpt["optimizer"])
        self.scheduler.load_state_dict(ckpt["scheduler"])
        self.scaler.load_state_dict(ckpt["scaler"])
        self.epoch, self.step_in_epoch = int(ckpt["epoch"]), int(ckpt.get("step_in_epoch", 0))
        self.history = list(ckpt.get("history", []))
        self.best = dict(ckpt.get("best", self.best))
        self.resumed_rng = ckpt.get("rng") if self.world.size == 1 else None
        self.resumed_running = ckpt.get("running") if self.step_in_epoch else None
        log.info("resuming %s at epoch %d%s", last, self.epoch + 1,
                 f", batch {self.step_in_epoch + 1}" if self.step_in_epoch else "")

    # ------------------------------------------------------------------------------ the loop
    def run(self) -> TrainResult:
        cfg, world = self.cfg, self.world
        if world.is_main:
            # Temporaries a kill -9 in a save left (.last.pt.*.tmp.pt) went when the folder was locked.
            self.out.mkdir(parents=True, exist_ok=True)
            if self.folder is not None:
                self.folder.record(run_folder.RUN_FILES)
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
                self._save_epoch(improved)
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
        if cfg.data.train_shares is not None:
            sampler = ShareSampler([len(part) for part in self.train_set.sets], cfg.data.train_shares,
                                   seed=cfg.train.seed, num_replicas=world.size, rank=world.rank)
        else:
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
        bar = progress(worker_errors(loader), quiet=self.quiet or not world.is_main, total=len(loader),
                       desc=f"epoch {epoch + 1}/{cfg.train.epochs}", unit="batch")
        running, earlier_s = RunningMean(), 0.0
        if skip and self.resumed_running is not None:  # the interrupted part of this epoch
            running.sums, running.count = dict(self.resumed_running["sums"]), int(self.resumed_running["count"])
            earlier_s = float(self.resumed_running["time_s"])
        self.resumed_running = None
        self.ddp.train()
        started = time.perf_counter()
        with _deferred_interrupt(world) as ctrl_c:
            try:
                for losses in train_steps(self.ddp, self.optimizer, self.scheduler, self.scaler, bar, self.device,
                                          amp=self.use_amp, grad_clip_norm=cfg.optim.grad_clip_norm,
                                          extra_losses=self._depth_only_losses(seed)):
                    self.step_in_epoch += 1
                    running.add(losses)
                    bar.set_postfix(running.short(), refresh=False)
                    if ctrl_c.stop_now():  # between batches: the state is exactly that of this batch's end
                        raise KeyboardInterrupt
            except BaseException as e:
                if not isinstance(e, KeyboardInterrupt) and not ctrl_c.requested:
                    raise  # (a worker killed by the same Ctrl-C fails the loader: still an interrupt)
                self._interrupted(running, earlier_s + time.perf_counter() - started, ctrl_c.forced)
                raise KeyboardInterrupt from None
            finally:
                bar.close()
        elapsed = earlier_s + time.perf_counter() - started
        losses = distributed.mean(world, running.means())
        images = running.count * cfg.data.batch_size * world.size
        return {"epoch": epoch + 1, "lr": self.optimizer.param_groups[0]["lr"], "time_s": round(elapsed, 2),
                "images_per_s": round(images / elapsed, 3) if elapsed > 0 else None,
                **{k: round(v, 5) for k, v in losses.items()}}

    def _save_epoch(self, improved: bool) -> None:
        """last.pt, best.pt (when improved) and the metrics after an epoch; a full disk is
        reported with what ``--resume`` will continue from (every file is written atomically,
        so the earlier last.pt stays whole when the new one cannot be written)."""
        last = self.out / "last.pt"
        try:
            self._save(last)
        except DiskFullError as e:
            kept = f"{last} is unchanged" if last.exists() else "no checkpoint is saved yet"
            raise DiskFullError(e.errno, f"{e}: epoch {self.epoch} is not saved and {kept}; free some space and "
                                "continue with --resume") from None
        try:
            if improved or not (self.out / "best.pt").exists():
                _copy_atomic(last, self.out / "best.pt")
            write_history(self.out, self.history)
        except DiskFullError as e:
            raise DiskFullError(e.errno, f"{e}: epoch {self.epoch} is saved in {last}; free some space and continue "
                                "with --resume") from None

    def _interrupted(self, running: RunningMean, elapsed_s: float, forced: bool) -> None:
        """Ctrl-C inside an epoch: save the state at the end of the last completed batch."""
        if not self.world.is_main:
            return
        last = self.out / "last.pt"
        if forced:
            log.warning("stopped at once in epoch %d, in the middle of batch %d: nothing saved (that batch was half "
                        "done); --resume %s", self.epoch + 1, self.step_in_epoch + 1,
                        f"continues from {last} as saved before" if last.exists() else
                        "starts the run again from epoch 1 (no checkpoint was saved yet)")
        elif self.step_in_epoch > 0:
            self._save(last, running={"sums": dict(running.sums), "count": running.count, "time_s": elapsed_s})
            log.warning("interrupted in epoch %d after %d of %d batches: saved %s; continue with --resume",
                        self.epoch + 1, self.step_in_epoch, self.steps_per_epoch, last)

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

    def _save(self, path: Path, running: dict | None = None) -> None:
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
            "running": running,
        })


class _CtrlC:
    """What Ctrl-C asked of a training epoch (see ``_deferred_interrupt``)."""

    def __init__(self, world: distributed.World) -> None:
        self.world, self.requested, self.forced = world, False, False

    def stop_now(self) -> bool:
        """Whether to stop after the batch just done (every process agrees, so none is left
        waiting for the others in the next batch's gradient exchange)."""
        if self.world.distributed:
            return any(distributed.gather_lists(self.world, [self.requested]))
        return self.requested


@contextlib.contextmanager
def _deferred_interrupt(world: distributed.World) -> Iterator[_CtrlC]:
    """Turn the first Ctrl-C into a request to stop after the current batch; a second stops at once.

    A Ctrl-C in the middle of a batch would leave its forward pass's BatchNorm statistics (and
    the RNG draws of the steps so far) in the model without the optimizer step: the checkpoint
    saved then is not the state after any batch, and resuming repeats the batch on top of it.
    Stopping between batches makes ``last.pt`` exactly the state after the last batch done.
    Only the main thread can receive signals; elsewhere Ctrl-C behaves as usual.
    """
    ctrl_c = _CtrlC(world)
    if threading.current_thread() is not threading.main_thread():
        yield ctrl_c
        return

    def on_ctrl_c(signum, frame):
        if ctrl_c.requested:
            ctrl_c.forced = True
            raise KeyboardInterrupt
        ctrl_c.requested = True
        log.warning("Ctrl-C: stopping after this batch and saving last.pt (Ctrl-C again to stop at once, unsaved)")

    previous = signal.signal(signal.SIGINT, on_ctrl_c)
    try:
        yield ctrl_c
    finally:
        signal.signal(signal.SIGINT, previous if previous is not None else signal.default_int_handler)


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
