"""File IO shared by the synthloc packages: atomic writes, checked image reads, PFM, YAML/JSON.

Every writer goes through ``atomic_path``: the data lands in a temporary file beside the target
and is renamed over it only once complete, so a crash or Ctrl-C never leaves a truncated file.
Every reader turns a missing or undecodable file into ``FileNotFoundError``/``ValueError``
naming the path and what was expected.
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import re
import shutil
import tempfile
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import yaml

from synthloc import image_header
from synthloc.errors import DiskFullError


def _current_umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


_UMASK = _current_umask()

IMAGE_EXTENSIONS = (".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff", ".webp")


# ------------------------------------------------------------------------------ atomic writes
@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it onto ``path`` when the block succeeds.

    The temporary file is removed when the block raises (KeyboardInterrupt included), so the
    target is either the old file or the complete new one, never a partial one.
    """
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp" + path.suffix, dir=path.parent)
    except OSError as e:  # a read-only or missing folder: name the user's file, not the temporary
        raise _cannot_write(e, path) from None
    os.close(fd)
    tmp_path = Path(tmp)
    os.chmod(tmp_path, 0o666 & ~_UMASK)  # mkstemp makes 0600; outputs get the usual permissions
    try:
        yield tmp_path
        os.replace(tmp_path, path)
    except BaseException as e:
        with contextlib.suppress(FileNotFoundError):
            tmp_path.unlink()
        if isinstance(e, OSError) and e.errno in (errno.ENOSPC, errno.EDQUOT) and not isinstance(e, DiskFullError):
            raise _cannot_write(e, path) from None  # the previous file, if any, is unchanged
        if isinstance(e, OSError) and e.filename in (str(tmp_path), tmp_path):
            raise _cannot_write(e, path) from None  # a read-only file system, say
        raise


# ``atomic_path`` temporaries: ".<target name>.<8 random characters>.tmp[<suffix>]"
# (and the ".old" folders of earlier versions' folder staging): hidden, named for their target, and recognisable after a kill -9.
_TEMPORARY = re.compile(r"^\..+\.[a-z0-9_]{8}\.(?:tmp(?:\.[^.]*)?|old)$")


def remove_temporaries(folder: str | os.PathLike) -> list[Path]:
    """Remove the temporaries a killed writer left in ``folder`` (not in its subfolders).

    Only for a folder whose writer is known to be gone: the next start of the same run
    (``generate --resume``, ``detect train`` in its run folder).

    Returns:
        What was removed.
    """
    folder = Path(folder)
    if not folder.is_dir():
        return []
    removed = []
    for path in sorted(folder.iterdir()):
        if _TEMPORARY.match(path.name):
            if path.is_dir() and not path.is_symlink():
                shutil.rmtree(path, ignore_errors=True)
            else:
                with contextlib.suppress(FileNotFoundError):
                    path.unlink()
            removed.append(path)
    return removed


def _cannot_write(error: OSError, path: Path) -> OSError:
    """The error of a temporary file, told about the file the user asked for."""
    if error.errno in (errno.ENOSPC, errno.EDQUOT):
        return DiskFullError(error.errno, f"cannot write {path}: the disk is full ({os.strerror(error.errno)})")
    return type(error)(error.errno, f"cannot write {path}: {error.strerror or error}")


def write_bytes_atomic(path: str | os.PathLike, data: bytes) -> None:
    """Write bytes to ``path`` atomically."""
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())


def write_text_atomic(path: str | os.PathLike, text: str) -> None:
    """Write UTF-8 text to ``path`` atomically."""
    write_bytes_atomic(path, text.encode("utf-8"))


def write_json_atomic(path: str | os.PathLike, obj: Any, indent: int | None = None) -> None:
    """Write ``obj`` as strict JSON (NaN and inf are refused) to ``path`` atomically."""
    write_text_atomic(path, json.dumps(obj, indent=indent, allow_nan=False) + "\n")


def write_yaml_atomic(path: str | os.PathLike, obj: Any) -> None:
    """Write ``obj`` as plain block YAML to ``path`` atomically."""
    write_text_atomic(path, yaml.safe_dump(obj, sort_keys=False, default_flow_style=None))


# ----------------------------------------------------------------- outputs apart from inputs
NamedPaths = Iterable[tuple[str, "str | os.PathLike | None"]]


