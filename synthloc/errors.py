"""The two errors that are neither bad input nor bugs, but conditions the user clears before
running again; ``synthloc.cli`` reports both as one line, exit 2 (kept apart from ``fileio`` and
``outputs`` so that the CLI layer imports them without OpenCV)."""

from __future__ import annotations


class DiskFullError(OSError):
    """No space left (or quota exceeded) while writing a named output; the previous file, if
    any, is untouched (``fileio.atomic_path``)."""

    def __str__(self) -> str:
        return str(self.strerror)


class FolderInUseError(RuntimeError):
    """Another run holds an output folder's lock (``outputs.folder_lock``)."""
