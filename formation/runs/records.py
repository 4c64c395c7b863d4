"""``evaluations.csv``: every evaluation of a study, appended a batch at a time, crash-safe.

Rows are appended and fsynced after every batch. A write cut off by a crash
or a full disk leaves a torn last row (no line end): :func:`load_cache` cuts
it off before anything is appended and says so. Any other damage (a row of
the wrong width, bytes that are not UTF-8, a value that is not a number) is
an error that says what to do, never a silent re-run.
"""

from __future__ import annotations

import csv
import io
import os
from pathlib import Path

import numpy as np

from formation.optimiser import Evaluation
from formation.studies.problem import Problem
from formation.runs.directory import StudyError, note


def columns(problem: Problem, metric_names: list[str]) -> list[str]:
    """The header of ``evaluations.csv`` for ``problem``."""
    return (["evaluation", *problem.names, "objective", "feasible", "failure", "settled",
             *metric_names, *[f"g: {name}" for name in problem.constraint_names], "wall_time"])


def _damaged(path: Path, what: str) -> StudyError:
    return StudyError(f"{path}: {what}; the record is damaged: move the file away to start the run "
                      f"again, or use another --out")


class Recorder:
    """Appends every evaluation of a problem to ``evaluations.csv``.

    Parameters
    ----------
    path : Path
    problem : Problem
    metric_names : list of str
    known : set of tuple
        Designs already in the file (replayed on resume): not written again.
    """

    def __init__(self, path: Path, problem: Problem, metric_names: list[str], known: set):
        self.path = path
        self.metric_names = metric_names
        self.known = known
        self.header = columns(problem, metric_names)
        if not path.exists() or path.stat().st_size == 0:
            self._append([self.header])

    def __call__(self, problem: Problem, evaluation: Evaluation, first: int) -> None:
        rows = []
        for i in range(len(evaluation)):
            key = tuple(evaluation.design[i])
            if key in self.known:
                continue
            self.known.add(key)
            rows.append([first + i, *map(repr, evaluation.design[i].tolist()),
                         repr(float(evaluation.objective[i])), int(evaluation.feasible[i]),
                         evaluation.failure[i] or "", int(evaluation.settled[i]),
                         *[repr(float(evaluation.metrics[m][i])) for m in self.metric_names],
                         *map(repr, evaluation.constraints[i].tolist()),
                         repr(float(evaluation.wall_time[i]))])
        if rows:
            self._append(rows)

    def _append(self, rows) -> None:
        buffer = io.StringIO()
        csv.writer(buffer).writerows(rows)
        try:
            with open(self.path, "a", newline="", encoding="utf-8") as stream:
                stream.write(buffer.getvalue())
                stream.flush()
                os.fsync(stream.fileno())
        except OSError as exc:
            raise StudyError(f"{self.path}: cannot append the records ({exc.strerror or exc}); "
                             f"fix that and run the same command again to resume") from None


def load_cache(path: Path, problem: Problem, metric_names: list[str]) -> dict:
    """Recorded evaluations of a previous run, ``tuple(x) -> Evaluation`` (one row each).

    A torn last row is cut off the file (and reported); the rest must be intact.

    Raises
    ------
    StudyError
        The file is not a regular file, not UTF-8, of other columns, or damaged.
    """
    if not path.exists():
        return {}
    if not path.is_file():
        raise StudyError(f"{path}: not a regular file; move it away or use another --out")
    text = _read_repaired(path)
    expected = columns(problem, metric_names)
    reader = csv.reader(io.StringIO(text, newline=""))
    header = next(reader, None)
    if header is None:
        return {}
    if header != expected:
        raise StudyError(f"{path}: its columns do not match this study; use another --out")
    cache = {}
    for line in reader:
        if len(line) != len(expected):
            raise _damaged(path, f"line {reader.line_num} has {len(line)} fields, expected {len(expected)}")
        try:
            cache[tuple(float(v) for v in line[1:1 + problem.n_var])] = _row(line, problem, metric_names)
        except ValueError:
            raise _damaged(path, f"line {reader.line_num} holds a value that is not a number") from None
    return cache


def _read_repaired(path: Path) -> str:
    """The file's text after cutting off a torn last row (bytes after the last line end)."""
    data = path.read_bytes()
    end = data.rfind(b"\n") + 1
    if end < len(data):
        with open(path, "r+b") as stream:
            stream.truncate(end)
            os.fsync(stream.fileno())
        note(f"{path}: cut off a torn last row ({len(data) - end} bytes) left by an interrupted write")
        data = data[:end]
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise _damaged(path, f"byte {exc.start} is not UTF-8 text") from None


def _row(line, problem, metric_names) -> Evaluation:
    n, m, k = problem.n_var, len(metric_names), len(problem.constraint_names)
    design = np.array([[float(v) for v in line[1:1 + n]]])
    rest = line[1 + n:]
    metrics = {name: np.array([float(v)]) for name, v in zip(metric_names, rest[4:4 + m])}
    constraints = np.array([[float(v) for v in rest[4 + m:4 + m + k]]]).reshape(1, k)
    return Evaluation(design, np.array([float(rest[0])]), constraints, np.array([rest[1] == "1"]),
                      [rest[2] or None], np.array([rest[3] == "1"]), metrics,
                      np.array([float(rest[-1])]))
