"""Helpers every benchmark script shares: the RESULT line format and peak memory."""

from __future__ import annotations

import resource
import sys


def result(figure: str, value: float | str, unit: str = "", fmt: str = ".3g") -> None:
    """Print one figure for humans and for ``run_all.py`` (``RESULT<TAB>figure<TAB>value<TAB>unit``)."""
    if isinstance(value, (int, float)):
        # .3g but never an exponent for figures such as 2000 ms: whole numbers from 1000 up.
        text = f"{value:.0f}" if abs(value) >= 1000 and fmt == ".3g" else format(value, fmt)
    else:
        text = str(value)
    print(f"{figure}: {text} {unit}".rstrip())
    print(f"RESULT\t{figure}\t{text}\t{unit}")
    sys.stdout.flush()


def peak_rss_mib(children: bool = False) -> float:
    """Peak resident memory of this process (or of its finished children) in MiB."""
    who = resource.RUSAGE_CHILDREN if children else resource.RUSAGE_SELF
    return resource.getrusage(who).ru_maxrss / 1024.0
