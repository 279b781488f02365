"""Left/right image pairs: two files, or two folders paired by name; reading a pair of one size."""

from __future__ import annotations

import logging
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from synthloc.fileio import images_from, read_image, read_image_size

log = logging.getLogger(__name__)


def stereo_pairs(left: str | os.PathLike, right: str | os.PathLike) -> list[tuple[Path, Path]]:
    """Left/right image pairs: two files, or two folders whose images are paired by name.

    Raises:
        FileNotFoundError, ValueError: missing inputs, a file paired with a folder, the same
            file or folder on both sides, or folders whose images do not pair (``pair_by_name``).
    """
    left, right = Path(left), Path(right)
    if left.is_dir() != right.is_dir() and left.exists() and right.exists():
        raise ValueError(f"--left {left} and --right {right}: expected two files or two folders")
    if left.exists() and right.exists() and left.resolve() == right.resolve():
        kind = "folder" if left.is_dir() else "file"
        raise ValueError(f"--left {left} and --right {right} are the same {kind}: expected the left and the right "
                         f"views in two {kind}s")
    lefts, rights = images_from(left, what="--left images"), images_from(right, what="--right images")
    if not left.is_dir():
        return [(lefts[0], rights[0])]
    return pair_by_name(lefts, rights, f"--left {left}", f"--right {right}")


def _name_difference(a: str, b: str) -> tuple[str, str]:
    """What differs between two names once their common start and end are removed.

    The cut never splits a word: ``left_0``/``right_0`` differ in ``left``/``right`` (not in
    ``lef``/``righ``, with their common ``t`` cut off); numbers may be split (``im0``/``im1``
    differ in ``0``/``1``, ``001``/``101`` in ``0``/``1``).
    """
    start = len(os.path.commonprefix([a, b]))
    end = len(os.path.commonprefix([a[start:][::-1], b[start:][::-1]]))

    def splits(x: str, i: int) -> bool:  # a cut before x[i] falls inside a word
        return 0 < i < len(x) and x[i - 1].isalpha() and x[i].isalpha()

    while start > 0 and (splits(a, start) or splits(b, start)):
        start -= 1
    while end > 0 and (splits(a, len(a) - end) or splits(b, len(b) - end)):
        end -= 1
    return a[start : len(a) - end], b[start : len(b) - end]


def pair_by_name(lefts: Sequence[Path], rights: Sequence[Path], left_what: str = "--left",
                 right_what: str = "--right") -> list[tuple[Path, Path]]:
    """Pair left and right images by name (file stem), in sorted order.

    Equal stems pair (``a.png`` with ``a.png`` or ``a.jpg``). When the two sides share no stem
    at all, the names may differ systematically (``left_001``/``right_001``, ``im0``/``im1``):
    then sorted order pairs them, provided the counts agree and every pair differs in the same
    part of its names; the pairing is logged. Anything else is refused rather than guessed.

    Args:
        lefts, rights: image files of each side.
        left_what, right_what: name the sides in messages (e.g. ``"--left raw/left"``).

    Raises:
        ValueError: different counts, a stem twice on one side, stems on one side only, or
            names that differ unsystematically.
    """
    sides = []
    for files, what in ((lefts, left_what), (rights, right_what)):
        by_stem: dict[str, Path] = {}
        for path in sorted(files):
            if path.stem in by_stem:
                raise ValueError(f"{what} holds {by_stem[path.stem].name} and {path.name}: expected one image per "
                                 "name (pairs are matched by name)")
            by_stem[path.stem] = path
        sides.append(by_stem)
    left_by, right_by = sides
    if len(left_by) != len(right_by):
        raise ValueError(f"{left_what} holds {len(left_by)} images but {right_what} holds {len(right_by)}: "
                         "expected one right image per left image (pairs are matched by name)")
    common = left_by.keys() & right_by.keys()
    if common:
        if len(common) < len(left_by):
            lonely = sorted(left_by.keys() - common)
            raise ValueError(f"{left_what}: {', '.join(left_by[s].name for s in lonely[:3])}"
                             f"{' ...' if len(lonely) > 3 else ''} {'has' if len(lonely) == 1 else 'have'} no right "
                             f"image of the same name in {right_what}: expected the same names on both sides")
        return [(left_by[s], right_by[s]) for s in sorted(common)]
    pairs = [(left_by[a], right_by[b]) for a, b in zip(sorted(left_by), sorted(right_by))]
    differences = {_name_difference(a.stem, b.stem) for a, b in pairs}
    if len(differences) > 1:
        a, b = pairs[0]
        raise ValueError(f"{left_what} and {right_what} share no image name and their names do not differ "
                         f"systematically ({a.name} / {b.name}, ...): expected equal names, or names such as "
                         "left_001/right_001 that differ in the same part")
    (left_part, right_part), = differences
    log.info("%s and %s share no image name: pairing their %d images in sorted order (%s <-> %s%s; names differ "
             "in %r / %r)", left_what, right_what, len(pairs), pairs[0][0].name, pairs[0][1].name,
             ", ..." if len(pairs) > 1 else "", left_part, right_part)
    return pairs


def _same_size(left_path: Path, left_size: tuple[int, int], right_path: Path, right_size: tuple[int, int]) -> None:
    if left_size != right_size:
        raise ValueError(f"left image {left_path} is {left_size[0]}x{left_size[1]} but right image {right_path} "
                         f"is {right_size[0]}x{right_size[1]}: expected a pair of one size")


def read_pair(left_path: Path, right_path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Read one pair as BGR uint8; both views must have one size.

    Raises:
        FileNotFoundError, ValueError: unreadable image, or sizes that differ.
    """
    left, right = read_image(left_path), read_image(right_path)
    _same_size(left_path, (left.shape[1], left.shape[0]), right_path, (right.shape[1], right.shape[0]))
    return left, right


def pair_size(left_path: Path, right_path: Path) -> tuple[int, int]:
    """(width, height) of a pair, both views decoded and of one size (checks before any work).

    Raises:
        FileNotFoundError, ValueError: unreadable image, or sizes that differ.
    """
    size = read_image_size(left_path)
    _same_size(left_path, size, right_path, read_image_size(right_path))
    return size
