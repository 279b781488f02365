"""synthgen generate: images/s at 512x512 with up to 15 objects, scaling with --workers, peak
memory against --num-images, and how exactly annotations match the visible masks.

Inputs are the embedded default assets (``synthgen assets``): bark-textured trunk cutouts,
forest backgrounds, distractors. Every run is a fresh ``synthgen generate`` process; its wall
time includes start-up and input checks, so images/s is what a user sees. Peak memory is the
largest resident set of the run's main process and of its worker processes.

The IoU figures come from a 60-image run with the default config and ``--save-masks``: each
annotation's segmentation, rasterised by pycocotools, against the visible mask that the same
run wrote as annotation ids into ``masks/``.

Usage: ``python benchmarks/bench_synthgen.py [--images N] [--keep DIR]``.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent))

from _common import result  # noqa: E402
from _synthgen_common import default_assets, report_machine_load  # noqa: E402
from _synthgen_common import generate as generate_run  # noqa: E402

from synthloc.coco import annotations_by_image  # noqa: E402
from synthloc.masks import decode_segmentation  # noqa: E402


def stage_cpu_ms(assets: Path, out: Path, n: int) -> tuple[float, float]:
    """CPU ms per image of the two halves one worker overlaps: drawing (sampling, layers,
    pasting) and finishing (annotating, PNG encoding, writing), run here one after the other."""
    from synthgen.config import GenerateConfig
    from synthgen.generate import annotate_and_write, make_context, render
    from synthgen.output import IMAGES_DIR, RECORDS_DIR
    from synthloc.config import from_dict

    config = from_dict(GenerateConfig, {"num_images": n, "size": [512, 512], "objects": {"max_count": 15}})
    context = make_context(config, assets / "foregrounds", assets / "backgrounds", assets / "distractors", out)
    for sub in (IMAGES_DIR, RECORDS_DIR):
        (out / sub).mkdir(parents=True, exist_ok=True)
    draw = finish = 0.0
    for index in range(n):
        start = time.thread_time()
        rendered = render(index, context)
        middle = time.thread_time()
        annotate_and_write(rendered, context)
        draw, finish = draw + middle - start, finish + time.thread_time() - middle
    return 1000 * draw / n, 1000 * finish / n


def generate(assets: Path, out: Path, n: int, workers: int, *extra: str) -> tuple[float, float, float, float]:
    return generate_run(assets, out, n, "--workers", str(workers), *extra)


def iou_figures(out: Path) -> list[float]:
    data = json.loads((out / "annotations.json").read_text())
    by_image = annotations_by_image(data)
    ious = []
    for image in data["images"]:
        ids = cv2.imread(str(out / "masks" / image["file_name"]), cv2.IMREAD_UNCHANGED)
        for ann in by_image.get(image["id"], []):
            mask = decode_segmentation(ann["segmentation"], image["height"], image["width"])
            visible = ids == ann["id"]
            ious.append(float((mask & visible).sum() / (mask | visible).sum()))
    return ious


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--images", type=int, default=200, help="images per speed run (default 200)")
    parser.add_argument("--keep", help="folder to keep the outputs in (default: a temporary one)")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(args.keep or tmp)
        assets = default_assets(root)
        speed = ("--size", "512x512", "--max-objects", "15")
        n = args.images
        report_machine_load()
        wall1, own1, _, cpu1 = generate(assets, root / "w1", n, 1, *speed)
        result("generate 512x512, up to 15 objects, 1 worker", n / wall1, "images/s")
        result("CPU time per image, 1 worker (render + writer thread)", 1000 * cpu1 / n, "ms")
        result(f"peak memory, 1 worker, {n} images", own1, "MiB")
        draw_ms, finish_ms = stage_cpu_ms(assets, root / "stages", n)
        result("CPU per image, drawing (the worker's main thread)", draw_ms, "ms")
        result("CPU per image, annotating + encoding + writing (its writer thread)", finish_ms, "ms")
        result("estimate for 1 worker on two idle cores: 1000 / slower half", 1000 / max(draw_ms, finish_ms),
               "images/s")
        wall2, own2, kids2, cpu2 = generate(assets, root / "w2", n, 2, *speed)
        result("generate 512x512, up to 15 objects, 2 workers", n / wall2, "images/s")
        result("scaling 1 -> 2 workers", wall1 / wall2, "x")
        result("CPU time per image, 2 workers", 1000 * cpu2 / n, "ms")
        result("peak memory, 2 workers (main + largest worker)", own2 + kids2, "MiB")
        _, own4, _, _ = generate(assets, root / "w1_4x", 4 * n, 1, *speed)
        result(f"peak memory, 1 worker, {4 * n} images", own4, "MiB")

        generate(assets, root / "iou", 60, 1, "--save-masks")
        ious = np.array(iou_figures(root / "iou"))
        result("annotations on the 60-image IoU run", len(ious), "", fmt="d")
        result("IoU annotation vs visible mask, mean", float(ious.mean()), "", fmt=".6f")
        result("IoU annotation vs visible mask, p5", float(np.percentile(ious, 5)), "", fmt=".6f")
        result("IoU annotation vs visible mask, min", float(ious.min()), "", fmt=".6f")
    return 0


if __name__ == "__main__":
    sys.exit(main())
