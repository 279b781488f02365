"""``detect train``'s run folder as an output folder (``synthloc.outputs``): locked while a run
writes it, and a run *is* there when its record says so.

A run writes ``RUN_FILES``; its record lists them from the start, so a folder that holds a run's
``best.pt``, ``config.yaml`` or metrics is a run even when ``last.pt`` is gone, and is never
replaced by a new run. A folder from before the record counts as a run when it has ``last.pt``.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from pathlib import Path

from synthloc import outputs

COMMAND = "detect train"
RUN_FILES = ("config.yaml", "last.pt", "best.pt", "metrics.csv", "metrics.json", "curves.png")


def run_files(folder: Path) -> list[str]:
    """The run files that exist in ``folder``."""
    return [name for name in RUN_FILES if (folder / name).exists()]


def _legacy_run(folder: Path) -> list[str] | None:
    """A run folder of a detect from before the record: its last.pt marks it."""
    return run_files(folder) if (folder / "last.pt").is_file() else None


@contextlib.contextmanager
def open_run_folder(out_dir: str | os.PathLike, resume: bool, lock: bool = True) -> Iterator[outputs.OutputFolder]:
    """The run folder, locked for the run (``lock``: rank 0; the other ranks only read it).

    Raises:
        FolderInUseError: another run writes it.
        NotADirectoryError: ``out_dir`` is a file.
    """
    with outputs.output_folder(out_dir, COMMAND, resume=resume, scope=run_files, legacy=_legacy_run,
                               require_empty=False, lock=lock) as folder:
        yield folder


def refuse_an_earlier_run(out: Path, folder: outputs.OutputFolder | None) -> None:
    """Without ``--resume``: refuse a folder that holds a run's files (called once the inputs are
    known to lie elsewhere, so that a run folder named after the data says that first).

    Raises:
        ValueError: a recorded run is there (pass --resume).
        FileExistsError: run files that no recorded run wrote.
    """
    held = run_files(out)
    if held and folder is not None and folder.recorded:
        raise ValueError(f"{out} already holds a training run ({', '.join(held)}): pass --resume to continue "
                         "it, or choose another --out")
    if held:
        raise FileExistsError(f"--out {out} holds {', '.join(held)} but no record of a detect train run, so "
                              "they are not replaced: choose another --out")