def check_outputs_apart(inputs: NamedPaths, outputs: NamedPaths = (), output_folders: NamedPaths = (),
                        folders: NamedPaths = ()) -> None:
    """Refuse a command whose outputs would overwrite, delete or write into one of its inputs.

    The one guard every command calls before it writes anything. Paths are compared after
    resolving symlinks and ``..``, and existing files also by inode (a hard link is the same file).

    Args:
        inputs: ``(option, path)`` of what the command reads (None entries are skipped). A
            folder is protected as a whole: nothing may be written into it. Give the files of a
            folder that is only listed (``--images photos/``), so that a results file may go
            beside them.
        outputs: ``(option, path)`` of the files the command writes.
        output_folders: ``(option, path)`` of what the command fills, replaces or clears (its
            folders, or the files it replaces there): none of them may be, hold, or lie inside an
            input.
        folders: ``(option, path)`` of output folders as ``output_folders``, which also must be
            folders or new (``--overlays preds.json`` is refused before any work).

    Outputs are also apart from each other: two output files (or an output file and an output
    folder) that resolve to one path are refused, and an output file must not be a folder.

    Raises:
        ValueError: naming the output and the input it would destroy, or the two outputs that
            collide (exit 2, nothing written).
        NotADirectoryError, IsADirectoryError: an output of the wrong kind (exit 2).
    """
    by_path: dict[Path, tuple[str, Path]] = {}
    by_inode: dict[tuple[int, int], tuple[str, Path]] = {}
    for option, given in inputs:
        if given is None:
            continue
        path = Path(given)
        by_path.setdefault(path.resolve(), (option, path))
        inode = _inode(path)
        if inode is not None:
            by_inode.setdefault(inode, (option, path))
    input_folders = {resolved: named for resolved, named in by_path.items() if named[1].is_dir()}

    def refuse(option: str, path: Path, why: str, named: tuple[str, Path]) -> ValueError:
        return ValueError(f"{option} {path} {why} the input {named[0]} {named[1]}: expected outputs apart "
                          "from the inputs (nothing was written)")

    written: dict[Path, tuple[str, Path, str]] = {}  # output path -> (option, path, kind)
    for kind, entries in (("file", outputs), ("folder", output_folders), ("folder", folders)):
        for option, given in entries:
            if given is None:
                continue
            path = Path(given)
            resolved = path.resolve()
            if resolved in by_path:
                raise refuse(option, path, "is", by_path[resolved])
            inode = _inode(path)
            if inode in by_inode:
                raise refuse(option, path, "is a link to", by_inode[inode])
            for parent in resolved.parents:
                if parent in input_folders:
                    raise refuse(option, path, "lies inside", input_folders[parent])
            if kind == "folder":
                for input_path, named in by_path.items():
                    if resolved in input_path.parents:
                        raise refuse(option, path, "holds", named)
            if kind == "file" and path.is_dir():
                raise IsADirectoryError(f"{option} {path} is a folder: expected a file name (nothing was written)")
            if entries is folders and path.exists() and not path.is_dir():
                raise NotADirectoryError(f"{option} {path} is a file: expected a folder, new or existing "
                                         "(nothing was written)")
            earlier = written.get(resolved)
            if earlier is not None and "file" in (kind, earlier[2]):
                if earlier[:2] == (option, path):
                    raise ValueError(f"{option} {path} would be written twice (two inputs of one name): expected "
                                     "inputs whose names differ (nothing was written)")
                raise ValueError(f"{option} {path} is also {earlier[0]} {earlier[1]}: expected each output its own "
                                 "path (nothing was written)")
            written.setdefault(resolved, (option, path, kind))


def input_files(path: str | os.PathLike | None) -> list[Path]:
    """For ``check_outputs_apart``: the files directly in a folder that a command lists (its
    images, masks), or ``[path]`` for a file; nothing for None or a missing path."""
    if path is None:
        return []
    path = Path(path)
    if path.is_dir():
        return sorted(p for p in path.iterdir() if p.is_file())
    return [path] if path.exists() else []


def _inode(path: Path) -> tuple[int, int] | None:
    try:
        st = path.stat()
    except OSError:
        return None
    return (st.st_dev, st.st_ino) if path.is_file() else None


# ------------------------------------------------------------------------------- plain reads
def read_json(path: str | os.PathLike, what: str = "JSON file") -> Any:
    """Read a JSON file; a missing or malformed file raises an error naming it."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{what} {path} does not exist")
    try:
        with open(path, encoding="utf-8") as f:
            return json.load(f)
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise ValueError(f"{what} {path} is not valid JSON ({e})") from None
    except RecursionError:  # json's decoder recurses once per nesting level
        raise ValueError(f"{what} {path} is nested too deeply to read (thousands of [ or {{): expected a "
                         "plain JSON file") from None


def read_yaml(path: str | os.PathLike, what: str = "YAML file") -> Any:
    """Read a YAML file with ``yaml.safe_load`` (no object construction from tags)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{what} {path} does not exist")
    try:
        with open(path, encoding="utf-8") as f:
            return yaml.safe_load(f)
    except (yaml.YAMLError, UnicodeDecodeError) as e:
        detail = str(e).replace("\n", " ")
        raise ValueError(f"{what} {path} is not valid YAML ({detail})") from None


