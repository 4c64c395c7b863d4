"""Study records: one run directory per optimisation, written as it goes, resumable.

A run directory holds

``run.json``
    What was run: scenario source, method and its options, budget, seed.
``scenario.yaml``
    The scenario as resolved (overrides applied).
``evaluations.csv``
    One row per evaluation, appended after every batch (design vector,
    objective, feasible, failure reason, settled, every metric, constraint
    values, wall time). Floats are written with ``repr`` so they read back
    exactly.
``best.yaml``
    The scenario with the best design written in, ready for
    ``formation simulate``.
``result.json``
    The summary, written last.

Every file but the CSV is replaced atomically; the CSV only grows, a batch at
a time. Re-running the same command on the same directory replays the
recorded evaluations without simulating them (optimisers are deterministic
for a seed), so an interrupted run resumes where it stopped.
"""

from __future__ import annotations

import csv
import json
import os
from pathlib import Path

import numpy as np
import yaml

from .errors import FormationError
from .optimiser import OptimisationResult, optimise
from .output import write_json, write_text
from .problem import Evaluation, Problem
from .registry import registry


class StudyError(FormationError):
    """A run directory holds a different run, or its records cannot be read."""


def columns(problem: Problem, metric_names: list[str]) -> list[str]:
    return (["evaluation", *problem.names, "objective", "feasible", "failure", "settled",
             *metric_names, *[f"g: {name}" for name in problem.constraint_names], "wall_time"])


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
        if not path.exists():
            with open(path, "w", newline="", encoding="utf-8") as stream:
                csv.writer(stream).writerow(self.header)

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
            with open(self.path, "a", newline="", encoding="utf-8") as stream:
                csv.writer(stream).writerows(rows)
                stream.flush()
                os.fsync(stream.fileno())


def load_cache(path: Path, problem: Problem, metric_names: list[str]) -> dict:
    """Recorded evaluations of a previous run, ``tuple(x) -> Evaluation`` (one row each)."""
    if not path.exists():
        return {}
    expected = columns(problem, metric_names)
    cache = {}
    with open(path, newline="", encoding="utf-8") as stream:
        reader = csv.reader(stream)
        header = next(reader, None)
        if header != expected:
            raise StudyError(f"{path}: its columns do not match this study; use another --out")
        for line in reader:
            if len(line) != len(expected):
                break  # a row cut short by an interruption: evaluate it again
            cache[tuple(float(v) for v in line[1:1 + problem.n_var])] = _row(line, problem, metric_names)
    return cache


def _row(line, problem, metric_names) -> Evaluation:
    n, m, k = problem.n_var, len(metric_names), len(problem.constraint_names)
    design = np.array([[float(v) for v in line[1:1 + n]]])
    rest = line[1 + n:]
    metrics = {name: np.array([float(v)]) for name, v in zip(metric_names, rest[4:4 + m])}
    constraints = np.array([[float(v) for v in rest[4 + m:4 + m + k]]]).reshape(1, k)
    return Evaluation(design, np.array([float(rest[0])]), constraints, np.array([rest[1] == "1"]),
                      [rest[2] or None], np.array([rest[3] == "1"]), metrics,
                      np.array([float(rest[-1])]))


PREFILTERS = ("none", "stability")


def make_prefilter(name: str, scenario):
    """The prefilter called ``name`` for ``scenario`` (``None`` for ``"none"``)."""
    if name == "none":
        return None
    if name == "stability":
        from .analysis.prefilter import StabilityPrefilter

        return StabilityPrefilter(scenario)
    raise StudyError(f"--prefilter: expected one of {', '.join(PREFILTERS)}, got {name!r}")


def run_study(scenario, method: str, options: dict, budget: int, seed: int,
              out: Path | None = None, listeners=(), prefilter: str = "none",
              ) -> tuple[OptimisationResult, Problem]:
    """Optimise ``scenario`` with the optimiser plug-in ``method``.

    Parameters
    ----------
    scenario : Scenario
    method : str
        A registered optimiser name.
    options : dict
        The optimiser's parameters.
    budget, seed : int
    out : Path, optional
        Run directory (created; resumed if it holds the same run).
    listeners : sequence of callable
        Extra problem listeners (progress display).
    prefilter : {"none", "stability"}
        Reject designs whose linearisation is unstable before simulating them.

    Returns
    -------
    OptimisationResult, Problem
    """
    optimiser = registry().get("optimisers", method)(**options)
    problem = Problem(scenario, budget=budget, listeners=list(listeners),
                      prefilter=make_prefilter(prefilter, scenario))
    metric_names = [m.result_name for m in scenario.model.all_metrics]
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        identity = {"scenario": scenario.source, "method": method, "options": optimiser.get_params(),
                    "budget": budget, "seed": seed, "prefilter": prefilter}
        _check_identity(out / "run.json", identity)
        write_json(out / "run.json", identity)
        write_text(out / "scenario.yaml", yaml.safe_dump(scenario.tree, sort_keys=False))
        problem.cache = load_cache(out / "evaluations.csv", problem, metric_names)
        problem.listeners.insert(0, Recorder(out / "evaluations.csv", problem, metric_names,
                                             set(problem.cache)))
    result = optimise(problem, optimiser, seed)
    if out is not None and result.best_design is not None:
        write_text(out / "best.yaml", "# best design of this run; formation simulate reproduces it\n"
                   + yaml.safe_dump(scenario.with_design(result.best_design), sort_keys=False))
    return result, problem


def _check_identity(path: Path, identity: dict) -> None:
    if not path.exists():
        return
    try:
        previous = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise StudyError(f"{path}: unreadable ({exc}); use another --out") from None
    if previous != json.loads(json.dumps(identity)):
        what = ", ".join(f"{k} {previous.get(k)!r}" for k in identity if previous.get(k) != identity[k])
        raise StudyError(f"{path.parent}: holds a different run ({what}); use another --out")
