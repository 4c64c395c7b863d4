"""Optimisation studies: one run directory per run, written as it goes, resumable.

A run directory (:mod:`formation.runs.directory`) holds

``run.json``
    The run's identity: command kind, package version, a digest of the
    resolved scenario, method and its options, budget, seed, prefilter,
    objective. Resuming with any of them changed is refused.
``scenario.yaml``
    The scenario as resolved (overrides applied).
``evaluations.csv``
    One row per evaluation, appended after every batch (:mod:`formation.runs.records`).
``best.yaml``
    The scenario with the best design written in, ready for
    ``formation simulate``.
``result.json``
    The summary, written last (by the command), or written here with
    ``"interrupted"`` set when SIGINT or SIGTERM stopped the run.
``.lock``
    While a command writes: its pid and host.

Every file but the CSV is replaced atomically; the CSV only grows, a batch at
a time. Re-running the same command on the same directory replays the
recorded evaluations without simulating them (optimisers are deterministic
for a seed), so an interrupted run resumes where it stopped.

SIGINT (Ctrl-C) and SIGTERM stop a study at the next batch boundary: the
batch is recorded, best.yaml and result.json are written and
:class:`StudyInterrupted` is raised (the CLI exits 130 / 143). A second
signal stops at once.
"""

from __future__ import annotations

import signal
import threading
import time
from contextlib import contextmanager
from pathlib import Path

import yaml

from formation.optimiser import OptimisationResult, optimise
from formation.output import write_json, write_text
from formation.studies.problem import Problem
from formation.errors import SIGNAL_NAMES, StudyInterrupted
from formation.runs.records import Recorder, columns, load_cache
from formation.registry import registry
from formation.runs.directory import RunDirectory, StudyError, with_inputs

__all__ = ["RunDirectory", "Recorder", "StudyError", "StudyInterrupted", "columns", "load_cache",
           "run_study", "stop_on_signals"]

class _Stop:
    """The signal received, checked by the problem after every batch."""

    def __init__(self):
        self.signum: int | None = None

    def __call__(self, problem, evaluation, first) -> None:
        if self.signum is not None:
            raise StudyInterrupted(self.signum)

    def handle(self, signum, frame) -> None:
        if self.signum is not None:  # the second signal: stop now
            raise StudyInterrupted(signum)
        self.signum = signum


@contextmanager
def stop_on_signals():
    """Catch SIGINT and SIGTERM while the block runs; yields a problem listener that stops at a batch.

    Outside the main thread (where signals cannot be caught) the listener never fires.
    """
    stop = _Stop()
    if threading.current_thread() is not threading.main_thread():
        yield stop
        return
    previous = {s: signal.signal(s, stop.handle) for s in SIGNAL_NAMES}
    try:
        yield stop
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)


PREFILTERS = ("none", "stability")


def make_prefilter(name: str, scenario):
    """The prefilter called ``name`` for ``scenario`` (``None`` for ``"none"``)."""
    if name == "none":
        return None
    if name == "stability":
        from formation.analysis.prefilter import StabilityPrefilter

        return StabilityPrefilter(scenario)
    raise StudyError(f"--prefilter: expected one of {', '.join(PREFILTERS)}, got {name!r}")


