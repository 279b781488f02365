"""make demo's figures: runs the demo as ``make demo`` does and records its summary.

``python examples/demo.py --out DIR`` with its default sizes and budget (the whole flow: assets,
a mono training set, ``--stereo`` test pairs, a Mask R-CNN trained on the CPU, ``detect eval``
on the validation split, ``stereo localize --checkpoint`` and ``stereo eval-localization``) in a
temporary folder; the figures are read from the ``DIR/summary.json`` the demo writes, so the
README's demo figures are those of a real run of the current code. The wall time excludes the
install that ``make demo`` may do first; the load average printed beside it says how busy the
machine was. The AP and 3D figures do not depend on the machine's speed (training on the CPU is
deterministic), only the times do.

Usage: ``python benchmarks/bench_demo.py [--keep DIR]``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from _common import result  # noqa: E402


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--keep", help="folder for the demo's outputs (default: a temporary one)")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory(prefix="bench_demo_") as tmp:
        out = Path(args.keep or tmp) / "demo_out"
        start = time.perf_counter()
        done = subprocess.run([sys.executable, str(HERE.parent / "examples" / "demo.py"), "--out", str(out)],
                              cwd=HERE.parent)
        wall = time.perf_counter() - start
        if done.returncode != 0:
            raise SystemExit(f"the demo failed with exit code {done.returncode}")
        s = json.loads((out / "summary.json").read_text(encoding="utf-8"))
    what = f"{s['epochs']} epochs from scratch"
    for kind in ("segm", "bbox"):
        if kind in s:
            for metric in ("AP", "AP50"):
                if s[kind][metric] is not None:
                    result(f"demo: {kind} {metric} on the validation split ({what})", s[kind][metric], "",
                           fmt=".3f", key=f"{kind}_{metric.lower()}")
    result(f"demo: stereo test objects matched (mask IoU >= 0.5) in {s['num_pairs']} pairs", s["matched"], "",
           fmt="d", key="matched")
    result("demo: stereo test objects in the ground truth", s["objects"], "", fmt="d", key="objects")
    for name, field, scale, unit, fmt, key in (
            ("median depth error", "median_abs_depth_error_m", 1, "m", ".3f", "depth_error_m"),
            ("median relative depth error", "median_rel_depth_error", 100, "%", ".2f", "rel_depth_error_pct"),
            ("median diameter error", "median_abs_diameter_error_m", 100, "cm", ".1f", "diameter_error_cm"),
            ("median relative diameter error", "median_rel_diameter_error", 100, "%", ".1f", "rel_diameter_error_pct")):
        if s.get(field) is not None:
            result(f"demo: {name} of the matched objects", scale * s[field], unit, fmt=fmt, key=key)
    result("demo: wall time of examples/demo.py (no install)", wall, "s", fmt=".0f", key="seconds")
    result("demo: of which the training step", s["training_seconds"], "s", fmt=".0f", key="training_seconds")
    # The machine is shared: the times mean little without the load they were measured at.
    result("machine load: load average over 1 min, at the end", os.getloadavg()[0], "", fmt=".1f", key="load")
    return 0


if __name__ == "__main__":
    sys.exit(main())
