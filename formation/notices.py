"""Where the library and a front end meet without the library knowing the front end: the
compile notice, and the description of the command that wrote a run directory.

The first run after installing or changing the package compiles numba's
kernels (about 40 s) before it simulates anything; later processes load
them from numba's disk cache in about a second. The library prints nothing
itself: a front end registers a callback with :func:`set_compile_notice`
and is told when compilation starts and when it ends. ``formation`` (the
command) registers one that prints on stderr when stderr is a terminal.

This module imports nothing heavy, so a front end can register its callback
before numba is imported.
"""

from __future__ import annotations

from typing import Callable

_notice: Callable[[str], None] | None = None


def set_compile_notice(callback: Callable[[str], None] | None) -> Callable[[str], None] | None:
    """Register ``callback(message)``, told when kernels start and finish compiling.

    Parameters
    ----------
    callback : callable or None
        Called with one line of text; ``None``: silent (the default).

    Returns
    -------
    callable or None
        The callback registered before.

    Examples
    --------
    >>> import sys, formation.notices
    >>> previous = formation.notices.set_compile_notice(lambda line: print(line, file=sys.stderr))
    """
    global _notice
    previous, _notice = _notice, callback
    return previous


def compile_notice(message: str) -> None:
    """Pass ``message`` to the registered callback, if any."""
    if _notice is not None:
        _notice(message)


_describer: Callable[[], dict] | None = None


def set_command_describer(describer: Callable[[], dict | None] | None):
    """Register ``describer() -> {"command": str, "params": dict}`` (or ``None`` outside a
    command): what ``command.json`` records of the command that wrote a run directory. The
    ``formation`` command registers one that reads its command line; without one the record
    is ``sys.argv`` and no parameters. Returns the describer registered before."""
    global _describer
    previous, _describer = _describer, describer
    return previous


def command_description() -> dict:
    """``{"command": str, "params": dict}`` of the running command (see
    :func:`set_command_describer`)."""
    import sys

    described = _describer() if _describer is not None else None
    return described if described is not None else {"command": " ".join(sys.argv), "params": {}}
