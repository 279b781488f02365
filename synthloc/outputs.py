"""Output and run folders: one writer at a time, and a record of what each run wrote there.

Every command that writes into a folder (``synthgen generate``/``merge``/``assets``/``cutouts``,
``detect train``'s run folder, ``detect predict --overlays/--depth-maps``, ``stereo disparity``,
``depth-labels``, ``localize --ply``, ``rectify``) opens it with ``output_folder``:

- **Lock.** ``FOLDER/.synthloc.lock`` (``filelock``, never waited for): a second writer fails at
  once with ``FolderInUseError`` (exit 2) naming the folder and the run that holds it, whose
  pid, command and start time are in ``FOLDER/.synthloc.lock.holder``. The kernel releases the
  lock of a killed run; both files go when the run ends.
- **Record.** ``FOLDER/.synthloc-outputs.json``: the command and the paths (relative to the
  folder, files or whole folders) its run wrote there. It is the only basis of ``--overwrite``
  (which removes exactly those paths) and of "is a run here?".
- **The rule.** A folder that holds files is refused unless ``--overwrite`` (or a command's
  ``--resume``); with ``--overwrite``, output files that no recorded run of the same command
  wrote are refused, never removed, and files beside the outputs (notes, say) are left alone.
- **Staging.** Temporaries a killed run left (``fileio.atomic_path`` names,
  ``staged_files`` folders) are removed when the lock is taken: no writer is alive then.

These three hidden files are bookkeeping: they never count as "the folder holds files", are
never an output, and input listings (``fileio.list_images``) skip hidden files.
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import shutil
import tempfile
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path, PurePosixPath

import filelock

from synthloc.errors import DiskFullError, FolderInUseError
from synthloc.fileio import read_json, remove_temporaries, write_json_atomic

log = logging.getLogger(__name__)

LOCK = ".synthloc.lock"
HOLDER = ".synthloc.lock.holder"
RECORD = ".synthloc-outputs.json"
BOOKKEEPING = (LOCK, HOLDER, RECORD)
RECORD_FORMAT = 1


# ------------------------------------------------------------------------------------ lock
@contextlib.contextmanager
def folder_lock(folder: str | os.PathLike, command: str, option: str = "--out") -> Iterator[None]:
    """Hold ``folder``'s lock (the folder must exist); refuse at once if another run holds it.

    The lock file is removed before the lock is released; a run that opened it in between
    finds, once it has the lock, that the path no longer names its file and tries again, so two
    runs never both hold a folder.

    Raises:
        FolderInUseError: another process (or another call in this one) holds the lock.
    """
    folder = Path(folder)
    path = folder / LOCK
    lock = None
    for _ in range(5):
        candidate = filelock.FileLock(str(path), timeout=0)
        try:
            candidate.acquire()
        except filelock.Timeout:
            raise FolderInUseError(f"{option} {folder} is being written by another run ({_holder(folder)}): "
                                   "wait for it to finish, or choose another folder") from None
        if _still_names(candidate, path):
            lock = candidate
            break
        candidate.release()
    if lock is None:
        raise FolderInUseError(f"{option} {folder} is being written by another run (its lock keeps changing): "
                               "wait for it to finish, or choose another folder")
    try:
        # Only what a refused writer's message tells (best effort: the lock itself is what counts).
        with contextlib.suppress(OSError):
            (folder / HOLDER).write_text(json.dumps({"pid": os.getpid(), "command": command,
                                                     "started": time.strftime("%Y-%m-%d %H:%M:%S")}), encoding="utf-8")
        yield
    finally:
        for name in (HOLDER, LOCK):
            with contextlib.suppress(FileNotFoundError):
                (folder / name).unlink()
        lock.release()


def _still_names(lock: filelock.BaseFileLock, path: Path) -> bool:
    """Whether ``path`` still is the file ``lock`` locked (a releasing run may just have removed it)."""
    fd = getattr(getattr(lock, "_context", None), "lock_file_fd", None)
    if fd is None:  # a filelock without the descriptor in view: trust it
        return True
    try:
        return os.path.samestat(os.fstat(fd), os.stat(path))
    except OSError:
        return False


def _holder(folder: Path) -> str:
    try:
        holder = json.loads((folder / HOLDER).read_text(encoding="utf-8"))
        return f"{holder['command']}, pid {int(holder['pid'])}, started {holder['started']}"
    except (OSError, ValueError, KeyError, TypeError):
        return "a process that has not yet said which"


# ----------------------------------------------------------------------------- the folder
@dataclass
class OutputFolder:
    """A locked output folder and what an earlier run of the same command recorded in it.

    Attributes:
        path: the folder.
        command: e.g. ``"synthgen generate"``.
        recorded: an earlier run of ``command`` is recorded here (or a legacy marker says so).
        earlier: the recorded paths (relative, POSIX) that still exist.
    """

    path: Path
    command: str
    option: str
    recorded: bool
    earlier: list[str]

    def remove_earlier(self, names: Iterable[str] | None = None) -> None:
        """Remove what the earlier run wrote (all of it, or those of ``names`` it wrote)."""
        chosen = self.earlier if names is None else [n for n in names if n in self.earlier]
        remove_paths(self.path / n for n in chosen)
        self.earlier = [n for n in self.earlier if n not in chosen]

    def refuse_foreign(self, names: Iterable[str]) -> None:
        """Refuse to write ``names`` (relative paths) where such a file exists that no recorded
        run of this command wrote: it is someone else's and is never replaced.

        Raises:
            FileExistsError: naming the files.
        """
        earlier = set(self.earlier)
        foreign = sorted(n for n in names if (self.path / n).exists() and not _covered(n, earlier))
        if foreign:
            raise FileExistsError(f"{self.option} {self.path} already holds {_shown(foreign)}, which no earlier "
                                  f"{self.command} run wrote there: they are not replaced; move them away or "
                                  "choose another folder")

    def record(self, names: Iterable[str]) -> None:
        """Record ``names`` (relative paths this run writes) with what the earlier run left."""
        files = sorted(set(self.earlier) | {PurePosixPath(n).as_posix() for n in names})
        write_json_atomic(self.path / RECORD, {"format": RECORD_FORMAT, "command": self.command, "files": files},
                          indent=1)
        self.earlier = files


@contextlib.contextmanager
def output_folder(path: str | os.PathLike, command: str, *, option: str = "--out", overwrite: bool = False,
                  resume: bool = False, scope: Callable[[Path], list[str]] | None = None,
                  legacy: Callable[[Path], list[str] | None] | None = None, require_empty: bool = True,
                  hint: str = "", lock: bool = True) -> Iterator[OutputFolder]:
    """Open an output folder for one run of ``command`` (the module docstring's rule).

    Args:
        path: the folder, new or existing (missing parents are made, and removed again when
            the run leaves nothing in them).
        command: the command that writes it; only its own earlier runs' files are removed.
        option: the option naming the folder, for messages.
        overwrite: ``--overwrite`` was given; resume: ``--resume`` (the caller checks the run).
        scope: the existing paths (relative) in the folder that are outputs of ``command``;
            default: every file not hidden (a folder that is all output).
        legacy: the paths an earlier version's run recorded its own way (None: no such run).
        require_empty: refuse a folder that holds anything without ``overwrite``/``resume``;
            False: only outputs in ``scope`` count (the caller decides about them).
        hint: appended to the "already holds files" message (e.g. "or --resume ...").
        lock: take the lock (False: only read the record, for DDP ranks other than 0).

    Raises:
        NotADirectoryError: ``path`` is a file.
        FolderInUseError: another run writes the folder.
        FileExistsError: the folder holds files (without ``overwrite``), or, with it, outputs
            that no recorded run of ``command`` wrote.
    """
    folder = Path(path)
    if folder.exists() and not folder.is_dir():
        raise NotADirectoryError(f"{option} {folder} is a file: expected a folder (new or empty)")
    created = [p for p in (folder, *folder.parents) if not p.exists()]
    if lock:
        try:
            folder.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            raise type(e)(e.errno, f"cannot create {option} {folder}: {e.strerror or e}") from None
    try:
        with folder_lock(folder, command, option) if lock else contextlib.nullcontext():
            if lock:
                for stale in remove_temporaries(folder):
                    log.info("removed %s, left by an interrupted run", stale)
            opened = _open(folder, command, option, legacy)
            if not resume:
                _check(opened, overwrite, scope, require_empty, hint)
            had_record = (folder / RECORD).exists()
            try:
                yield opened
            except BaseException:
                # A run that fails before writing any of its files leaves no record of them (and
                # so, in a folder it made, nothing at all).
                if lock and not had_record and not any((folder / n).exists() for n in opened.earlier):
                    with contextlib.suppress(FileNotFoundError):
                        (folder / RECORD).unlink()
                raise
    finally:
        if lock:
            _remove_if_unused(created)


@contextlib.contextmanager
def files_into(command: str, folders: Iterable[tuple[str, Path | None, Iterable[str]]],
               overwrite: bool = False) -> Iterator[dict[Path, OutputFolder]]:
    """Open the output folders of a command that writes files named in advance (per input).

    Each folder is locked for the block, refused when it holds files (unless ``overwrite``) or
    holds one of ``names`` that no earlier run of ``command`` wrote; the earlier run's files are
    removed and this run's names recorded. Options naming one folder share it.

    Args:
        command: e.g. ``"stereo disparity"``.
        folders: ``(option, folder or None, names relative to it)``; None entries are skipped.
        overwrite: ``--overwrite`` was given.

    Yields:
        ``{folder as given: OutputFolder}`` (to record files only known as they are written).
    """
    grouped: dict[Path, tuple[list[str], Path, set[str]]] = {}
    for option, path, names in folders:
        if path is not None:
            options, _, all_names = grouped.setdefault(Path(path).resolve(), ([], Path(path), set()))
            options.append(option)
            all_names.update(names)
    opened = {}
    with contextlib.ExitStack() as stack:
        for options, path, names in grouped.values():
            folder = stack.enter_context(output_folder(path, command, option="/".join(options), overwrite=overwrite))
            folder.refuse_foreign(names)
            folder.remove_earlier()
            folder.record(names)
            opened[path] = folder
        yield opened


def _open(folder: Path, command: str, option: str, legacy) -> OutputFolder:
    names = None
    if (folder / RECORD).is_file():
        data = read_json(folder / RECORD, "output record")
        files = data.get("files") if isinstance(data, dict) else None
        if not (isinstance(files, list) and all(isinstance(n, str) for n in files)):
            raise ValueError(f"output record {folder / RECORD} is malformed (expected {{\"command\", \"files\"}}): "
                             "remove the earlier outputs yourself or choose another folder")
        if data.get("command") == command:
            names = files
    elif legacy is not None and folder.is_dir():
        names = legacy(folder)
    # Only paths inside the folder: a record that lists "../x", "/x" or a path through a symlinked
    # subfolder removes nothing outside it.
    earlier = [n for n in (names or []) if _present_inside(folder, n)]
    return OutputFolder(folder, command, option, names is not None, earlier)


def _check(folder: OutputFolder, overwrite: bool, scope, require_empty: bool, hint: str) -> None:
    """Refuse a folder that holds files (without ``overwrite``) or foreign outputs (with it)."""
    outputs = scope(folder.path) if scope is not None else visible_files(folder.path)
    held = visible_entries(folder.path) if require_empty else outputs
    if held and not overwrite:
        if require_empty:
            raise FileExistsError(f"{folder.option} {folder.path} already holds files: pass --overwrite to replace "
                                  f"what an earlier {folder.command} run wrote there{hint}, or choose another folder")
        return
    earlier = set(folder.earlier)
    foreign = sorted(n for n in outputs if not _covered(n, earlier))
    if foreign and folder.recorded:
        raise FileExistsError(f"--overwrite: {folder.option} {folder.path} holds {_shown(foreign)}, which no earlier "
                              f"{folder.command} run wrote there: nothing was removed; move them away, or choose "
                              "another folder")
    if foreign:
        raise FileExistsError(f"--overwrite: {folder.option} {folder.path} holds {_shown(foreign)} but is no "
                              f"{folder.command} output (no record of such a run), so they are not removed: expected "
                              f"a {folder.command} output folder or a new one")


def _remove_if_unused(created: list[Path]) -> None:
    """Remove the folders this run created (deepest first) while they are empty."""
    for path in created:
        try:
            path.rmdir()
        except OSError:
            return


# ----------------------------------------------------------------------------- helpers
def check_unique_names(named: Iterable[tuple[Path, str]], option: str) -> None:
    """Refuse outputs named after their inputs when two inputs give one name.

    The one naming rule of per-input outputs (``<stem>.pfm``, ``<stem>.png``): an output is named
    for its input's path relative to the input folder, and inputs whose names differ only in
    their extension (``a.png``, ``a.jpg``) are refused before anything is written, never one
    output written over the other.

    Args:
        named: ``(input path, output name)`` pairs.
        option: the output option, for the message.

    Raises:
        ValueError: naming both inputs and the name they share.
    """
    seen: dict[str, Path] = {}
    for source, name in named:
        if name in seen and seen[name] != source:
            raise ValueError(f"{option}: {seen[name]} and {source} would both be written as {name}: expected inputs "
                             "whose names differ beyond the extension (rename one; nothing was written)")
        seen.setdefault(name, source)


def visible_entries(folder: Path) -> list[str]:
    """Names directly in ``folder`` except the bookkeeping files."""
    if not folder.is_dir():
        return []
    return sorted(p.name for p in folder.iterdir() if p.name not in BOOKKEEPING)


def visible_files(folder: Path) -> list[str]:
    """Every file under ``folder`` (relative, POSIX) whose path has no hidden part."""
    if not folder.is_dir():
        return []
    files = []
    for p in sorted(folder.rglob("*")):
        rel = p.relative_to(folder)
        if (p.is_file() or p.is_symlink()) and not any(part.startswith(".") for part in rel.parts):
            files.append(rel.as_posix())
    return files


def files_with(extensions: Iterable[str]) -> Callable[[Path], list[str]]:
    """A ``scope``: the visible files with one of ``extensions`` (an image set's images; a
    user's notes beside them are no output)."""
    suffixes = tuple(e.lower() for e in extensions)
    return lambda folder: [n for n in visible_files(folder) if n.lower().endswith(suffixes)]


def _covered(name: str, earlier: set[str]) -> bool:
    parts = PurePosixPath(name).parts
    return any("/".join(parts[:k]) in earlier for k in range(1, len(parts) + 1))


def _present_inside(folder: Path, name: str) -> bool:
    """Whether ``name`` (from a record) exists and lies inside ``folder``, symlinked folders resolved."""
    parts = PurePosixPath(name)
    if not name or parts.is_absolute() or ".." in parts.parts or parts.parts in ((), (".",)):
        return False
    path = folder / name
    if not (path.exists() or path.is_symlink()):
        return False
    root, parent = folder.resolve(), path.parent.resolve()
    return parent == root or root in parent.parents


def _shown(names: list[str]) -> str:
    return ", ".join(names[:4]) + (f" and {len(names) - 4} more" if len(names) > 4 else "")


def remove_paths(paths: Iterable[Path]) -> None:
    """Remove files and folders (a symlink itself, never what it points to)."""
    for path in paths:
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path)
        else:
            with contextlib.suppress(FileNotFoundError):
                path.unlink()


@contextlib.contextmanager
def staged_files(folder: Path) -> Iterator[Path]:
    """A hidden staging folder inside (locked) ``folder``; on success its files move into ``folder``.

    All or nothing for a set of files (asset sets, cutouts): a failed run removes the staging
    folder, a killed one leaves it to the next run's lock to remove. Files of the same name in
    ``folder`` are replaced (the caller has refused foreign ones).
    """
    tmp = Path(tempfile.mkdtemp(prefix=".staging.", suffix=".tmp", dir=folder))
    try:
        try:
            yield tmp
        except DiskFullError as e:  # name the user's folder, not the staging one
            raise DiskFullError(e.errno, str(e).replace(str(tmp), str(folder))) from None
        for entry in sorted(tmp.iterdir()):
            os.replace(entry, folder / entry.name)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
