"""A Pareto study over several seeds: how far its ends and hypervolume depend on the seed.

Each seed is one :func:`~formation.studies.pareto.front.run_pareto` study (recorded in its
own run directory when one is given). Their hypervolumes are taken against
one reference point shared by every seed, just worse than every feasible
point any seed evaluated unless the caller gives one, so they can be
compared; the union front is the non-dominated set of all the seeds' fronts.
"""

from __future__ import annotations

from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from formation.studies.pareto.dominance import as_minimised, default_reference_point, hypervolume, knee_point, non_dominated
from formation.studies.pareto.front import Front, StudyRecord, _front
from formation.studies.pareto.front import pareto_spec, run_pareto


@dataclass
class SeedSpread:
    """Fronts of the same study run with different seeds.

    Attributes
    ----------
    seeds : list of int
    fronts : list of Front
        One per seed, hypervolume against ``reference_point``.
    union : Front
        The non-dominated set of every seed's front.
    reference_point : ndarray, shape (k,)
        The shared reference point, each objective in its own sense.
    """

    seeds: list
    fronts: list
    union: Front
    reference_point: np.ndarray

    def summary(self) -> dict:
        """Per seed and over the seeds (median, min, max): each end of the front and the hypervolume."""
        per_seed = [{"seed": seed, "front_points": len(front.values), "ends": front_ends(front),
                     "hypervolume": _last(front.hypervolume)}
                    for seed, front in zip(self.seeds, self.fronts)]
        names = self.union.objectives
        spread = {"hypervolume": _spread([row["hypervolume"] for row in per_seed]),
                  "ends": {name: _spread([row["ends"][name] for row in per_seed]) for name in names}}
        return {"objectives": names, "senses": self.union.senses, "seeds": list(self.seeds),
                "reference_point": [float(v) for v in self.reference_point],
                "per_seed": per_seed, "spread": spread,
                "union": {"front_points": len(self.union.values), "ends": front_ends(self.union),
                          "hypervolume": _last(self.union.hypervolume)}}


def front_ends(front: Front) -> dict:
    """The best value of each objective on ``front``, in its own sense (``None`` for an empty front)."""
    if len(front.values) == 0:
        return {name: None for name in front.objectives}
    best = front.minimised().min(axis=0) * np.array([1.0 if s == "min" else -1.0 for s in front.senses])
    return {name: float(v) for name, v in zip(front.objectives, best)}


def _spread(values) -> dict:
    known = np.array([v for v in values if v is not None], dtype=np.float64)
    if len(known) == 0:
        return {"median": None, "min": None, "max": None}
    return {"median": float(np.median(known)), "min": float(known.min()), "max": float(known.max())}


def _last(history) -> float:
    return float(history[-1]) if history else 0.0


def study_identity(scenario, objectives, budget, seed, pop_size, spec, options: dict) -> dict:
    """What defines one seed's study, as plain data (its run directory's identity)."""
    from formation.runs.directory import with_inputs

    return with_inputs({"scenario": scenario.source, "objectives": list(objectives), "budget": budget,
                        "seed": seed, "pop_size": pop_size, "objective": spec.identity(), **options},
                       scenario)


@contextmanager
def run_directory(out: Path | None, identity: dict, tree):
    """The ``pareto`` run directory ``out``, opened and locked (``None`` when ``out`` is)."""
    from formation.runs.directory import RunDirectory

    if out is None:
        yield None
        return
    with RunDirectory(out).open("pareto", identity, tree) as run:
        yield run


def run_pareto_seeds(scenario, objectives, budget: int, seeds, pop_size: int = 100, floors=(),
                     listeners=(), *, out: Path | None = None, reference_point=None,
                     **options) -> tuple[SeedSpread, list[StudyRecord]]:
    """Run the same study once per seed; compare their fronts on one reference point.

    Parameters
    ----------
    scenario, objectives, budget, pop_size, floors, listeners
        As :func:`formation.studies.pareto.front.run_pareto`.
    seeds : sequence of int
    out : Path, optional
        Each seed's evaluations go to ``out / f"seed-{seed}"`` (a run directory,
        resumed if it holds the same study).
    reference_point : array_like, shape (k,), optional
        Each objective in its own sense (default: just worse than every
        feasible point of every seed).
    **options
        ``spec``, ``executor``, ``initial``, ``extremes``, ``log_objectives``,
        ``prefilter``, ``refinement`` of :func:`formation.studies.pareto.front.run_pareto`.

    Returns
    -------
    SeedSpread, list of StudyRecord
    """
    records, evaluations = [], []
    spec = pareto_spec(scenario, options.get("spec"), floors)
    for seed in seeds:
        identity = study_identity(scenario, objectives, budget, seed, pop_size, spec, plain_options(options))
        with run_directory(None if out is None else Path(out) / f"seed-{seed}", identity,
                           scenario.tree) as run:
            _, problem, record = run_pareto(scenario, objectives, budget, seed, pop_size, floors, listeners,
                                            record_to=run, **options)
        records.append(record)
        evaluations.append(problem.evaluations)
    return spread_of(records, evaluations, list(seeds), reference_point), records


def spread_of(records, evaluations, seeds, reference_point=None) -> SeedSpread:
    """Fronts of ``records`` against one shared reference point, and their union."""
    senses = records[0].senses
    if reference_point is None:
        union = np.concatenate([r.feasible_minimised() for r in records])
        reference = as_minimised(default_reference_point(union), senses)  # back to each objective's own sense
    else:
        reference = np.asarray(reference_point, dtype=np.float64)
    fronts = [_front(r, n, reference) for r, n in zip(records, evaluations)]
    return SeedSpread(list(seeds), fronts, union_front(fronts, reference), reference)


def union_front(fronts, reference) -> Front:
    """The non-dominated set of several fronts, sorted by the first objective."""

    first = fronts[0]
    design = np.concatenate([f.design for f in fronts])
    values = np.concatenate([f.values for f in fronts])
    minimised = as_minimised(values, first.senses)
    rows = non_dominated(minimised)
    rows = rows[np.argsort(minimised[rows, 0], kind="stable")]
    reference_min = as_minimised(np.asarray(reference, dtype=np.float64), first.senses)
    knee = knee_point(minimised[rows]) if len(rows) else -1
    return Front(list(first.objectives), list(first.senses), design[rows], values[rows],
                 np.asarray(rows), knee, [hypervolume(minimised[rows], reference_min)], reference_min,
                 sum(f.evaluations for f in fronts), [sum(f.evaluations for f in fronts)])


def plain_options(options: dict) -> dict:
    """The identity part of run_pareto's options (no executor: results do not depend on it)."""
    plain = {}
    if options.get("initial") is not None:
        plain["initial"] = np.asarray(options["initial"], dtype=np.float64).tolist()
    if options.get("extremes") is not None:
        plain["extremes"] = options["extremes"].as_dict()
    if options.get("log_objectives"):
        plain["log_objectives"] = list(options["log_objectives"])
    if options.get("refinement") is not None and options["refinement"].share > 0:
        plain["refinement"] = options["refinement"].as_dict()
    if options.get("prefilter", "none") != "none":  # absent otherwise: earlier runs stay resumable
        plain["prefilter"] = options["prefilter"]
    return plain


__all__ = ["SeedSpread", "front_ends", "plain_options", "run_directory", "run_pareto_seeds", "spread_of",
           "study_identity", "union_front"]
