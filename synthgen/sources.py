"""Reading and checking generate's inputs: RGBA cutouts per category, backgrounds, distractors.

Everything a run reads is checked here, before anything is written: folders exist and hold
images, every image decodes, cutouts have an alpha channel that is neither all 0 nor all 255.
Errors name the file and say what is accepted. Cutouts are kept in memory cropped to their
alpha > 0 box with colour premultiplied by alpha (so that resampling never bleeds the colour of
transparent pixels into the edge); backgrounds are only measured here and are read again,
scaled just enough to cover the output, by ``BackgroundCache`` in each worker.
"""

from __future__ import annotations

import functools
import hashlib
import os
from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from synthloc.fileio import IMAGE_EXTENSIONS, check_utf8_name, list_images, read_image

from .config import ALPHA_THRESHOLD


@dataclass(frozen=True)
class Cutout:
    """One RGBA cutout, cropped to its alpha > 0 box.

    Attributes:
        name: path relative to its input folder, e.g. ``"trunk/oak_01.png"``.
        category: folder name (None for distractors).
        pyramid: (h, w, 4) uint8 BGRA with B, G, R already multiplied by alpha / 255, then
            the same low-pass filtered and halved (``cv2.pyrDown``) down to a few pixels, so
            that any scale can be resampled from a level at most twice its size.
    """

    name: str
    category: str | None
    pyramid: tuple[np.ndarray, ...]

    @property
    def premultiplied_bgra(self) -> np.ndarray:
        """(h, w, 4) uint8, the full-resolution level."""
        return self.pyramid[0]

    @functools.cached_property
    def median_width_px(self) -> float:
        """Median width in pixels of the full-resolution level's rows, counting alpha > 0.5 pixels
        (a trunk's diameter, unmoved by root flare or branches); what a real width scales."""
        widths = np.count_nonzero(self.pyramid[0][:, :, 3] > 255 * ALPHA_THRESHOLD, axis=1)
        return float(np.median(widths[widths > 0])) if widths.any() else float(self.pyramid[0].shape[1])


@dataclass(frozen=True)
class Sources:
    """All inputs of a run, checked.

    Attributes:
        categories: category names, sorted; category id = position + 1.
        cutouts: object cutouts sorted by (category, name).
        backgrounds: background image paths, sorted by name.
        distractors: unannotated cutouts, sorted by name (may be empty).
        occluders: unannotated cutouts pasted across objects (``--occluders``), sorted by name
            (may be empty; ``synthgen.occluders``).
        background_sizes: ``(width, height)`` of each background file, upright.
        fingerprint: SHA-256 over the names and bytes of every input file; resume and merge
            refuse outputs made from other inputs.
    """

    categories: tuple[str, ...]
    cutouts: tuple[Cutout, ...]
    backgrounds: tuple[Path, ...]
    distractors: tuple[Cutout, ...]
    fingerprint: str
    occluders: tuple[Cutout, ...] = ()
    background_sizes: tuple[tuple[int, int], ...] = ()
    contexts: tuple = ()  # per cutout, its ``Context`` or None (--foreground-context)

    def category_id(self, cutout: Cutout) -> int:
        return self.categories.index(cutout.category) + 1


