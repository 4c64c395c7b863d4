"""Progress on long work, drawn on stderr when it is a terminal and silent otherwise.

:class:`Progress` is a click ``progressbar`` over evaluations (or frames):
done / total, percent, rate, time left and the best objective so far. It is
also a problem listener, ``listener(problem, evaluation, first_index)``, so a
study drives it by itself. :func:`stage` prints a start and a finish line for
work that runs as one batch (``formation evaluate``).

Pipes, files and tests see nothing: the bar and the lines are drawn only when
stderr is a terminal (or ``enabled=True`` is given, as the tests do).
"""

from __future__ import annotations

import contextlib
import sys
import time

import click


def stderr_is_terminal() -> bool:
    """Whether stderr is a terminal (progress is drawn only then)."""
    stream = sys.stderr
    return bool(stream is not None and hasattr(stream, "isatty") and stream.isatty())


class Progress:
    """A click progress bar over ``total`` steps; a study's listener.

    Parameters
    ----------
    total : int
        Steps expected (the evaluation budget, the number of frames).
    label : str
        Shown before the bar, e.g. ``"ga seed 0"``.
    enabled : bool, optional
        Draw the bar (default: only when stderr is a terminal).
    file : text stream, optional
        Where to draw (default: stderr).

    Notes
    -----
    A study whose evaluation count starts again from zero (``formation
    pareto --seeds K`` runs one study per seed) closes the bar and opens a
    new one.
    """

    def __init__(self, total: int, label: str = "", enabled: bool | None = None, file=None):
        self.total = max(int(total), 1)
        self.label = label.strip()
        self.enabled = stderr_is_terminal() if enabled is None else bool(enabled)
        self.file = file
        self._bar = None
        self._started = time.perf_counter()   # the study starts now, before its first batch ends
        self._best = None

    def __call__(self, problem, evaluation, first) -> None:
        """The listener protocol: after every batch of ``problem``."""
        best = getattr(getattr(problem, "best", None), "objective", None)
        self.advance_to(problem.evaluations, best)

    def advance_to(self, done: int, best: float | None = None) -> None:
        """Move the bar to ``done`` steps (``best``: the best objective so far, shown after it)."""
        if not self.enabled:
            return
        if self._bar is not None and done < self._bar.pos:
            self.close()
        if self._bar is None:
            self._open()
        self._best = best
        self._bar.update(min(int(done), self.total) - self._bar.pos)

    def step(self, count: int = 1) -> None:
        """Advance the bar by ``count`` steps (a frame rendered, a batch done)."""
        if self.enabled:
            self.advance_to((self._bar.pos if self._bar is not None else 0) + count, self._best)

    def close(self) -> None:
        """Finish the bar (a new line on the terminal); nothing when nothing was drawn."""
        if self._bar is not None:
            self._bar.render_finish()
            self._bar = None
        self._started = time.perf_counter()   # a next bar (the next seed's study) starts now

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _open(self) -> None:
        self._bar = click.progressbar(length=self.total, label=self.label, file=self.file or sys.stderr,
                                      show_pos=True, show_percent=True, show_eta=True,
                                      item_show_func=self._details, width=24)
        self._bar._is_atty = True  # enabled: draw even into a stream that is not a terminal
        self._bar.start = time.time() - (time.perf_counter() - self._started)  # click's ETA clock
        self._bar.render_progress()

    def _details(self, _item) -> str:
        """``12.3/s, best 34.7`` after the bar: the rate since the start, the best so far."""
        if self._bar is None:
            return ""
        elapsed = time.perf_counter() - self._started
        parts = [f"{self._bar.pos / elapsed:.1f}/s"] if elapsed > 0 and self._bar.pos else []
        if self._best is not None:
            parts.append(f"best {self._best:.6g}")
        return ", ".join(parts)


@contextlib.contextmanager
def stage(label: str, enabled: bool | None = None, file=None):
    """``label ...`` on entry and ``label: done in 1.2 s`` on exit, on stderr when it is a terminal.

    Parameters
    ----------
    label : str
        What runs, e.g. ``"evaluate: 2 designs x 256 draws"``.
    enabled : bool, optional
        Print the lines (default: only when stderr is a terminal).
    file : text stream, optional
        Where to print (default: stderr).
    """
    enabled = stderr_is_terminal() if enabled is None else enabled
    if enabled:
        click.echo(f"{label} ...", file=file, err=file is None)
    start = time.perf_counter()
    yield
    if enabled:
        click.echo(f"{label}: done in {time.perf_counter() - start:.1f} s", file=file, err=file is None)


def print_compile_notice(message: str) -> None:
    """Print a note of the fast path's kernel compilation on stderr (see :mod:`formation.notices`)."""
    click.echo(f"formation: {message}", err=True)
