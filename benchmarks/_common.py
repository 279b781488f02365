"""Helpers every benchmark script shares: the RESULT line format, figure keys and peak memory."""

from __future__ import annotations

import re
import resource
import sys


def figure_key(figure: str) -> str:
    """The stable key of a figure that has no explicit ``key=``: its name as a lowercase slug.

    ``"stereo 1982x1218 fast whole pair"`` -> ``"stereo_1982x1218_fast_whole_pair"``. Docs quote
    figures by ``<benchmark>/<key>``; renaming a figure without a ``key=`` changes its key, and
    ``tests/test_benchmarks.py`` then names every doc that still quotes the old one.
    """
    key = re.sub(r"[^a-z0-9]+", "_", figure.lower()).strip("_")
    if not key:
        raise ValueError(f"figure name {figure!r} gives an empty key: pass key=")
    return key


def result(figure: str, value: float | str, unit: str = "", fmt: str = ".3g", *, key: str | None = None) -> None:
    """Print one figure for humans and for ``run_all.py``.

    The machine-readable line is ``RESULT<TAB>figure<TAB>value<TAB>unit<TAB>key``; ``run_all.py``
    keeps it in ``benchmarks/results.json``, from which RESULTS.md and the docs are rendered.

    Args:
        figure: what was measured, in words (may contain any character but tab and newline).
        value: the figure; numbers are printed with ``fmt`` (``.3g`` never uses an exponent:
            whole numbers from 1000 up), text as it is.
        unit: ``ms``, ``%``, ``x`` (a ratio), ``images/s``, ... or ``""``.
        key: the stable name docs quote (``[a-z0-9_]+``); default ``figure_key(figure)``.
    """
    if isinstance(value, (int, float)):
        text = f"{value:.0f}" if abs(value) >= 1000 and fmt == ".3g" else format(value, fmt)
    else:
        text = str(value)
    key = figure_key(figure) if key is None else key
    for what, field in (("figure", figure), ("unit", unit), ("value", text)):
        if "\t" in field or "\n" in field:
            raise ValueError(f"{what} {field!r} contains a tab or a newline")
    if not re.fullmatch(r"[a-z0-9_]+", key):
        raise ValueError(f"key {key!r}: use lowercase letters, digits and _")
    print(f"{figure}: {text} {unit}".rstrip())
    print(f"RESULT\t{figure}\t{text}\t{unit}\t{key}")
    sys.stdout.flush()


def peak_rss_mib(children: bool = False) -> float:
    """Peak resident memory of this process (or of its finished children) in MiB."""
    who = resource.RUSAGE_CHILDREN if children else resource.RUSAGE_SELF
    return resource.getrusage(who).ru_maxrss / 1024.0