def run_study(scenario, method: str, options: dict, budget: int, seed: int,
              out: Path | None = None, listeners=(), prefilter: str = "none",
              spec=None, executor=None, kind: str = "optimize") -> tuple[OptimisationResult, Problem]:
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
        Run directory (created; resumed if it holds the same run, refused
        if it holds another one or another process writes it).
    listeners : sequence of callable
        Extra problem listeners (progress display).
    prefilter : {"none", "stability"}
        Reject designs whose linearisation is unstable before simulating them.
    spec : ObjectiveSpec, optional
        What to minimise (default: the scenario's objective section); a
        robust spec minimises a statistic over the scenario's draws.
    executor : Executor, optional
        Where batches run; results do not depend on it.
    kind : {"optimize", "compare"}
        The command whose run this is (part of the run's identity).

    Returns
    -------
    OptimisationResult, Problem

    Raises
    ------
    StudyError
        ``out`` holds another run, is in use, or its records are damaged.
    StudyInterrupted
        SIGINT or SIGTERM; the best so far is in its ``result`` (and in
        ``out``'s result.json and best.yaml).
    """
    import dataclasses

    from formation.studies.smooth import SMOOTH_METRIC, smooth_study

    optimiser_class = registry().get("optimisers", method)
    scenario, options, smoothed = smooth_study(scenario, optimiser_class, options,
                                               spec if spec is not None else scenario.objective)
    if smoothed and spec is not None:
        spec = dataclasses.replace(spec, metric=SMOOTH_METRIC)
    optimiser = optimiser_class(**options)
    problem = Problem(scenario, budget=budget, spec=spec, listeners=list(listeners),
                      prefilter=make_prefilter(prefilter, scenario), executor=executor)
    run = RunDirectory(out) if out is not None else None
    if run is not None:
        identity = {"scenario": scenario.source, "method": method, "options": optimiser.get_params(),
                    "budget": budget, "seed": seed, "prefilter": prefilter,
                    "objective": problem.spec.identity()}
        run.open(kind, with_inputs(identity, scenario), scenario.tree)
    try:
        if run is not None:
            metric_names = problem.metric_names
            problem.cache = load_cache(run.records, problem, metric_names)
            problem.listeners.insert(0, Recorder(run.records, problem, metric_names, set(problem.cache)))
        return _optimise(problem, optimiser, seed, scenario, method, out), problem
    finally:
        if run is not None:
            run.unlock()


def _optimise(problem, optimiser, seed, scenario, method, out) -> OptimisationResult:
    """Run the optimiser, stopping at a batch boundary on SIGINT / SIGTERM."""
    begin = time.perf_counter()
    with stop_on_signals() as stop:
        problem.listeners.append(stop)
        try:
            result = optimise(problem, optimiser, seed)
        except StudyInterrupted as interrupted:
            interrupted.result = _so_far(problem, time.perf_counter() - begin)
            interrupted.out = out
            if out is not None:
                _write_best(out, scenario, interrupted.result)
                write_json(out / "result.json", _interrupted_summary(scenario, method, seed, problem,
                                                                     interrupted))
            raise
        finally:
            problem.listeners.remove(stop)
    if out is not None:
        _write_best(out, scenario, result)
    return result


def _so_far(problem: Problem, wall_time: float) -> OptimisationResult:
    import numpy as np

    best = problem.best
    return OptimisationResult(best.design, best.objective, best.feasible, problem.evaluations, [],
                              np.array(problem.history), wall_time)


def _write_best(out: Path, scenario, result: OptimisationResult) -> None:
    if result.best_design is not None:
        write_text(out / "best.yaml", "# best design of this run; formation simulate reproduces it\n"
                   + yaml.safe_dump(scenario.with_design(result.best_design), sort_keys=False))


def _interrupted_summary(scenario, method, seed, problem, interrupted) -> dict:
    """result.json of a stopped run: the best so far, marked interrupted."""
    result = interrupted.result
    best = None if result.best_design is None else [float(x) for x in result.best_design]
    return {"interrupted": interrupted.name, "scenario": scenario.name, "method": method,
            "seed": seed, "budget": problem.budget, "evaluations": int(result.evaluations),
            "best_objective": None if best is None else result.best_objective,
            "best_design": best, "best_evaluation": int(problem.best.evaluation),
            "feasible": bool(result.feasible), "objective": problem.spec.metric,
            "wall_time": result.wall_time,
            "resume": "run the same command again: recorded evaluations are replayed",
            **({"reason": interrupted.reason} if getattr(interrupted, "reason", None) else {})}
