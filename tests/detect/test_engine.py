"""Optimiser, schedule, device choice and the training step."""

import pytest
import torch

from detect.config import OptimConfig
from detect.data import CocoDetection, collate
from detect.engine import (lr_factor, make_optimizer, make_scheduler, milestone_steps, resolve_device,
                           train_steps, warmup_steps)
from detect.models import ModelSpec, build_model
from detect.transforms import AugmentConfig, train_transforms


def test_warmup_then_multistep_or_cosine():
    multistep = OptimConfig(warmup_iters=10, warmup_fraction=None, warmup_factor=0.1, schedule="multistep",
                            milestones=(2, 3), gamma=0.5)
    assert lr_factor(0, multistep, 10, 40) == pytest.approx(0.1)
    assert lr_factor(5, multistep, 10, 40) == pytest.approx(0.55)
    assert [lr_factor(s, multistep, 10, 40) for s in (10, 19, 20, 30, 39)] == [1.0, 1.0, 0.5, 0.25, 0.25]
    cosine = OptimConfig(warmup_iters=0, schedule="cosine")
    assert [lr_factor(s, cosine, 10, 40) for s in (0, 20, 40)] == pytest.approx([1.0, 0.5, 0.0])


def test_scheduler_steps_per_iteration():
    model = torch.nn.Linear(2, 2)
    cfg = OptimConfig(lr=0.1, warmup_iters=4, warmup_fraction=None, warmup_factor=0.5, schedule="constant")
    optimizer = make_optimizer(model, cfg)
    scheduler = make_scheduler(optimizer, cfg, steps_per_epoch=2, epochs=3)
    lrs = []
    for _ in range(5):
        lrs.append(optimizer.param_groups[0]["lr"])
        optimizer.step()
        scheduler.step()
    assert lrs == pytest.approx([0.05, 0.0625, 0.075, 0.0875, 0.1])
    assert [g["weight_decay"] for g in optimizer.param_groups] == [cfg.weight_decay, 0.0]  # biases undecayed


def test_the_schedule_follows_the_run_length():
    # The run: 30 epochs of 9 iterations with the defaults (warm-up 200 iterations,
    # milestones at 0.67 and 0.92 of the run).
    cfg = OptimConfig()
    steps_per_epoch, total = 9, 270
    factors = [lr_factor(s, cfg, steps_per_epoch, total) for s in range(total)]
    full = factors.index(1.0)
    first_decay = next(s for s in range(full, total) if factors[s] < 1.0)
    second_decay = next(s for s in range(first_decay, total) if factors[s] < factors[first_decay])
    assert full == warmup_steps(cfg, total) == 27  # leaves warm-up after a tenth of the run
    assert (first_decay, second_decay) == (181, 248) == tuple(milestone_steps(cfg, steps_per_epoch, total))
    assert factors[first_decay] == pytest.approx(0.1) and factors[-1] == pytest.approx(0.01)
    assert all(f == 1.0 for f in factors[full:first_decay])  # full rate for most of the run
    # Twelve epochs: the same fractions decay where torchvision's 1x does (after epochs 8 and 11).
    assert milestone_steps(cfg, 9, 108) == [72, 99]
    # A long run keeps warmup_iters.
    assert warmup_steps(cfg, 100_000) == 200


def test_whole_milestones_are_still_epochs_and_fractions_are_checked():
    epochs = OptimConfig(milestones=(8, 11))
    assert not epochs.milestones_are_fractions
    assert milestone_steps(epochs, 9, 270) == [72, 99]  # after epochs 8 and 11, whatever the length
    assert warmup_steps(OptimConfig(warmup_fraction=None), 270) == 200
    for bad in ((0.5, 8.0), (0.9, 0.5), (1.5,), (0.0, 0.5)):
        with pytest.raises(ValueError, match=r"^milestones: got .*, expected increasing fractions of the run"):
            OptimConfig(milestones=bad)
    with pytest.raises(ValueError, match=r"^warmup_fraction: got 1.5, expected a fraction of the run"):
        OptimConfig(warmup_fraction=1.5)


@pytest.mark.skipif(torch.cuda.is_available(), reason="this machine has CUDA")
def test_cuda_where_there_is_none_is_bad_input():
    with pytest.raises(ValueError, match="--device cuda: CUDA is not available.*use --device cpu or --device auto"):
        resolve_device("cuda")
    assert resolve_device("auto").type == "cpu"


def test_loss_falls_over_a_few_dozen_steps(tiny_coco):
    torch.manual_seed(0)
    augment = AugmentConfig(hflip_prob=0.0, scale_range=(1.0, 1.0), photometric_prob=0.0)
    dataset = CocoDetection(tiny_coco.train, with_masks=False, transforms=train_transforms(augment, 96))
    batch = collate([dataset[i] for i in range(4)])
    model = build_model(ModelSpec("retinanet", "mobilenet_v3_large", 2, image_size=96))
    cfg = OptimConfig(lr=0.05, warmup_iters=5, schedule="constant")
    optimizer = make_optimizer(model, cfg)
    scheduler = make_scheduler(optimizer, cfg, steps_per_epoch=1, epochs=30)
    scaler = torch.amp.GradScaler("cpu", enabled=False)
    model.train()
    losses = [step["loss"] for step in train_steps(model, optimizer, scheduler, scaler, [batch] * 30,
                                                    torch.device("cpu"), amp=False, grad_clip_norm=10.0)]
    first, last = sum(losses[:5]) / 5, sum(losses[-5:]) / 5
    assert last < 0.6 * first, losses
