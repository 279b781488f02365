"""detect: training images/s and inference ms/image per model at 512 px, and the overhead of
``detect train`` over a bare torchvision training loop on the same data.

Data: ``synthgen assets`` + ``synthgen generate`` at 512x384 (the models work at
``--image-size 512``, so images are not resized). Models are built from scratch (``weights
none``) with torchvision's default settings; the figures are the cost of a step, not of a
particular accuracy.

- Training images/s: batch ``--batch-size`` (default 2), ``--steps`` timed optimisation steps
  after one warm-up step (forward, backward, SGD step). ``--backbones`` and ``--image-sizes``
  time other backbones and model sizes (the 512x384 images are resized to the model's size);
  ``--pretrained-layout`` times the layout ``--weights DEFAULT`` trains (FrozenBatchNorm2d,
  the backbone's default trainable stages), whose cost does not depend on the weights' values.
  Parameter counts (all, and trainable) are printed with each model's figures.
- Inference ms/image: eval mode, one image per forward pass, ``--images`` timed images after one
  warm-up image, at torchvision's default score threshold (0.05).
- Overhead: ``detect.train.train`` (the function behind ``detect train``: dataset checks, model
  build, warm-up schedule, gradient clipping, progress bar, ``last.pt``/``best.pt`` and metrics
  files every epoch) against a loop of torchvision's own pieces over the same images: the
  ``torchvision.datasets.CocoDetection`` + ``wrap_dataset_for_transforms_v2`` dataset, the same v2
  transforms, ``DataLoader``, the same model, SGD. Each variant runs ``--overhead-repeats`` times,
  alternating, and the fastest of each is compared (the development machine is shared, so single
  timings vary by tens of percent). The dataset has no negative images here because torchvision's
  wrapper drops their targets.

Every figure is printed, and on CUDA machines the per-model figures are measured there too.
Usage: ``python benchmarks/bench_detect.py [--models maskrcnn retinanet ...] [--backbones resnet50 ...]
[--image-sizes 512 ...] [--pretrained-layout] [--steps 2] [--images 2] [--overhead-model maskrcnn
--overhead-backbone mobilenet_v3_large] [--overhead-epochs 2] [--overhead-images 8]
[--overhead-repeats 2 (0: skip)] [--keep DIR [--overwrite]]``: --keep must be new or empty (or,
with --overwrite, hold an earlier bench_detect's outputs, which alone are replaced).
"""

from __future__ import annotations

import argparse
import contextlib
import logging
import shutil
import sys
import tempfile
import time
from pathlib import Path

import torch
import yaml

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent))

from _common import peak_rss_mib, result  # noqa: E402

from detect.config import DetectConfig  # noqa: E402
from detect.data import CocoDetection, collate  # noqa: E402
from detect.models import MODELS, ModelSpec, build_model, get_backbone  # noqa: E402
from detect.train import train  # noqa: E402
from detect.transforms import AugmentConfig, train_transforms  # noqa: E402
from synthgen.cli import main as synthgen  # noqa: E402
from synthloc import outputs  # noqa: E402
from synthloc.config import from_dict  # noqa: E402
from synthloc.errors import FolderInUseError  # noqa: E402

SIZE = (512, 384)


def make_data(root: Path, num_images: int, seed: int, negatives: float) -> Path:
    """A synthgen dataset at 512x384; returns its annotations.json."""
    if not (root / "assets").is_dir():
        assert synthgen(["assets", "--out", str(root / "assets"), "--quiet"]) == 0
    config = root / f"synthgen_{seed}.yaml"
    config.write_text(yaml.safe_dump({"objects": {"negative_fraction": negatives, "max_count": 5}}))
    out = root / f"data_{seed}"
    assert synthgen(["generate", "--foregrounds", str(root / "assets" / "foregrounds"), "--backgrounds",
                     str(root / "assets" / "backgrounds"), "--distractors", str(root / "assets" / "distractors"),
                     "--out", str(out), "--num-images", str(num_images), "--size", f"{SIZE[0]}x{SIZE[1]}",
                     "--seed", str(seed), "--config", str(config), "--quiet"]) == 0
    return out / "annotations.json"


