"""Output planning of the stereo runs: where each pair's files go, checked before anything is written.

One rule for every per-pair output (``output_path``): an existing folder or a path without a
suffix is a folder and gets ``<stem><suffix>`` per pair; a file name is only for a single pair.
``named_outputs`` turns the planned paths into the ``synthloc.outputs.files_into`` entries that
lock and record a folder; ``check_apart`` refuses an output that would overwrite an input or
another output. The ``option`` arguments name the output in error messages (the CLI's flags).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

from synthloc.fileio import check_outputs_apart
from synthloc.outputs import check_unique_names
from synthloc.progress import progress

from . import io as stereo_io
from .calib import StereoCalibration

PathLike = str | os.PathLike
Pair = tuple[Path, Path]
MAP_SUFFIXES = (".pfm", ".npy", ".npz", ".png", ".tif", ".tiff")


def folder_of(path: PathLike | None) -> Path | None:
    """The folder a per-pair output writes into (``output_path``'s rule), or None for a file name."""
    if path is None:
        return None
    path = Path(path)
    return path if path.is_dir() or not path.suffix else None


def output_path(path: PathLike, stem: str, folder_mode: bool, suffix: str, option: str) -> Path:
    """Where a per-pair output goes: ``path/<stem><suffix>`` for a folder, ``path`` for a file name.

    Raises:
        ValueError: a file name with folders of pairs (it would become a folder of that name).
        NotADirectoryError: a path without a suffix that is an existing file.
    """
    path = Path(path)
    if not path.suffix and path.exists() and not path.is_dir():
        raise NotADirectoryError(f"{option} {path} is a file: expected a folder (one <image>{suffix} per pair) or "
                                 f"a file name ending in {suffix}")
    if path.is_dir() or not path.suffix:
        return path / f"{stem}{suffix}"
    if folder_mode:
        raise ValueError(f"{option} {path}: with folders of pairs {option} is a folder (one <image>{suffix} per "
                         f"pair), not a file name: give a folder such as {path.with_suffix('')}")
    return path


def output_paths(path: PathLike | None, pairs: Sequence[Pair], folder_mode: bool, suffix: str,
                 option: str) -> list[Path | None]:
    """``output_path`` for every pair (by its left image's stem); all None when ``path`` is None."""
    return [output_path(path, left.stem, folder_mode, suffix, option) if path else None for left, _ in pairs]


def named_outputs(option: str, value: PathLike | None, targets: Sequence[Path | None], sources: Sequence[Path]):
    """``[(option, folder, names)]`` for ``outputs.files_into`` (empty for a file name), after
    refusing two inputs that would give one output name."""
    folder = folder_of(value)
    if folder is None:
        return []
    named = [(source, target.relative_to(folder).as_posix()) for source, target in zip(sources, targets)
             if target is not None]
    check_unique_names(named, option)
    return [(option, folder, [name for _, name in named])]


def objects_folder(cloud: Path) -> Path:
    """Where a cloud's per-object clouds go: ``<cloud>_objects/``, a folder, which no other image's
    cloud (a ``.ply`` file) or objects folder (``<other stem>_objects``) can be."""
    return cloud.with_name(f"{cloud.stem}_objects")


def check_apart(outputs: Sequence[tuple[str, Path | None]], pairs: Sequence[Pair] = (),
                inputs: Sequence[tuple[str, PathLike | None]] = (),
                folders: Sequence[tuple[str, Path | None]] = ()) -> None:
    """Refuse outputs that would overwrite one of the run's inputs or each other (``fileio``'s one
    guard): the pairs' images and ``inputs`` (``(option, path)``); ``folders`` are output folders."""
    images = [(option, path) for pair in pairs for option, path in zip(("--left", "--right"), pair)]
    check_outputs_apart(list(inputs) + images, outputs=outputs, folders=folders)


def pair_sizes(pairs: Sequence[Pair], calibration: StereoCalibration, quiet: bool = True) -> list[tuple[int, int]]:
    """(width, height) of every pair, both views decoded, of one size and of the calibration's size
    (or a uniform resize of it): all checked before anything is written."""
    sizes = []
    for left_path, right_path in progress(pairs, quiet=quiet, desc="checking", unit="pair"):
        size = stereo_io.pair_size(left_path, right_path)
        calibration.for_image_size(size, what=f"left image {left_path}")
        sizes.append(size)
    return sizes


def map_files(path: PathLike, option: str) -> list[Path]:
    """A map file, or the map files (PFM, NPY/NPZ, PNG, TIFF) of a folder, sorted."""
    path = Path(path)
    if path.is_dir():
        files = sorted(p for p in path.iterdir() if p.is_file() and p.suffix.lower() in MAP_SUFFIXES)
        if not files:
            raise FileNotFoundError(f"{option} {path} holds no depth or disparity map ({', '.join(MAP_SUFFIXES)})")
        return files
    if not path.is_file():
        raise FileNotFoundError(f"{option} {path} does not exist")
    return [path]
