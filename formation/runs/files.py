"""Reading what a run directory holds, defensively: a run folder is user-editable input.

Only regular files are opened (a FIFO would block the open, a device read without end), each
within a size limit checked before reading (:func:`max_run_file_bytes`); JSON must parse and
have the top-level type the writer gives it. Every refusal is a :class:`RunFileError` naming
the file: one line and exit 2 on the command line.
"""

from __future__ import annotations

import json
import os
import stat
from pathlib import Path

from formation.errors import RunFileError

MAX_RUN_FILE_BYTES = 2**31
"""Default size limit of one file of a run directory (2 GiB: a trace is at most 1 GiB)."""

_TYPE_WORDS = {dict: "an object", list: "a list"}


def max_run_file_bytes() -> int:
    """:data:`MAX_RUN_FILE_BYTES`, or ``FORMATION_MAX_RUN_FILE_BYTES`` when set."""
    given = os.environ.get("FORMATION_MAX_RUN_FILE_BYTES", "").strip()
    if not given:
        return MAX_RUN_FILE_BYTES
    try:
        limit = int(given)
    except ValueError:
        limit = 0
    if limit <= 0:
        raise RunFileError(f"FORMATION_MAX_RUN_FILE_BYTES: expected a positive number of bytes, "
                           f"got {given!r}")
    return limit


def regular(path: Path) -> bool:
    """Whether ``path`` is (or links to) a regular file; never opens it."""
    try:
        return stat.S_ISREG(os.stat(path).st_mode)
    except OSError:
        return False


def read_bytes(path: str | Path) -> bytes:
    """The bytes of a regular file within the size limit.

    Raises
    ------
    RunFileError
        ``path`` is missing, not a regular file, larger than the limit, or unreadable.
    """
    path = Path(path)
    try:
        info = os.stat(path)
    except OSError as exc:
        raise RunFileError(f"{path}: cannot read it ({exc.strerror or exc})") from None
    if not stat.S_ISREG(info.st_mode):
        raise RunFileError(f"{path}: not a regular file; a run directory holds only files "
                           f"formation wrote")
    limit = max_run_file_bytes()
    if info.st_size > limit:
        raise RunFileError(f"{path}: larger than the limit of {limit} bytes; set "
                           f"FORMATION_MAX_RUN_FILE_BYTES to read it anyway")
    try:
        with open(path, "rb") as stream:
            data = stream.read(limit + 1)
    except OSError as exc:
        raise RunFileError(f"{path}: cannot read it ({exc.strerror or exc})") from None
    if len(data) > limit:
        raise RunFileError(f"{path}: larger than the limit of {limit} bytes")
    return data


def read_text(path: str | Path) -> str:
    """A regular file's UTF-8 text within the size limit (:func:`read_bytes`)."""
    try:
        return read_bytes(path).decode("utf-8")
    except UnicodeDecodeError as exc:
        raise RunFileError(f"{path}: not UTF-8 text (byte offset {exc.start})") from None


def read_json(path: str | Path, expected: type | tuple[type, ...] = dict):
    """A JSON file's value, whose top level is of type ``expected`` (dict or list).

    Raises
    ------
    RunFileError
        Not readable (:func:`read_bytes`), not JSON, or another type at the top.
    """
    text = read_text(path)
    try:
        value = json.loads(text)
    except ValueError as exc:
        raise RunFileError(f"{path}: not valid JSON ({exc})") from None
    kinds = expected if isinstance(expected, tuple) else (expected,)
    if not isinstance(value, kinds):
        words = " or ".join(_TYPE_WORDS.get(k, k.__name__) for k in kinds)
        raise RunFileError(f"{path}: expected {words} at the top, as formation writes it, got "
                           f"{type(value).__name__ if value is not None else 'null'}")
    return value


def entries(value, path: str | Path, expected: type = dict) -> list:
    """``value``, a list whose every element is of type ``expected``, else a RunFileError."""
    if not isinstance(value, list) or not all(isinstance(v, expected) for v in value):
        raise RunFileError(f"{path}: expected a list of {_TYPE_WORDS.get(expected, expected.__name__)}s")
    return value
