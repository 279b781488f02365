"""What every synthloc command line shares: argparse set-up, exit codes, logging (progress bars are
``synthloc.progress``, re-exported here as ``cli.progress``).

Exit codes (docs/architecture.md): 0 success; 2 bad input or usage, reported as one line on stderr naming the
offending file or value (a traceback only with ``--debug``); 1 an internal error; 130 Ctrl-C.
Bad input is any ``ValueError``/``OSError`` of the file-not-found family raised by the io and
config layers, which name the file or value in their messages. Two conditions the user must
clear before running again also exit 2 with one line: a full disk (``errors.DiskFullError``,
naming the file that could not be written) and an output folder that another run is writing
(``errors.FolderInUseError``, naming the folder and that run).
"""

from __future__ import annotations

import argparse
import logging
import os
import sys
import traceback
from collections.abc import Callable, Sequence
from typing import Any, NoReturn

from synthloc.errors import DiskFullError, FolderInUseError
from synthloc.progress import progress  # noqa: F401 - the CLIs call cli.progress

INPUT_ERRORS = (ValueError, FileNotFoundError, FileExistsError, NotADirectoryError,
                IsADirectoryError, PermissionError, DiskFullError, FolderInUseError)


class ArgumentParser(argparse.ArgumentParser):
    """argparse with a one-line usage error (exit 2) instead of the usage block."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see --help)\n")



def new_parser(prog: str, description: str, epilog: str | None = None) -> ArgumentParser:
    """A top-level parser whose sub-commands (``add_subparsers``) share its error handling."""
    return ArgumentParser(prog=prog, description=description, epilog=epilog,
                          formatter_class=argparse.RawDescriptionHelpFormatter)


def add_command(subparsers: Any, name: str, help_text: str, example: str) -> ArgumentParser:
    """A sub-command with a worked example in its epilog and the common options."""
    parser = subparsers.add_parser(
        name, help=help_text, description=help_text,
        epilog=f"example:\n  {example}", formatter_class=argparse.RawDescriptionHelpFormatter)
    add_common_options(parser)
    return parser


def add_common_options(parser: argparse.ArgumentParser) -> None:
    """``--quiet`` (no progress bars, warnings only) and ``--debug`` (tracebacks, debug logs)."""
    parser.add_argument("--quiet", action="store_true", help="no progress bars; only warnings and errors")
    parser.add_argument("--debug", action="store_true", help="show tracebacks and debug logging")


def run(parser: argparse.ArgumentParser, argv: Sequence[str] | None,
        dispatch: Callable[[argparse.Namespace], int | None]) -> int:
    """Parse ``argv`` and run ``dispatch(args)``, mapping outcomes onto the exit codes of docs/architecture.md."""
    try:
        args = parser.parse_args(argv)
    except SystemExit as e:  # --help (0) or a usage error (2) already printed by argparse
        return int(e.code or 0)
    debug = bool(getattr(args, "debug", False))
    quiet = bool(getattr(args, "quiet", False))
    configure_logging(debug=debug, quiet=quiet)
    try:
        return int(dispatch(args) or 0)
    except KeyboardInterrupt:
        print(f"{parser.prog}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # The reader of our stdout went away (`synthgen stats OUT | head`): not an error of ours.
        # Point stdout at devnull so the interpreter's final flush does not raise again.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1
    except INPUT_ERRORS as e:
        if debug:
            traceback.print_exc()
        print(f"{parser.prog}: error: {one_line(e)}", file=sys.stderr)
        return 2
    except Exception as e:  # noqa: BLE001 - the last resort that turns bugs into exit 1
        if debug:
            traceback.print_exc()
        print(f"{parser.prog}: internal error: {type(e).__name__}: {one_line(e)} "
              "(rerun with --debug for the traceback)", file=sys.stderr)
        return 1


def one_line(error: BaseException) -> str:
    """An exception's message on one line (OSError's ``[Errno 2] ...: 'path'`` kept whole)."""
    text = str(error) if str(error) else type(error).__name__
    return " ".join(text.split())


def configure_logging(debug: bool = False, quiet: bool = False) -> None:
    """Route library logging to stderr; only the CLI configures handlers."""
    level = logging.DEBUG if debug else logging.WARNING if quiet else logging.INFO
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s", force=True)


def integer_at_least(minimum: int) -> Callable[[str], int]:
    """An argparse ``type``: an integer >= ``minimum``; argparse's one-line error names the option
    (``argument --workers: got -1, expected an integer >= 0``)."""

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"got {text!r}, expected an integer >= {minimum}") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"got {value}, expected an integer >= {minimum}")
        return value

    parse.__name__ = f"integer >= {minimum}"
    return parse


def parse_size(text: str, what: str = "--size") -> tuple[int, int]:
    """Parse ``WxH`` into (width, height) of positive integers."""
    parts = text.lower().split("x")
    try:
        width, height = (int(p) for p in parts)
    except ValueError:
        raise ValueError(f"{what} {text!r}: expected WIDTHxHEIGHT, e.g. 512x512") from None
    if width <= 0 or height <= 0:
        raise ValueError(f"{what} {text!r}: width and height must be positive")
    return width, height
