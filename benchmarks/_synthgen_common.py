"""What the synthgen benchmarks share: running the CLI with its resource usage, the embedded
default assets, a generate run on them, and a figure of how loaded the machine is."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np
from _common import result

ROOT = Path(__file__).resolve().parents[1]

# Runs the CLI and reports its own and its workers' peak resident memory and CPU time.
RUNNER = ("import resource, sys; from synthgen.cli import main; code = main(sys.argv[1:]); "
          "own, kids = (resource.getrusage(who) for who in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN)); "
          "cpu = own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime; "
          "print(f'USAGE {own.ru_maxrss} {kids.ru_maxrss} {cpu}', file=sys.stderr); sys.exit(code)")


def synthgen(*args: str) -> tuple[float, float, float, float]:
    """Run ``synthgen ARGS``; returns (wall s, peak RSS MiB of main, of workers, CPU s in all)."""
    start = time.perf_counter()
    done = subprocess.run([sys.executable, "-c", RUNNER, *args], cwd=ROOT, capture_output=True, text=True)
    wall = time.perf_counter() - start
    if done.returncode != 0:
        raise SystemExit(f"synthgen {' '.join(args)} failed:\n{done.stderr}")
    fields = next(x for x in done.stderr.splitlines() if x.startswith("USAGE")).split()[1:]
    return wall, int(fields[0]) / 1024, int(fields[1]) / 1024, float(fields[2])


def default_assets(root: Path) -> Path:
    """``root/assets``, the embedded default assets (written there unless already present)."""
    assets = root / "assets"
    if not (assets / "foregrounds").is_dir():
        synthgen("assets", "--out", str(assets), "--quiet")
    return assets


def generate(assets: Path, out: Path, n: int, *extra: str) -> tuple[float, float, float, float]:
    """``synthgen generate`` of ``n`` images from the default assets (with distractors) into a
    fresh ``out``; returns what ``synthgen`` does."""
    return synthgen("generate", "--foregrounds", str(assets / "foregrounds"), "--backgrounds",
                    str(assets / "backgrounds"), "--distractors", str(assets / "distractors"), "--out", str(out),
                    "--num-images", str(n), "--overwrite", "--quiet", *extra)


def report_machine_load() -> None:
    """Print how loaded the machine is before the runs: the load average and ``reference_ms``."""
    result("machine load: load average over 1 min", os.getloadavg()[0], "")
    result("machine load: PNG encode of a fixed 512x512 image", reference_ms(), "ms")


def reference_ms() -> float:
    """How loaded the machine is: ms to PNG-encode a fixed 512x512 image (about 15 on an idle
    core of the development machine), measured before the runs."""
    rng = np.random.default_rng(0)
    image = cv2.GaussianBlur((rng.random((512, 512, 3)) * 40 + np.linspace(0, 200, 512)[None, :, None])
                             .astype(np.uint8), (0, 0), 2)
    start = time.perf_counter()
    for _ in range(20):
        cv2.imencode(".png", image)
    return (time.perf_counter() - start) / 20 * 1000
