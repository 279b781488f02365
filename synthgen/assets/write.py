"""Writing the embedded asset set into a folder: ``synthgen assets`` from Python.

``write_assets(out, seed)`` writes ``asset_set``'s images into ``out``'s ``FOLDERS`` (trunks as
PNG, backgrounds as JPEG quality 92). Each folder is locked, staged and put in place at the end
(``synthloc.outputs``): an interrupted or failed run leaves the previous assets (or nothing, not
even the folders it created), never a partial set; ``overwrite`` removes only what an earlier
assets run wrote there. Messages name the ``synthgen assets`` flags.
"""

from __future__ import annotations

import contextlib
import os
from pathlib import Path

import cv2

from synthloc import fileio, outputs
from synthloc.progress import progress

from . import DEFAULT_COUNTS, FOLDERS, asset_set


def write_assets(out: str | os.PathLike, seed: int = 0, trunks: int | None = None, backgrounds: int | None = None,
                 distractors: int | None = None, *, overwrite: bool = False, quiet: bool = False) -> dict[str, int]:
    """Write the set of ``seed`` into ``out``; a count of None is ``DEFAULT_COUNTS``'s, 0 leaves
    that kind's folder as it is.

    Returns:
        The number written of each kind (``trunks``, ``backgrounds``, ``distractors``).

    Raises:
        ValueError: a negative seed or count, or every count 0.
        NotADirectoryError: ``out`` is a file.
        FileExistsError: a folder holds files an earlier assets run did not write (``synthloc.outputs``).
    """
    out = Path(out)
    if seed < 0:
        raise ValueError(f"--seed {seed}: expected an integer >= 0")
    given = {"trunks": trunks, "backgrounds": backgrounds, "distractors": distractors}
    counts = {kind: DEFAULT_COUNTS[kind] if n is None else n for kind, n in given.items()}
    for kind, n in counts.items():
        if n < 0:
            raise ValueError(f"--num-{kind} {n}: expected an integer >= 0 (0 leaves DIR/{FOLDERS[kind]} as it is)")
    # A kind asked 0 times is neither written nor touched: an empty folder would be a set that
    # generate refuses, and `--num-trunks 0` is how to add backgrounds to one's own cutouts.
    folders = [FOLDERS[kind] for kind, n in counts.items() if n > 0]
    if not folders:
        raise ValueError("--num-trunks, --num-backgrounds and --num-distractors are all 0: expected at least one "
                         "asset to write")
    if out.exists() and not out.is_dir():
        raise NotADirectoryError(f"--out {out} is a file: expected a folder to write the assets into")
    items = asset_set(seed, **counts)
    with contextlib.ExitStack() as stack:
        opened = {folder: stack.enter_context(outputs.output_folder(
            out / folder, "synthgen assets", overwrite=overwrite, scope=outputs.files_with(fileio.IMAGE_EXTENSIONS)))
            for folder in folders}
        staged = {folder: stack.enter_context(outputs.staged_files(out / folder)) for folder in folders}
        written: dict[str, set[str]] = {folder: set() for folder in folders}
        for rel, image in progress(items, quiet=quiet, total=sum(counts.values()), desc="assets"):
            folder, name = rel.rsplit("/", 1)
            params = [cv2.IMWRITE_JPEG_QUALITY, 92] if name.endswith(".jpg") else None
            fileio.write_image_atomic(staged[folder] / name, image, params)
            written[folder].add(name)
        for folder in folders:
            opened[folder].refuse_foreign(written[folder])
        for folder in folders:
            opened[folder].remove_earlier()
            opened[folder].record(written[folder])
    return counts
