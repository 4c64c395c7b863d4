"""Run directories read back: :func:`open_run` and the :class:`RunRecord` it returns.

Any command's ``--out`` directory (``optimize``, ``compare``, ``pareto``,
``evaluate``, ``simulate``, ...) is read as plain data: ``run.json`` (the
run's identity, :mod:`formation.runs.directory`), the command's summary file, the
columns of ``evaluations.csv`` (written by :mod:`formation.runs.records`) and the
figures. Nothing here writes; :mod:`formation.studies` re-exports both names
(``formation.open_run``)::

    run = formation.open_run("runs/ga")
    run.evaluations["objective"], run.best_design, run.scenario, run.figures
"""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from formation.errors import RunError, RunFileError


@dataclass
class RunRecord:
    """A run directory read back.

    Attributes
    ----------
    path : Path
    kind : str or None
        The command that wrote it (``optimize``, ``compare``, ``pareto``, ...).
    identity : dict
        ``run.json``: what was run.
    result : dict
        ``result.json`` (or the command's summary file), empty if absent.
    evaluations : dict of str to ndarray
        ``evaluations.csv`` by column: numbers as float arrays, text
        (``failure``) as object arrays; empty if absent.
    figures : list of Path
        Every PNG in the directory.
    """

    path: Path
    kind: str | None
    identity: dict
    result: dict
    evaluations: dict = field(default_factory=dict)
    figures: list = field(default_factory=list)

    @property
    def scenario(self):
        """The resolved scenario of the run (``scenario.yaml``)."""
        from formation.scenario.loading import load_scenario

        return load_scenario(self._file("scenario.yaml"))

    @property
    def best(self):
        """The scenario with the best design written in (``best.yaml``)."""
        from formation.scenario.loading import load_scenario

        return load_scenario(self._file("best.yaml"))

    @property
    def best_design(self) -> np.ndarray:
        if "best_design" in self.result:
            return np.array(self.result["best_design"], dtype=np.float64)
        return self.best.design.initial

    def _file(self, name: str) -> Path:
        path = self.path / name
        if not path.is_file():
            raise RunError(f"{self.path}: no {name} in this run directory")
        return path


SUMMARY_FILES = ("result.json", "summary.json", "compare.json", "pareto.json", "analysis.json",
                 "reproduce.json", "simulate.json")


def open_run(path) -> RunRecord:
    """Read any run directory back (optimize, compare, pareto, evaluate, simulate)."""
    path = Path(path)
    if not path.is_dir():
        raise RunError(f"{path}: expected a run directory")
    identity = _json(path / "run.json")
    result = next((_json(path / name) for name in SUMMARY_FILES if (path / name).is_file()), {})
    if not identity and not result:
        raise RunError(f"{path}: not a run directory (no run.json and no "
                       f"{', '.join(SUMMARY_FILES)})")
    evaluations = _columns(path / "evaluations.csv") if (path / "evaluations.csv").is_file() else {}
    return RunRecord(path, identity.get("kind"), identity, result, evaluations,
                     sorted(path.glob("*.png")))


def _json(path: Path) -> dict:
    """A summary file's value ({} when absent); a FIFO, device or oversized file is refused."""
    from formation.runs.files import read_json

    if not path.exists() and not path.is_symlink():
        return {}
    try:
        return read_json(path, (dict, list))
    except RunFileError as exc:
        raise RunError(str(exc)) from None


def _columns(path: Path) -> dict:
    from formation.runs.files import read_text

    try:
        rows = list(csv.reader(io.StringIO(read_text(path), newline="")))
    except (RunFileError, csv.Error) as exc:
        raise RunError(f"{path}: unreadable ({exc})") from None
    if not rows:
        return {}
    header, body = rows[0], [r for r in rows[1:] if len(r) == len(rows[0])]
    out = {}
    for j, name in enumerate(header):
        values = [r[j] for r in body]
        try:
            out[name] = np.array([float(v) if v != "" else np.nan for v in values])
        except ValueError:
            out[name] = np.array([v or None for v in values], dtype=object)
    return out
