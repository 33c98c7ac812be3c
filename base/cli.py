"""Command-line plumbing both tools share: exit codes, the usage error, error messages, ``FIRST:LAST``.

``datagen`` and ``monorec`` run every subcommand through :func:`run_guarded`,
so the two tools answer the same failure the same way:

* exit 2: bad input (a config, dataset, shard or checkpoint problem, a bad
  argument); the message names the file, key or frame;
* exit 1: an OS error (a full disk, a quota, a read-only folder); the message
  names the path and the errno (:func:`describe_os_error`), and nothing
  partial is left under a final name;
* exit 130: interrupted (Ctrl-C).

An argument that is not valid UTF-8 (a path or name of other bytes) is
refused before the command parses it (:func:`refuse_non_utf8`, exit 2).
"""

from __future__ import annotations

import argparse
import errno
import os
import sys
from typing import Any, Callable, Optional, Sequence

from base.config import ConfigError

EXIT_OK = 0
EXIT_FAILED = 1  # an OS error, or some of the command's work failed: the message says which
EXIT_BAD_INPUT = 2  # bad config, dataset, shards, checkpoint or arguments
EXIT_INTERRUPTED = 130


class CommandError(Exception):
    """A usage problem found after parsing (exit code 2)."""


def describe_os_error(exc: OSError) -> str:
    """``PATH: STRERROR (errno N, ENAME)``: the path and errno of a failed read or write.

    Args:
        exc: the error; one without a file name or errno leaves those parts out.
    """
    where = f"{exc.filename}: " if exc.filename else ""
    if exc.errno is None:
        return f"{where}{exc.strerror or exc}"
    name = errno.errorcode.get(exc.errno, "?")
    return f"{where}{exc.strerror or exc} (errno {exc.errno}, {name})"


def not_utf8(text: str) -> bool:
    """Whether ``text`` holds bytes that are not UTF-8 (Python keeps them as surrogate escapes, PEP 383)."""
    try:
        text.encode("utf-8")
    except UnicodeEncodeError:
        return True
    return False


def refuse_non_utf8(argv: Sequence[str]) -> Optional[int]:
    """Refuse a command line with an argument that is not valid UTF-8, before anything runs.

    Paths and names end up in messages, JSON, YAML and HDF5 attributes, all
    UTF-8: a path of other bytes would fail half-way with a
    UnicodeEncodeError. The ``error:`` line names the argument (with its bytes
    escaped) and the option before it.

    Returns:
        :data:`EXIT_BAD_INPUT` after printing the error, or None when every argument is UTF-8.
    """
    for i, text in enumerate(argv):
        if not_utf8(text):
            option = argv[i - 1] if i > 0 and argv[i - 1].startswith("-") else f"argument {i + 1}"
            shown = repr(os.fsencode(text))[1:]
            print(f"error: {option} {shown}: not valid UTF-8; paths and names must be UTF-8 text", file=sys.stderr)
            return EXIT_BAD_INPUT
    return None


def run_guarded(func: Callable[[Any], Any], args: argparse.Namespace, bad_input: tuple[type, ...] = ()) -> int:
    """Run a subcommand, turning expected errors into an ``error:`` line and an exit code.

    Args:
        func: the subcommand; its return value is the exit code (None = 0).
        args: its parsed arguments.
        bad_input: the tool's own bad-input exceptions, beside
            :class:`~base.config.ConfigError` and :class:`CommandError`.

    Returns:
        ``func``'s exit code, :data:`EXIT_BAD_INPUT`, :data:`EXIT_FAILED` for an
        OSError (the message names path and errno) or :data:`EXIT_INTERRUPTED`.
    """
    try:
        return int(func(args) or 0)
    except (ConfigError, CommandError, *bad_input) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except OSError as exc:  # disk full, quota, read-only folder: nothing partial is left under a final name
        print(f"error: {describe_os_error(exc)}", file=sys.stderr)
        return EXIT_FAILED
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


def parse_frames(text: str) -> tuple[int, int]:
    """``"168:170"`` -> (168, 170): both ends included (an ``argparse`` type)."""
    first, sep, last = text.partition(":")
    try:
        a, b = int(first), int(last)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected FIRST:LAST frame ids such as 168:170, got {text!r}") from None
    if not sep or a < 0 or b < a:
        raise argparse.ArgumentTypeError(f"expected FIRST:LAST with 0 <= FIRST <= LAST, got {text!r}")
    return a, b
