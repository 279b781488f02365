"""Progress bars for long loops, shared by the library and the command lines.

The library's long loops (``synthgen.generate``, ``synthgen.merge``, ``detect.train``) take a
``quiet`` flag and wrap their iterables in ``progress``; the CLI only decides ``quiet``. So the
library does not import the CLI module, and the bar behaves the same wherever a loop runs.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import TypeVar

from tqdm import tqdm

T = TypeVar("T")


def progress(iterable: Iterable[T], *, quiet: bool = False, total: int | None = None,
             desc: str | None = None, unit: str = "it") -> Iterable[T]:
    """A tqdm bar on a terminal; nothing with ``--quiet`` or when stderr is not a terminal."""
    return tqdm(iterable, total=total, desc=desc, unit=unit, disable=True if quiet else None,
                dynamic_ncols=True, leave=False)
