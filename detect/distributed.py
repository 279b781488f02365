"""Running under ``torchrun``: process-group set-up and the few collectives training needs.

``torchrun --nproc_per_node N -m detect train ...`` (or ``torchrun ... $(which detect) train``)
sets ``WORLD_SIZE``, ``RANK`` and ``LOCAL_RANK``; the same command without torchrun is a world of
one, where every helper here is a no-op. The backend is NCCL on CUDA and gloo on CPU.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any

import torch
import torch.distributed as dist


@dataclass(frozen=True)
class World:
    """This process's place among the training processes."""

    rank: int = 0
    size: int = 1
    local_rank: int = 0

    @property
    def is_main(self) -> bool:
        return self.rank == 0

    @property
    def distributed(self) -> bool:
        return self.size > 1


def world_from_env() -> World:
    """The world torchrun describes in the environment (a world of one without torchrun)."""
    size = int(os.environ.get("WORLD_SIZE", "1"))
    if size <= 1:
        return World()
    return World(rank=int(os.environ["RANK"]), size=size, local_rank=int(os.environ.get("LOCAL_RANK", "0")))


def init(world: World, device: torch.device) -> None:
    """Join the process group (once) when there is more than one process."""
    if world.distributed and not dist.is_initialized():
        dist.init_process_group(backend="nccl" if device.type == "cuda" else "gloo")


def shutdown(world: World) -> None:
    if world.distributed and dist.is_initialized():
        dist.destroy_process_group()


def barrier(world: World) -> None:
    if world.distributed:
        dist.barrier()


def gather_lists(world: World, items: list) -> list:
    """Concatenate every process's list (in rank order) on every process."""
    if not world.distributed:
        return list(items)
    gathered: list[Any] = [None] * world.size
    dist.all_gather_object(gathered, items)
    return [item for part in gathered for item in part]


def broadcast(world: World, obj: Any) -> Any:
    """Rank 0's value of ``obj`` on every process."""
    if not world.distributed:
        return obj
    box = [obj]
    dist.broadcast_object_list(box, src=0)
    return box[0]


def mean(world: World, values: dict[str, float]) -> dict[str, float]:
    """Average a dict of floats over the processes (same keys everywhere)."""
    parts = gather_lists(world, [values])
    return {k: sum(p[k] for p in parts) / len(parts) for k in values}
