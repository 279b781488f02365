"""``ShareSampler``: one epoch of several training files at stated shares (``--train-share``).

``detect train --train REAL.json SYN.json --train-share 0.5 0.5`` draws half of every epoch's
samples from each file, whatever their sizes, instead of every image once (where 10 photos
beside 300 synthetic images would be 3 % of the steps). docs/detect.md, "Recipes".
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence

import numpy as np
from torch.utils.data import Sampler


class ShareSampler(Sampler):
    """One epoch of a ``ConcatDataset``'s indices, ``shares[i]`` of them from part i.

    The epoch has as many samples as the parts have images together (so steps per epoch, the
    schedule and ``--epochs`` mean what they mean without shares). Part i gets
    ``round(share_i * total)`` of them: its images in a new random order on every pass through
    it (a small part is repeated, a large one covered in part), then all are shuffled together.
    The order depends only on ``(seed, epoch)``; under DistributedDataParallel each process
    takes every ``num_replicas``-th index (padded as ``DistributedSampler`` pads).
    """

    def __init__(self, sizes: Sequence[int], shares: Sequence[float], *, seed: int = 0, num_replicas: int = 1,
                 rank: int = 0) -> None:
        if len(sizes) != len(shares):
            raise ValueError(f"--train-share: {len(shares)} shares for {len(sizes)} --train files: "
                             "expected one share per file")
        if any(n == 0 for n in sizes):
            raise ValueError("--train-share: a --train file without images can have no share")
        self.sizes, self.seed, self.num_replicas, self.rank = list(sizes), seed, num_replicas, rank
        total = sum(self.sizes)
        weights = np.asarray(shares, dtype=np.float64) / float(np.sum(shares))
        counts = np.floor(weights * total).astype(int)
        for i in np.argsort(-(weights * total - counts))[: total - int(counts.sum())]:
            counts[i] += 1  # largest remainders: the counts add up to the total
        self.counts = counts.tolist()
        self.total = total
        self.epoch = 0

    def set_epoch(self, epoch: int) -> None:
        self.epoch = epoch

    def epoch_indices(self) -> list[int]:
        """All processes' indices of this epoch (the same on every process)."""
        rng = np.random.default_rng([self.seed, self.epoch, 7919])
        indices, offset = [], 0
        for size, count in zip(self.sizes, self.counts):
            passes = -(-count // size)
            order = np.concatenate([rng.permutation(size) for _ in range(passes)])[:count]
            indices.append(order + offset)
            offset += size
        out = np.concatenate(indices)
        return rng.permutation(out).tolist()

    def __iter__(self) -> Iterator[int]:
        indices = self.epoch_indices()
        per_process = len(self)
        indices += indices[: per_process * self.num_replicas - len(indices)]
        return iter(indices[self.rank::self.num_replicas])

    def __len__(self) -> int:
        return -(-self.total // self.num_replicas)
