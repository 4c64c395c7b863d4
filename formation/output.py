"""Atomic file output: a reader never sees a half-written file.

Every writer here writes to a temporary file in the destination's directory
and moves it into place with :func:`os.replace`, which is atomic on POSIX and
Windows when source and destination share a file system. Heavy libraries
(numpy, matplotlib) are imported only by the writers that need them.

A write lands only on a regular file (:func:`destination`): an existing device node, FIFO,
socket or directory at the path is refused with an :class:`OutputError`, never replaced (as
root, a rename onto ``/dev/null`` would replace the system's device), and a symlink is
followed to a regular file (written there, the link kept) or refused.
"""

from __future__ import annotations

import json
import math
import os
import stat
import tempfile
from collections.abc import Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import IO, Any, Iterator

from formation.errors import OutputError


_KINDS = ((stat.S_ISDIR, "a directory"), (stat.S_ISCHR, "a character device"),
          (stat.S_ISBLK, "a block device"), (stat.S_ISFIFO, "a FIFO"), (stat.S_ISSOCK, "a socket"))


def _kind(mode: int) -> str:
    return next((word for test, word in _KINDS if test(mode)), "not a regular file")


def destination(path: str | Path) -> Path:
    """The regular file a write to ``path`` replaces: ``path`` itself when it is absent or a
    regular file, a symlink's final target when that is a regular file.

    Raises
    ------
    OutputError
        ``path`` is (or links to) a directory, device, FIFO or socket, or a dangling link.
    """
    path = Path(path)
    try:
        mode = os.lstat(path).st_mode
    except FileNotFoundError:
        return path
    if stat.S_ISREG(mode):
        return path
    if not stat.S_ISLNK(mode):
        raise OutputError(f"{path}: is {_kind(mode)}, not a regular file; refusing to replace it "
                          f"(write to a new path)")
    target = path.resolve()
    try:
        mode = os.stat(target).st_mode
    except OSError:
        raise OutputError(f"{path}: a symlink to {target}, which does not exist; refusing to "
                          f"write through it") from None
    if not stat.S_ISREG(mode):
        raise OutputError(f"{path}: a symlink to {target}, which is {_kind(mode)}; refusing to "
                          f"write through it")
    return target


@contextmanager
def atomic_file(path: str | Path, mode: str = "w") -> Iterator[IO]:
    """Open a temporary file that replaces ``path`` when the block ends without error.

    Parameters
    ----------
    path : str or Path
        Destination; its directory must exist.
    mode : {"w", "wb"}
        Text (UTF-8, ``\\n`` line endings) or binary.

    Yields
    ------
    file object
        The temporary file; on an exception it is deleted and ``path`` is untouched.

    Raises
    ------
    OutputError
        ``path`` is not a regular file (nor a link to one), before anything is written.
    """
    path = destination(path)
    handle, temporary = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        text = {"encoding": "utf-8", "newline": "\n"} if "b" not in mode else {}
        with os.fdopen(handle, mode, **text) as stream:
            yield stream
            stream.flush()
            os.fsync(stream.fileno())
        os.chmod(temporary, 0o666 & ~_umask())
        os.replace(temporary, path)
    except BaseException:
        if os.path.exists(temporary):
            os.unlink(temporary)
        raise


def _umask() -> int:
    current = os.umask(0)
    os.umask(current)
    return current


def write_text(path: str | Path, text: str) -> Path:
    """Write ``text`` to ``path`` atomically; return the path."""
    with atomic_file(path) as stream:
        stream.write(text)
    return Path(path)


def json_ready(value: Any) -> Any:
    """``value`` with every non-finite float (``nan``, ``inf``) replaced by ``None``.

    JSON has no ``NaN`` or ``Infinity``; ``None`` (``null``) is what
    :meth:`SimulationResult.row <formation.api.SimulationResult.row>` uses for
    "no value".
    """
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, Mapping):  # a dict, or a scenario's read-only FrozenDict
        return {key: json_ready(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_ready(item) for item in value]
    return value


def to_json(value: Any) -> str:
    """Strict JSON text of ``value`` (non-finite floats as ``null``), indented."""
    return json.dumps(json_ready(value), indent=2, allow_nan=False)


def write_json(path: str | Path, value: Any) -> Path:
    """Write ``value`` as strict JSON (see :func:`to_json`) atomically; return the path."""
    return write_text(path, to_json(value) + "\n")


def write_npz(path: str | Path, **arrays) -> Path:
    """Write arrays to an uncompressed ``.npz`` archive atomically; return the path.

    Parameters
    ----------
    path : str or Path
        Written exactly as given (numpy adds no ``.npz`` suffix to an open file).
    **arrays : array_like
        Stored under their keyword names.
    """
    import numpy as np

    with atomic_file(path, "wb") as stream:
        np.savez(stream, **arrays)
    return Path(path)


def save_figure(fig, path: str | Path, dpi: int = 150) -> Path:
    """Save a matplotlib figure atomically, then close it; return the path.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
    path : str or Path
        The suffix (``.png``, ``.pdf``, ``.svg``) chooses the format.
    dpi : int
        Resolution of raster formats.
    """
    path = Path(path)
    with atomic_file(path, "wb") as stream:
        fig.savefig(stream, format=path.suffix.lstrip(".") or "png", dpi=dpi, bbox_inches="tight")
    _close(fig)
    return path


def _close(fig) -> None:
    """Release a figure: through pyplot if pyplot manages it, else nothing holds it."""
    if getattr(fig.canvas, "manager", None) is not None:
        import matplotlib.pyplot as plt

        plt.close(fig)


def format_number(value, unit: str = "") -> str:
    """``value`` to 6 significant digits with its unit; ``-`` for none."""
    if value is None:
        return "-"
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return str(value)
    text = f"{value:.6g}"
    return f"{text} {unit}".rstrip() if unit and unit != "-" else text