# ------------------------------------------------------------------------------------ images
def read_image(path: str | os.PathLike, flags: int = cv2.IMREAD_COLOR) -> np.ndarray:
    """Read an image with OpenCV, raising instead of returning None.

    The header is read first (``synthloc.image_header``): an image that declares more pixels
    than ``image_header.max_pixels()`` (200 million, or ``SYNTHLOC_MAX_IMAGE_PIXELS``) is refused
    before anything is decoded, and a PNG cut short or a TIFF of float or 32-bit samples (unless
    ``flags`` keep the depth) is refused with that reason; OpenCV's own log lines are silenced.

    Args:
        path: image file.
        flags: a ``cv2.IMREAD_*`` flag; ``IMREAD_COLOR`` gives (H, W, 3) uint8 BGR,
            ``IMREAD_UNCHANGED`` keeps alpha and 16-bit depth.

    Raises:
        FileNotFoundError: no such file.
        ValueError: the file exists but is not a decodable image, or is too large.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"image {path} does not exist")
    # imdecode from bytes: works for non-ASCII paths and never prints libpng warnings as errors.
    data = np.fromfile(str(path), dtype=np.uint8)
    header = image_header.read_header(data.tobytes())
    if header is not None:
        image_header.check_header(path, header, flags)
    image = _decode(data, flags) if data.size else None
    if image is None and flags in _REDUCED_FLAGS:
        # Reduced decodes fail on images smaller than the reduction: decode them whole.
        image = _decode(data, _REDUCED_FLAGS[flags])
    if image is None:
        damaged = "" if header is None else f": its {header.format} data ({header.width}x{header.height}) is damaged"
        if header is not None and header.format == "JPEG" and not data[-2:].tobytes() == b"\xff\xd9":
            damaged = ": it is truncated (its JPEG data has no end-of-image marker)"
        raise ValueError(f"image {path} cannot be decoded{damaged}: expected a whole PNG, JPEG, BMP, TIFF or WebP "
                         "file")
    return image


def _decode(data: np.ndarray, flags: int) -> np.ndarray | None:
    level = cv2.utils.logging.getLogLevel()
    cv2.utils.logging.setLogLevel(cv2.utils.logging.LOG_LEVEL_SILENT)  # what fails is said by read_image
    try:
        return cv2.imdecode(data, flags)
    except cv2.error:
        return None
    finally:
        cv2.utils.logging.setLogLevel(level)


_REDUCED_FLAGS = {
    cv2.IMREAD_REDUCED_COLOR_2: cv2.IMREAD_COLOR, cv2.IMREAD_REDUCED_COLOR_4: cv2.IMREAD_COLOR,
    cv2.IMREAD_REDUCED_COLOR_8: cv2.IMREAD_COLOR, cv2.IMREAD_REDUCED_GRAYSCALE_2: cv2.IMREAD_GRAYSCALE,
    cv2.IMREAD_REDUCED_GRAYSCALE_4: cv2.IMREAD_GRAYSCALE, cv2.IMREAD_REDUCED_GRAYSCALE_8: cv2.IMREAD_GRAYSCALE,
}


def read_image_size(path: str | os.PathLike) -> tuple[int, int]:
    """(width, height) of an image as ``read_image`` returns it (EXIF orientation applied).

    JPEG photos from phones often carry an EXIF orientation; OpenCV's colour and grayscale
    reads rotate them upright, ``IMREAD_UNCHANGED`` does not. Every size check of the project
    uses this function so that annotation sizes and decoded images always agree.
    """
    image = read_image(path, cv2.IMREAD_GRAYSCALE)
    return int(image.shape[1]), int(image.shape[0])


def orientation_note(path: str | os.PathLike) -> str:
    """A clause for size-mismatch messages when an EXIF orientation turns the image, else "".

    A size that matches the stored pixels but not the upright image usually means that a tool
    ignored the orientation (LabelMe, OpenCV and every synthloc command apply it).
    """
    upright = read_image_size(path)
    stored = read_image(path, cv2.IMREAD_GRAYSCALE | cv2.IMREAD_IGNORE_ORIENTATION).shape[1::-1]
    if upright == tuple(stored):
        return ""
    return (f" (its EXIF orientation turns the stored {stored[0]}x{stored[1]} pixels upright to "
            f"{upright[0]}x{upright[1]}, the size it is read at)")


def encode_image(path: str | os.PathLike, image: np.ndarray, params: list[int] | None = None) -> bytes:
    """Encode an image in the format given by the extension of ``path``."""
    ok, buf = cv2.imencode(Path(path).suffix or ".png", image, params or [])
    if not ok:
        raise ValueError(f"cannot encode an image of shape {image.shape} as {Path(path).suffix}")
    return buf.tobytes()


def write_image_atomic(path: str | os.PathLike, image: np.ndarray, params: list[int] | None = None) -> None:
    """Encode ``image`` by the extension of ``path`` and write it atomically."""
    write_bytes_atomic(path, encode_image(path, image, params))


def list_images(folder: str | os.PathLike, what: str = "image folder",
                extensions: tuple[str, ...] = IMAGE_EXTENSIONS) -> list[Path]:
    """Image files directly in ``folder``, sorted by name.

    Raises:
        FileNotFoundError: the folder does not exist.
        ValueError: it holds no image with one of ``extensions``, or one whose name is not UTF-8.
    """
    folder = Path(folder)
    if not folder.is_dir():
        raise FileNotFoundError(f"{what} {folder} does not exist or is not a folder")
    # Hidden files (macOS "._x.png" resource forks, editors' temp files) are never inputs.
    files = sorted(p for p in folder.iterdir()
                   if p.is_file() and p.suffix.lower() in extensions and not p.name.startswith("."))
    if not files:
        raise ValueError(f"{what} {folder} holds no images (expected {', '.join(extensions)} files)")
    for path in files:
        check_utf8_name(path, what)
    return files


def check_utf8_name(path: Path, what: str) -> None:
    """Refuse (ValueError, naming it by its bytes) a name that is not UTF-8: JSON and YAML cannot hold it."""
    try:
        path.name.encode("utf-8")
    except UnicodeEncodeError:
        raise ValueError(f"{what} {path.parent}: the name {os.fsencode(path.name)!r} is not valid UTF-8: expected "
                         "UTF-8 file and folder names (names are written into the outputs); rename it") from None


def images_from(path: str | os.PathLike, what: str = "images") -> list[Path]:
    """A single image file, or the sorted images of a folder."""
    path = Path(path)
    if path.is_file():
        return [path]
    return list_images(path, what=what)


# ----------------------------------------------------------------------------------------- PFM
def write_pfm(path: str | os.PathLike, array: np.ndarray) -> None:
    """Write a float32 array as standard PFM (little endian, bottom row first), atomically.

    Args:
        path: output file.
        array: (H, W) or (H, W, 3) array; converted to float32, NaN and inf kept as they are.
    """
    data = np.asarray(array, dtype=np.float32)
    if data.ndim == 2:
        header = b"Pf"
    elif data.ndim == 3 and data.shape[2] == 3:
        header = b"PF"
    else:
        raise ValueError(f"PFM needs an (H, W) or (H, W, 3) array, got shape {data.shape}")
    h, w = data.shape[:2]
    body = np.ascontiguousarray(np.flipud(data)).astype("<f4").tobytes()
    write_bytes_atomic(path, header + b"\n" + f"{w} {h}\n-1.0\n".encode("ascii") + body)


def read_pfm(path: str | os.PathLike) -> np.ndarray:
    """Read a PFM file into a float32 array, top row first ((H, W) or (H, W, 3)).

    Raises:
        FileNotFoundError: no such file.
        ValueError: not a PFM file, or a truncated one.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"PFM file {path} does not exist")
    raw = path.read_bytes()
    fields, pos = [], 0
    # Header tokens: kind, width, height, scale, separated by any whitespace.
    while len(fields) < 4:
        while pos < len(raw) and raw[pos : pos + 1].isspace():
            pos += 1
        end = pos
        while end < len(raw) and not raw[end : end + 1].isspace():
            end += 1
        if end == pos or end == len(raw):
            raise ValueError(f"{path} is not a PFM file (missing or truncated 'Pf'/'PF' header)")
        fields.append(raw[pos:end])
        pos = end
    pos += 1  # exactly one whitespace byte ends the header
    try:
        kind = fields[0].decode("ascii")
        width, height, scale = int(fields[1]), int(fields[2]), float(fields[3])
    except (ValueError, UnicodeDecodeError):
        raise ValueError(f"{path} is not a PFM file (expected a 'Pf' or 'PF' header)") from None
    if kind not in ("Pf", "PF") or width <= 0 or height <= 0 or scale == 0 or not np.isfinite(scale):
        raise ValueError(f"{path} is not a PFM file (header {b' '.join(fields).decode('ascii', 'replace')})")
    channels = 3 if kind == "PF" else 1
    dtype = "<f4" if scale < 0 else ">f4"
    count = width * height * channels
    if len(raw) - pos < 4 * count:
        raise ValueError(f"PFM file {path} is truncated: expected {count} floats")
    data = np.frombuffer(raw, dtype=dtype, count=count, offset=pos).astype(np.float32)
    shape = (height, width, 3) if channels == 3 else (height, width)
    return np.ascontiguousarray(np.flipud(data.reshape(shape)))
