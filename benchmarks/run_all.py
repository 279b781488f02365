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

from synthloc.fileio import atomic_path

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
    return f"{cpu}, {os.cpu_count()} cores, {gpu}"


def parse_results(stdout: str) -> list[tuple[str, str, str]]:
    rows = []
    for line in stdout.splitlines():
        if line.startswith("RESULT\t"):
            parts = line.split("\t")[1:] + ["", "", ""]
            rows.append((parts[0], parts[1], parts[2]))
    return rows


README = HERE.parent / "README.md"
BEGIN, END = "<!-- bench-results -->", "<!-- /bench-results -->"


def read_table(path: Path) -> list[tuple[str, ...]]:
    """Rows (figure, value, unit, benchmark, machine) of an earlier RESULTS.md, if any."""
    rows = []
    if path.is_file():
        for line in path.read_text(encoding="utf-8").splitlines():
            cells = [c.strip() for c in line.strip().strip("|").split("|")]
            if len(cells) == 5 and cells[4].startswith("`"):
                rows.append((cells[0], cells[1], cells[2], cells[4].strip("`"), cells[3]))
    return rows


def update_readme(table: str) -> bool:
    """Put ``table`` between the README's bench-results markers; False when it has none."""
    if not README.is_file():
        return False
    text = README.read_text(encoding="utf-8")
    if BEGIN not in text or END not in text:
        return False
    head, rest = text.split(BEGIN, 1)
    _, tail = rest.split(END, 1)
    with atomic_path(README) as tmp:
        tmp.write_text(f"{head}{BEGIN}\n{table}\n{END}{tail}", encoding="utf-8")
    return True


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
            table.append((figure, value, unit, script.stem, where))
        print(f"   ({time.perf_counter() - start:.0f} s)")
    if args.only:  # keep the other benchmarks' rows of the last full run
        table = [row for row in read_table(Path(args.out)) if row[3] not in {s.stem for s in scripts}] + table
    rows = [f"| {f} | {v} | {u} | {m} | `{s}` |" for f, v, u, s, m in table]
    body = "\n".join(["| figure | value | unit | machine | benchmark |", "|---|---|---|---|---|", *rows])
    text = "\n".join([
        "# Benchmark results",
        "",
        f"Measured {datetime.date.today().isoformat()} with Python {platform.python_version()}. "
        "Produced by `make bench` (`python benchmarks/run_all.py`);",
        "each figure comes from the named script, which prints how it measured it.",
        "",
        body,
        "",
    ])
    with atomic_path(args.out) as tmp:
        tmp.write_text(text, encoding="utf-8")
    print(f"wrote {args.out}")
    if Path(args.out).resolve() == (HERE / "RESULTS.md").resolve() and update_readme(body):
        print(f"updated the table in {README}")
    if failed:
        print(f"failed: {', '.join(failed)}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
