"""Run every ``benchmarks/bench_*.py`` and collect their figures into one table.

Each benchmark prints what it measures for a human, plus one machine-readable line per figure:

    RESULT<TAB>figure name<TAB>value<TAB>unit

This script gathers those lines into ``benchmarks/RESULTS.md`` (figure, value, unit, benchmark,
machine), which the README shows. Usage: ``make bench`` or
``python benchmarks/run_all.py [--only NAME ...] [--out FILE]``.
"""

from __future__ import annotations

import argparse
import datetime
import os
import platform
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent


def machine() -> str:
    """One line describing where the figures were measured."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    gpu = "no GPU"
    try:
        import torch

        if torch.cuda.is_available():
            gpu = torch.cuda.get_device_name(0)
    except ImportError:
        pass
    return f"{cpu}, {os.cpu_count()} cores, {gpu}, Python {platform.python_version()}"


def parse_results(stdout: str) -> list[tuple[str, str, str]]:
    rows = []
    for line in stdout.splitlines():
        if line.startswith("RESULT\t"):
            parts = line.split("\t")[1:] + ["", "", ""]
            rows.append((parts[0], parts[1], parts[2]))
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--only", nargs="*", help="benchmark names (e.g. bench_synthgen) to run")
    parser.add_argument("--out", default=str(HERE / "RESULTS.md"), help="table to write")
    args = parser.parse_args(argv)
    scripts = sorted(HERE.glob("bench_*.py"))
    if args.only:
        scripts = [s for s in scripts if s.stem in args.only]
    where = machine()
    table = []
    failed = []
    for script in scripts:
        print(f"== {script.stem}", flush=True)
        start = time.perf_counter()
        result = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                                cwd=HERE.parent)
        print(result.stdout, end="")
        if result.returncode != 0:
            print(result.stderr, end="", file=sys.stderr)
            failed.append(script.stem)
        for figure, value, unit in parse_results(result.stdout):
            table.append((figure, value, unit, script.stem))
        print(f"   ({time.perf_counter() - start:.0f} s)")
    lines = [
        "# Benchmark results",
        "",
        f"Measured {datetime.date.today().isoformat()} on: {where}.",
        "Produced by `make bench` (`python benchmarks/run_all.py`); each figure comes from the named script.",
        "",
        "| figure | value | unit | benchmark |",
        "|---|---|---|---|",
    ]
    lines += [f"| {f} | {v} | {u} | `{s}` |" for f, v, u, s in table]
    Path(args.out).write_text("\n".join(lines) + "\n", encoding="utf-8")
    print(f"wrote {args.out}")
    if failed:
        print(f"failed: {', '.join(failed)}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