def load_cutout(path: Path, name: str, category: str | None, max_side_px: int | None = None) -> Cutout:
    """Read and check one RGBA cutout.

    Args:
        path: PNG (or other format with alpha) file.
        name: its name relative to the input folder.
        category: category name, None for distractors.
        max_side_px: cutouts whose longer side exceeds this are shrunk to it (area
            interpolation) once here instead of at every paste.

    Raises:
        FileNotFoundError, ValueError: unreadable file, no alpha channel, alpha all 0 (fully
            transparent), all 255 (fully opaque: a photo, not a cutout) or nowhere above 0.5.
    """
    image = read_image(path, cv2.IMREAD_UNCHANGED)
    channels = 1 if image.ndim == 2 else image.shape[2]
    if channels != 4:
        raise ValueError(f"cutout {path} has no alpha channel ({channels} channel(s)): "
                         "expected an RGBA PNG whose alpha is 0 outside the object")
    if image.dtype == np.uint16:
        image = ((image.astype(np.uint32) + 128) // 257).astype(np.uint8)
    elif image.dtype != np.uint8:
        raise ValueError(f"cutout {path} has {image.dtype} pixels: expected 8- or 16-bit RGBA")
    alpha = image[:, :, 3]
    if not alpha.any():
        raise ValueError(f"cutout {path} is fully transparent (alpha 0 everywhere): "
                         "expected an object with alpha > 0")
    if alpha.min() == 255:
        raise ValueError(f"cutout {path} is fully opaque (alpha 255 everywhere): expected alpha 0 "
                         "around the object (a cutout, not a photo)")
    if alpha.max() <= 255 * ALPHA_THRESHOLD:
        raise ValueError(f"cutout {path} has alpha <= {ALPHA_THRESHOLD} everywhere: "
                         "expected an object with opaque pixels")
    rows, cols = np.flatnonzero(alpha.any(axis=1)), np.flatnonzero(alpha.any(axis=0))
    image = image[rows[0]: rows[-1] + 1, cols[0]: cols[-1] + 1]
    h, w = image.shape[:2]
    image = premultiply(image)
    if max_side_px is not None and max(h, w) > max_side_px:
        s = max_side_px / max(h, w)
        image = cv2.resize(image, (max(1, round(w * s)), max(1, round(h * s))), interpolation=cv2.INTER_AREA)
    return Cutout(name, category, pyramid(image))


def pyramid(image: np.ndarray, min_side_px: int = 8) -> tuple[np.ndarray, ...]:
    """``image`` and its ``cv2.pyrDown`` halvings while the shorter side stays >= min_side_px."""
    levels = [image]
    while min(levels[-1].shape[:2]) >= 2 * min_side_px:
        levels.append(cv2.pyrDown(levels[-1]))
    return tuple(levels)


def premultiply(bgra: np.ndarray) -> np.ndarray:
    """(h, w, 4) uint8 BGRA -> the same with B, G, R multiplied by alpha / 255 (rounded)."""
    out = bgra.copy()
    alpha = bgra[:, :, 3:4].astype(np.uint16)
    out[:, :, :3] = ((bgra[:, :, :3].astype(np.uint16) * alpha + 127) // 255).astype(np.uint8)
    return out


def load_sources(foregrounds: str | os.PathLike, backgrounds: str | os.PathLike,
                 distractors: str | os.PathLike | None = None,
                 max_side_px: int | None = None, occluders: str | os.PathLike | None = None,
                 contexts: str | os.PathLike | None = None) -> Sources:
    """Read and check every input of a run.

    Args:
        foregrounds: folder of ``<category>/*.png`` RGBA cutouts.
        backgrounds: folder of background photos (any size, jpg/png/...).
        distractors: optional folder of ``*.png`` RGBA cutouts never annotated.
        occluders: optional folder of ``*.png`` RGBA cutouts pasted across objects, never annotated.
        contexts: optional folder of the cutouts' contexts (``synthgen.foreground_context``).
        max_side_px: see ``load_cutout``.

    Raises:
        FileNotFoundError: a folder does not exist.
        ValueError: a folder is empty, an image is corrupt, a cutout is not a proper cutout.
    """
    digest = hashlib.sha256()
    foregrounds = Path(foregrounds)
    if not foregrounds.is_dir():
        raise FileNotFoundError(f"foregrounds folder {foregrounds} does not exist or is not a folder")
    # Hidden files and folders (macOS "._x.png" resource forks, ".thumbnails") are never inputs,
    # here as in synthloc.fileio.list_images.
    loose = sorted(p.name for p in foregrounds.iterdir()
                   if p.is_file() and p.suffix.lower() in IMAGE_EXTENSIONS and not p.name.startswith("."))
    if loose:
        raise ValueError(f"foregrounds folder {foregrounds} holds images directly ({loose[0]}, ...): "
                         "expected one sub-folder per category, foregrounds/<category>/*.png")
    category_dirs = sorted(p for p in foregrounds.iterdir() if p.is_dir() and not p.name.startswith("."))
    for folder in category_dirs:
        check_utf8_name(folder, "foregrounds folder")
    if not category_dirs:
        raise ValueError(f"foregrounds folder {foregrounds} has no category sub-folders: "
                         "expected foregrounds/<category>/*.png")
    cutouts = []
    for folder in category_dirs:
        for path in list_images(folder, "category folder"):
            name = f"{folder.name}/{path.name}"
            cutouts.append(load_cutout(path, name, folder.name, max_side_px))
            _add_file(digest, "foreground", name, path)
    background_paths = tuple(list_images(backgrounds, "backgrounds folder"))
    sizes = []
    for path in background_paths:
        # Decoded so that a corrupt file fails now, before anything is written, not in the
        # middle of the run; the size bounds the background's magnification.
        image = read_image(path, cv2.IMREAD_COLOR)
        sizes.append((int(image.shape[1]), int(image.shape[0])))
        _add_file(digest, "background", path.name, path)
    distractor_cutouts = []
    if distractors is not None:
        for path in list_images(distractors, "distractors folder"):
            distractor_cutouts.append(load_cutout(path, path.name, None, max_side_px))
            _add_file(digest, "distractor", path.name, path)
    occluder_cutouts = []
    if occluders is not None:
        for path in list_images(occluders, "occluders folder"):
            occluder_cutouts.append(load_cutout(path, path.name, None, max_side_px))
            _add_file(digest, "occluder", path.name, path)
    context_cutouts = ()
    if contexts is not None:
        context_cutouts, files = load_contexts(contexts, foregrounds, tuple(cutouts))
        for path in files:
            _add_file(digest, "context", path.relative_to(contexts).as_posix(), path)
    return Sources(tuple(p.name for p in category_dirs), tuple(cutouts), background_paths,
                   tuple(distractor_cutouts), digest.hexdigest(), tuple(occluder_cutouts), tuple(sizes),
                   context_cutouts)


def _add_file(digest, kind: str, name: str, path: Path) -> None:
    digest.update(f"{kind}\0{name}\0".encode())
    digest.update(hashlib.sha256(path.read_bytes()).digest())


def load_background(path: Path, cover_wh: tuple[float, float]) -> np.ndarray:
    """A background as (h, w, 3) uint8 BGR, shrunk (area interpolation) to just cover ``cover_wh``.

    Shrinking once here keeps every later crop a small resampling and bounds the memory a
    cached background takes; an image smaller than ``cover_wh`` is returned as it is.
    """
    image = read_image(path, cv2.IMREAD_COLOR)
    h, w = image.shape[:2]
    s = max(cover_wh[0] / w, cover_wh[1] / h)
    if s < 1.0:
        size = (max(1, int(np.ceil(w * s))), max(1, int(np.ceil(h * s))))
        image = cv2.resize(image, size, interpolation=cv2.INTER_AREA)
    return image


class BackgroundCache:
    """Least-recently-used backgrounds of one worker, bounded in bytes.

    What ``get`` returns depends on the file alone, never on what is cached, so caching cannot
    change the output.
    """

    def __init__(self, paths: tuple[Path, ...], cover_wh: tuple[float, float], budget_bytes: int = 256 << 20):
        self.paths, self.cover_wh, self.budget_bytes = paths, cover_wh, budget_bytes
        self._cache: OrderedDict[int, np.ndarray] = OrderedDict()
        self._bytes = 0

    def get(self, index: int) -> np.ndarray:
        if index in self._cache:
            self._cache.move_to_end(index)
            return self._cache[index]
        image = load_background(self.paths[index], self.cover_wh)
        self._cache[index] = image
        self._bytes += image.nbytes
        while self._bytes > self.budget_bytes and len(self._cache) > 1:
            _, old = self._cache.popitem(last=False)
            self._bytes -= old.nbytes
        return image


# --------------------------------------------------------------- foreground contexts
@dataclass(frozen=True)
class Context:
    """One object's context, cropped to its alpha > 0 box.

    Attributes:
        pyramid: as ``sources.Cutout.pyramid``, at the scale of the object's cutout.
        offset_xy: the context's top-left relative to its object's (both cropped to alpha > 0),
            in pixels of the object cutout's full-resolution level.
    """

    pyramid: tuple[np.ndarray, ...]
    offset_xy: tuple[float, float]


def _alpha_box(alpha: np.ndarray) -> tuple[int, int, int, int]:
    x, y, w, h = cv2.boundingRect((alpha > 0).view(np.uint8))
    return x, y, w, h


def load_contexts(folder: str | os.PathLike, foregrounds: str | os.PathLike, cutouts: tuple
                  ) -> tuple[tuple[Context | None, ...], list[Path]]:
    """The context of each object cutout (None where it has none), and the files read.

    Args:
        folder: ``--foreground-context``, ``<category>/<name>.png`` like the foregrounds.
        foregrounds: the ``--foregrounds`` folder the cutouts were read from.
        cutouts: ``Sources.cutouts`` (their names and loaded sizes).

    Raises:
        FileNotFoundError: the folder does not exist.
        ValueError: no context file, a context file with no object of its name, of another size than its
            object's, without alpha or fully transparent.
    """
    root = Path(folder)
    if not root.is_dir():
        raise FileNotFoundError(f"--foreground-context folder {root} does not exist or is not a folder")
    files = sorted(p for p in root.rglob("*") if p.is_file() and p.suffix.lower() in IMAGE_EXTENSIONS
                   and not any(part.startswith(".") for part in p.relative_to(root).parts))
    if not files:
        raise ValueError(f"--foreground-context folder {root} holds no image: expected <category>/<name>.png "
                         "contexts of --foregrounds cutouts (cutouts --context-out)")
    index = {cutout.name: k for k, cutout in enumerate(cutouts)}
    contexts: list[Context | None] = [None] * len(cutouts)
    for path in files:
        name = path.relative_to(root).as_posix()
        if name not in index:
            raise ValueError(f"context {path} has no foreground cutout {name}: expected "
                             f"--foreground-context to hold <category>/<name>.png of --foregrounds cutouts")
        k = index[name]
        raw = read_image(Path(foregrounds) / name, cv2.IMREAD_UNCHANGED)
        image = read_image(path, cv2.IMREAD_UNCHANGED)
        if image.ndim != 3 or image.shape[2] != 4 or image.dtype != np.uint8:
            raise ValueError(f"context {path} is not an 8-bit RGBA image: expected the RGBA PNG of cutouts --context-out")
        if image.shape[:2] != raw.shape[:2]:
            raise ValueError(f"context {path} is {image.shape[1]}x{image.shape[0]} but its cutout {name} is "
                             f"{raw.shape[1]}x{raw.shape[0]}: expected the same size "
                             "(registered pixel for pixel)")
        if not image[:, :, 3].any():
            raise ValueError(f"context {path} is fully transparent: expected context pixels with alpha > 0")
        ox, oy, ow, _ = _alpha_box(raw[:, :, 3])
        cx, cy, cw, ch = _alpha_box(image[:, :, 3])
        crop = premultiply(image[cy:cy + ch, cx:cx + cw])
        s = cutouts[k].premultiplied_bgra.shape[1] / ow  # load_cutout's shrink of large cutouts
        if s != 1.0:
            crop = cv2.resize(crop, (max(1, round(cw * s)), max(1, round(ch * s))), interpolation=cv2.INTER_AREA)
        contexts[k] = Context(pyramid(crop), ((cx - ox) * s, (cy - oy) * s))
    return tuple(contexts), files
