"""The training step, the optimiser and the learning-rate schedule (no files, no printing).

``train_steps`` is a generator: it runs one optimisation step per batch and yields that step's
losses, so the caller (``detect.train``) counts completed steps, shows them, and knows exactly
where it stands when Ctrl-C arrives.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Iterator, Sequence

import torch
from torch import nn

from .config import OptimConfig


def resolve_device(text: str, local_rank: int = 0) -> torch.device:
    """``auto`` (CUDA when present), ``cpu``, ``cuda`` or ``cuda:N`` as a torch device.

    Under torchrun, ``cuda``/``auto`` pick the process's ``LOCAL_RANK`` GPU.

    Raises:
        ValueError: CUDA asked for where there is none, or an unknown device name.
    """
    if text == "auto":
        text = "cuda" if torch.cuda.is_available() else "cpu"
    if text == "cpu":
        return torch.device("cpu")
    if text == "cuda" or text.startswith("cuda:"):
        if not torch.cuda.is_available():
            raise ValueError(f"--device {text}: CUDA is not available on this machine "
                             "(torch.cuda.is_available() is False): use --device cpu or --device auto")
        index = int(text.split(":")[1]) if ":" in text else local_rank
        if index >= torch.cuda.device_count():
            raise ValueError(f"--device {text}: this machine has {torch.cuda.device_count()} CUDA device(s)")
        torch.cuda.set_device(index)
        return torch.device("cuda", index)
    raise ValueError(f"--device {text!r}: expected auto, cpu, cuda or cuda:N")


def make_optimizer(model: nn.Module, cfg: OptimConfig) -> torch.optim.Optimizer:
    """SGD with momentum or AdamW over the trainable parameters.

    Weight decay is not applied to norm layers and biases (1-d parameters).
    """
    decay, no_decay = [], []
    for param in model.parameters():
        if param.requires_grad:
            (no_decay if param.ndim <= 1 else decay).append(param)
    groups = [{"params": decay, "weight_decay": cfg.weight_decay}, {"params": no_decay, "weight_decay": 0.0}]
    if cfg.name == "sgd":
        return torch.optim.SGD(groups, lr=cfg.lr, momentum=cfg.momentum)
    return torch.optim.AdamW(groups, lr=cfg.lr)


def warmup_steps(cfg: OptimConfig, total_steps: int) -> int:
    """Iterations of warm-up in a run of ``total_steps``: ``warmup_iters``, at most
    ``warmup_fraction`` of the run."""
    if cfg.warmup_fraction is None:
        return cfg.warmup_iters
    return min(cfg.warmup_iters, int(cfg.warmup_fraction * total_steps))


def milestone_steps(cfg: OptimConfig, steps_per_epoch: int, total_steps: int) -> list[int]:
    """The iterations from which the multistep schedule has decayed once more (see OptimConfig)."""
    if cfg.milestones_are_fractions:
        return [round(m * total_steps) for m in cfg.milestones]
    return [int(m) * max(1, steps_per_epoch) for m in cfg.milestones]


def lr_factor(step: int, cfg: OptimConfig, steps_per_epoch: int, total_steps: int) -> float:
    """Learning-rate multiplier at optimisation step ``step`` (0-based).

    Linear warm-up from ``warmup_factor`` over ``warmup_steps``, times the schedule:
    ``multistep`` multiplies by ``gamma`` once per milestone passed (``milestone_steps``),
    ``cosine`` follows half a cosine from 1 at step 0 to 0 at ``total_steps``, ``constant``
    stays 1.
    """
    warmup, warmup_total = 1.0, warmup_steps(cfg, total_steps)
    if step < warmup_total:
        alpha = step / warmup_total
        warmup = cfg.warmup_factor * (1.0 - alpha) + alpha
    if cfg.schedule == "multistep":
        decay = cfg.gamma ** sum(1 for m in milestone_steps(cfg, steps_per_epoch, total_steps) if step >= m)
    elif cfg.schedule == "cosine":
        decay = 0.5 * (1.0 + math.cos(math.pi * min(step, total_steps) / max(1, total_steps)))
    else:
        decay = 1.0
    return warmup * decay


def make_scheduler(optimizer: torch.optim.Optimizer, cfg: OptimConfig, steps_per_epoch: int,
                   epochs: int) -> torch.optim.lr_scheduler.LambdaLR:
    """A per-step ``LambdaLR`` of ``lr_factor`` (its state is just the step count)."""
    total = steps_per_epoch * epochs
    return torch.optim.lr_scheduler.LambdaLR(optimizer, lambda step: lr_factor(step, cfg, steps_per_epoch, total))


def train_steps(model: nn.Module, optimizer: torch.optim.Optimizer, scheduler, scaler: torch.amp.GradScaler,
                batches: Iterable, device: torch.device, *, amp: bool, grad_clip_norm: float | None,
                extra_losses: Callable[[], dict[str, torch.Tensor]] | None = None) -> Iterator[dict[str, float]]:
    """Train on each batch of ``batches``; yield the step's losses after each update.

    Args:
        model: a torchvision detector (or its DDP wrapper) in training mode.
        optimizer, scheduler, scaler: stepped once per batch.
        batches: ``(images, targets)`` pairs as ``collate`` makes them.
        device: where to compute.
        amp: autocast to float16 (CUDA only; ignored elsewhere).
        grad_clip_norm: clip the global gradient norm, or None.
        extra_losses: called once per step after the model's forward pass; its losses join the
            step's (e.g. a depth head's loss on images without annotations).

    Yields:
        ``{"loss": total, "<name>": component, ...}`` as floats.

    Raises:
        ValueError: a loss became NaN or infinite (the message says what to change).
    """
    use_amp = amp and device.type == "cuda"
    params = [p for group in optimizer.param_groups for p in group["params"]]
    for images, targets in batches:
        images = [image.to(device, non_blocking=True) for image in images]
        targets = [_to_device(t, device) for t in targets]
        with torch.autocast(device_type=device.type, enabled=use_amp):
            losses = model(images, targets)
            if extra_losses is not None:
                losses = {**losses, **extra_losses()}
            total = sum(losses.values())
        value = float(total.detach())
        if not math.isfinite(value):
            raise ValueError(f"training diverged (loss {value}, components "
                             f"{ {k: round(float(v), 4) for k, v in losses.items()} }): lower --lr, "
                             "lengthen optim.warmup_iters or set optim.grad_clip_norm")
        optimizer.zero_grad(set_to_none=True)
        scaler.scale(total).backward()
        if grad_clip_norm is not None:
            scaler.unscale_(optimizer)
            torch.nn.utils.clip_grad_norm_(params, grad_clip_norm)
        scaler.step(optimizer)
        scaler.update()
        scheduler.step()
        yield {"loss": value, **{k: float(v.detach()) for k, v in losses.items()}}


def _to_device(target: dict, device: torch.device) -> dict:
    return {k: v.to(device, non_blocking=True) if isinstance(v, torch.Tensor) else v for k, v in target.items()}


class RunningMean:
    """Means of named values over the steps seen so far (the progress bar's losses)."""

    def __init__(self) -> None:
        self.sums: dict[str, float] = {}
        self.count = 0

    def add(self, values: dict[str, float]) -> None:
        for k, v in values.items():
            self.sums[k] = self.sums.get(k, 0.0) + v
        self.count += 1

    def means(self) -> dict[str, float]:
        return {k: v / max(1, self.count) for k, v in self.sums.items()}

    def short(self, keys: Sequence[str] | None = None) -> dict[str, str]:
        """Compact strings for a tqdm postfix."""
        means = self.means()
        return {k.replace("loss_", ""): f"{means[k]:.3f}" for k in (keys or means)}
