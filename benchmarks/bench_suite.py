"""make test's cost: runs the whole test suite as ``make test`` does and records its time.

``python -m pytest -q tests`` (plus ``--durations=10``, whose table this script prints) in a
subprocess; the figures are the wall time, the CPU time of the suite and of every process it
started (user + sys, from ``getrusage(RUSAGE_CHILDREN)``), and the counts pytest reports. Issue 19
asks for a suite of at most 3 minutes on a quiet 2-core machine. On a shared machine the wall time
grows with the other jobs (the load averages beside it say how busy it was); the CPU time grows
less, but grows too (torch's threads spin while they wait for a core), so compare runs at similar
loads. CPU time / cores is the least wall time this machine's cores need for the suite.

Usage: ``python benchmarks/bench_suite.py`` (``make bench`` runs it with the others).
"""

from __future__ import annotations

import os
import re
import resource
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from _common import result  # noqa: E402

COMMAND = [sys.executable, "-m", "pytest", "-q", "tests", "--durations=10"]


def counts(stdout: str) -> dict[str, int]:
    """pytest's closing line (``1089 passed, 5 skipped, 2 warnings in 519.02s``) as numbers."""
    lines = [line for line in stdout.splitlines() if re.search(r"\b(passed|failed|error)s?\b.* in [\d.]+s", line)]
    if not lines:
        raise SystemExit("bench_suite: pytest printed no summary line")
    return {word: int(n) for n, word in re.findall(r"(\d+) (\w+)", lines[-1])}


def main() -> int:
    load_start = os.getloadavg()[0]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    done = subprocess.run(COMMAND, cwd=HERE.parent, capture_output=True, text=True)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    durations = done.stdout.find("slowest 10 durations")
    print(done.stdout[durations - 40:] if durations >= 0 else done.stdout[-3000:])
    n = counts(done.stdout)
    result("make test: tests passed", n.get("passed", 0), "tests", fmt="d", key="passed")
    result("make test: tests skipped", n.get("skipped", 0), "tests", fmt="d", key="skipped")
    result("make test: wall time", wall, "s", fmt=".0f", key="wall_s")
    result("make test: CPU time (user + sys) of pytest and the processes it started", cpu, "s", fmt=".0f",
           key="cpu_s")
    result(f"make test: CPU time / {os.cpu_count()} cores", cpu / os.cpu_count(), "s", fmt=".0f",
           key="cpu_per_core_s")
    # The machine is shared: the wall time means little without the load it was measured at.
    result("machine load: load average over 1 min, at the start", load_start, "", fmt=".1f", key="load_start")
    result("machine load: load average over 1 min, at the end", os.getloadavg()[0], "", fmt=".1f", key="load")
    if done.returncode != 0 or n.get("failed") or n.get("error") or n.get("errors"):
        print(done.stdout[-3000:], done.stderr[-2000:], file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