def step_speeds(name: str, backbone: str, annotations: Path, device: torch.device, batch_size: int,
                steps: int, images: int, image_size: int = 512,
                pretrained_layout: bool = False) -> tuple[float, float, int, int]:
    """(training images/s, inference ms/image, parameters, trainable parameters) of one model."""
    torch.manual_seed(0)
    info = get_backbone(backbone)
    layout = (dict(frozen_batchnorm=True, trainable_backbone_layers=info.default_trainable_layers)
              if pretrained_layout else dict(trainable_backbone_layers=info.max_trainable_layers))
    spec = ModelSpec(name, backbone, 2, image_size=image_size, **layout)
    model = build_model(spec).to(device)
    parameters = sum(p.numel() for p in model.parameters())
    trainable = sum(p.numel() for p in model.parameters() if p.requires_grad)
    augment = AugmentConfig(scale_range=(1.0, 1.0))
    dataset = CocoDetection(annotations, with_masks=spec.has_masks, transforms=train_transforms(augment, 512))
    batches = [collate([dataset[(i * batch_size + j) % len(dataset)] for j in range(batch_size)])
               for i in range(steps + 1)]
    optimizer = torch.optim.SGD([p for p in model.parameters() if p.requires_grad], lr=0.001, momentum=0.9)
    model.train()
    elapsed = 0.0
    for i, (images_, targets) in enumerate(batches):
        images_ = [im.to(device) for im in images_]
        targets = [{k: v.to(device) if isinstance(v, torch.Tensor) else v for k, v in t.items()} for t in targets]
        _sync(device)
        start = time.perf_counter()
        loss = sum(model(images_, targets).values())
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        _sync(device)
        if i > 0:  # the first step allocates and warms up
            elapsed += time.perf_counter() - start
    train_ips = steps * batch_size / elapsed
    model.eval()
    pictures = [dataset[i % len(dataset)][0].to(device) for i in range(images + 1)]
    elapsed = 0.0
    with torch.inference_mode():
        for i, picture in enumerate(pictures):
            _sync(device)
            start = time.perf_counter()
            model([picture])
            _sync(device)
            if i > 0:
                elapsed += time.perf_counter() - start
    return train_ips, 1000.0 * elapsed / images, parameters, trainable


def _sync(device: torch.device) -> None:
    if device.type == "cuda":
        torch.cuda.synchronize(device)


def overhead(annotations: Path, work: Path, name: str, backbone: str, epochs: int, repeats: int) -> None:
    """Wall time of detect's train() against a bare torchvision loop over the same data."""
    cfg = from_dict(DetectConfig, {
        "model": {"name": name, "backbone": backbone, "weights": "none", "image_size": 512},
        "data": {"batch_size": 2, "workers": 0, "augment": {"scale_range": [1.0, 1.0]}},
        "optim": {"lr": 0.005, "warmup_iters": 10},
        "train": {"epochs": epochs, "device": "cpu", "seed": 0},
    })
    bare_times, detect_times, epoch_times = [], [], []
    for repeat in range(repeats):
        bare_times.append(bare_loop(annotations, cfg))
        out = work / f"overhead_run_{repeat}"  # new: --keep's folder was empty (or emptied of our runs)
        start = time.perf_counter()
        run = train(cfg, train_path=annotations, out_dir=out, quiet=True)
        detect_times.append(time.perf_counter() - start)
        epoch_times.append(sum(row["time_s"] for row in run.history))
        print(f"  repeat {repeat + 1}: bare loop {bare_times[-1]:.1f} s, detect train {detect_times[-1]:.1f} s "
              f"(of which epochs {epoch_times[-1]:.1f} s)", flush=True)
    bare, whole, epochs_only = min(bare_times), min(detect_times), min(epoch_times)
    what = f"{name}/{backbone} 512 px, {epochs} epochs"
    result(f"bare torchvision loop wall time ({what})", bare, "s")
    result(f"detect train wall time ({what})", whole, "s")
    result(f"detect train overhead over the bare loop, whole call ({what})", 100.0 * (whole - bare) / bare, "%")
    result(f"detect train overhead over the bare loop, epochs only ({what})",
           100.0 * (epochs_only - bare) / bare, "%")


def bare_loop(annotations: Path, cfg: DetectConfig) -> float:
    """Seconds of a minimal torchvision training loop (dataset built inside the timing)."""
    from torchvision.datasets import CocoDetection as TorchvisionCoco
    from torchvision.datasets import wrap_dataset_for_transforms_v2
    from torchvision.transforms import v2

    start = time.perf_counter()
    torch.manual_seed(cfg.train.seed)
    pipeline = train_transforms(cfg.data.augment, cfg.model.image_size)
    spec = ModelSpec(cfg.model.name, cfg.model.backbone, 2, image_size=cfg.model.image_size)
    keys = ("boxes", "labels", "masks") if spec.has_masks else ("boxes", "labels")
    logging.getLogger("pycocotools").setLevel(logging.ERROR)
    dataset = wrap_dataset_for_transforms_v2(
        _silent(lambda: TorchvisionCoco(str(annotations.parent / "images"), str(annotations),
                                        transforms=v2.Compose([v2.ToImage(), pipeline]))),
        target_keys=keys)
    model = build_model(spec)
    optimizer = torch.optim.SGD(model.parameters(), lr=cfg.optim.lr, momentum=cfg.optim.momentum,
                                weight_decay=cfg.optim.weight_decay)
    model.train()
    for epoch in range(cfg.train.epochs):
        loader = torch.utils.data.DataLoader(dataset, batch_size=cfg.data.batch_size, shuffle=True,
                                             num_workers=cfg.data.workers, collate_fn=collate)
        for images_, targets in loader:
            loss = sum(model(list(images_), list(targets)).values())
            optimizer.zero_grad()
            loss.backward()
            optimizer.step()
    return time.perf_counter() - start


def _silent(make):
    import contextlib
    import io

    with contextlib.redirect_stdout(io.StringIO()):
        return make()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--models", nargs="*", default=list(MODELS), help="models to time")
    parser.add_argument("--backbones", "--backbone", nargs="*", default=["resnet50"],
                        help="backbones of the per-model figures")
    parser.add_argument("--image-sizes", nargs="*", type=int, default=[512], help="model image sizes to time")
    parser.add_argument("--pretrained-layout", action="store_true",
                        help="FrozenBatchNorm2d and the default trainable stages of --weights DEFAULT")
    parser.add_argument("--batch-size", type=int, default=2)
    parser.add_argument("--steps", type=int, default=2, help="timed training steps per model")
    parser.add_argument("--images", type=int, default=2, help="timed inference images per model")
    parser.add_argument("--overhead-model", default="maskrcnn")
    parser.add_argument("--overhead-backbone", default="mobilenet_v3_large")
    parser.add_argument("--overhead-epochs", type=int, default=2)
    parser.add_argument("--overhead-images", type=int, default=8)
    parser.add_argument("--overhead-repeats", type=int, default=2, help="0 skips the overhead figures")
    parser.add_argument("--keep", help="keep the data and runs in this folder (new or empty)")
    parser.add_argument("--overwrite", action="store_true",
                        help="with --keep: replace what an earlier bench_detect wrote there (nothing else)")
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.WARNING)
    work = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="bench_detect_"))
    # --keep is an output folder like any command's (synthloc.outputs): locked, refused when it
    # holds files, and with --overwrite emptied of what an earlier bench_detect wrote, only that.
    with contextlib.ExitStack() as stack:
        try:
            folder = stack.enter_context(outputs.output_folder(work, "benchmarks/bench_detect.py", option="--keep",
                                                               overwrite=args.overwrite))
        except (FileExistsError, NotADirectoryError, FolderInUseError, ValueError) as e:
            raise SystemExit(f"bench_detect: {e}") from None
        folder.remove_earlier()
        folder.record(["assets", "synthgen_0.yaml", "data_0", "synthgen_1.yaml", "data_1"]
                      + [f"overhead_run_{k}" for k in range(max(0, args.overhead_repeats))])
        try:
            _measure(args, work)
        finally:
            if not args.keep:
                shutil.rmtree(work, ignore_errors=True)
    return 0


def _measure(args: argparse.Namespace, work: Path) -> None:
    """Every figure: step speeds per model and device, then detect train's overhead."""
    speed_data = make_data(work, 8, seed=0, negatives=0.1)
    devices = [torch.device("cpu")] + ([torch.device("cuda")] if torch.cuda.is_available() else [])
    print(f"torch {torch.__version__}, {torch.get_num_threads()} CPU threads", flush=True)
    for device in devices:
        where = "CUDA" if device.type == "cuda" else "CPU"
        for name in args.models:
            for backbone in args.backbones:
                for size in args.image_sizes:
                    ips, ms, parameters, trainable = step_speeds(
                        name, backbone, speed_data, device, args.batch_size, args.steps, args.images, size,
                        args.pretrained_layout)
                    what = f"{name}/{backbone}{' (pretrained layout)' if args.pretrained_layout else ''}"
                    print(f"  {what}: {parameters / 1e6:.2f} M parameters, {trainable / 1e6:.2f} M trainable",
                          flush=True)
                    result(f"{what} training at {size} px, {where}", ips, "images/s")
                    result(f"{what} inference at {size} px, {where}", ms, "ms/image")
    if args.overhead_repeats > 0:
        overhead_data = make_data(work, args.overhead_images, seed=1, negatives=0.0)
        overhead(overhead_data, work, args.overhead_model, args.overhead_backbone, args.overhead_epochs,
                 args.overhead_repeats)
    result("bench_detect peak memory", peak_rss_mib(), "MiB")


if __name__ == "__main__":
    sys.exit(main())
