"""One optimisation study: :func:`optimize`, what ``formation optimize`` runs.

Beside it: :func:`formation.studies.compare.compare` (every method on one problem),
:func:`formation.studies.stability.analyze` (the stability analysis),
:func:`formation.runs.reader.open_run` (a run directory read back). All are
``formation.NAME``. The command line calls exactly these::

    import formation

    scenario = formation.load_scenario("paper")
    study = formation.optimize(scenario, method="ga", budget=10_000, seed=0, out="runs/ga")
    study.best_objective, study.best_design, study.summary        # summary: optimize --json
    robust = formation.optimize(scenario, method="cmaes", budget=4000, robust="worst", draws=64)
    table = formation.compare(scenario, methods=["ga", "de"], budget=2000, seeds=3)
    run = formation.open_run("runs/ga")                          # any run directory
    run.evaluations["objective"], run.best_design, run.scenario, run.figures
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np



@dataclass
class StudyReport:
    """One optimisation: the summary (what ``formation optimize --json`` prints) and its objects.

    Attributes
    ----------
    summary : dict
        Plain data, as in ``result.json``.
    result : OptimisationResult
    problem : Problem
        Its ``evaluations``, ``best``, ``history`` and, for a robust study, ``robust``.
    out : Path or None
    """

    summary: dict
    result: object
    problem: object
    out: Path | None = None

    @property
    def best_objective(self) -> float:
        return self.summary["best_objective"]

    @property
    def best_design(self) -> np.ndarray:
        return np.array(self.summary["best_design"])

    @property
    def feasible(self) -> bool:
        return self.summary["feasible"]


def robust_objective(scenario, statistic=None, draws=None, seed=None, max_failure_rate=None,
                     tie_break=None):
    """The scenario's objective section with robust settings applied.

    Parameters
    ----------
    statistic : str or Statistic, optional
        ``worst``, ``mean``, ``quantile:Q`` or ``cvar:A``; ``None`` keeps the
        scenario's ``objective.robust`` (or the nominal objective).
    draws, seed, max_failure_rate : optional
        Override the robust section's (or the uncertainty section's) values.
    tie_break : str or Statistic, optional
        A second statistic that orders designs of equal statistic (``"mean"``;
        ``"none"`` removes the section's).

    Raises
    ------
    RobustError
        A robust setting without a statistic, or a scenario without uncertainty.
    """
    from formation.scenario.robust_spec import RobustError, RobustSpec, Statistic, parse_statistic, parse_tie_break
    from formation.robust.evaluation import check_robust

    spec = scenario.objective
    if statistic is None and spec.robust is None:
        given = [name for name, value in (("--draws", draws), ("--draw-seed", seed),
                                          ("--max-failure-rate", max_failure_rate),
                                          ("--tie-break", tie_break))
                 if value is not None and not (name == "--tie-break" and value == "none")]
        if given:
            raise RobustError(f"{given[0]}: only with --robust STAT (or objective.robust in the "
                              f"scenario)")
        return spec
    check_robust(scenario, "--robust")
    changes = {k: v for k, v in (("draws", draws), ("seed", seed),
                                 ("max_failure_rate", max_failure_rate)) if v is not None}
    if statistic is not None:
        changes["statistic"] = statistic if isinstance(statistic, Statistic) else \
            parse_statistic(statistic)
    robust = dataclasses.replace(spec.robust or RobustSpec(), **changes)
    if tie_break is not None:
        tie = tie_break if isinstance(tie_break, Statistic) else \
            parse_tie_break(tie_break, robust.statistic)
        robust = dataclasses.replace(robust, tie_break=tie)
    if robust.tie_break is not None and robust.tie_break == robust.statistic:
        raise RobustError(f"--tie-break: {robust.tie_break.label} is the robust statistic "
                          f"itself (--robust {robust.statistic.label}, or the scenario's "
                          f"objective.robust); choose another statistic or --tie-break none")
    return dataclasses.replace(spec, robust=robust)


def optimize(scenario, method: str = "interior-point", budget: int = 300, seed: int = 0,
             options: dict | None = None, robust=None, draws=None, draw_seed=None,
             max_failure_rate=None, prefilter: str = "none", executor=None, out=None,
             listeners=(), validate=None, tie_break=None) -> StudyReport:
    """Tune the scenario's design vector with an optimiser plug-in.

    Parameters
    ----------
    scenario : Scenario
    method : str
        An optimiser plug-in (``formation plugins`` lists them).
    budget, seed : int
    options : dict, optional
        The optimiser's parameters (``{"pop_size": 50}``).
    robust, draws, draw_seed, max_failure_rate, tie_break : optional
        A statistic over the uncertainty draws (see :func:`robust_objective`).
    prefilter : {"none", "stability"}
    executor : Executor, optional
        Where batches run (:func:`formation.make_executor`); default: this process.
    out : str or Path, optional
        Run directory: evaluations.csv, best.yaml, result.json and figures;
        resumed when it holds the same run.
    listeners : sequence of callable
        Called after every batch as ``listener(problem, evaluation, first_index)``.
    validate : Validation or int, optional
        Robust studies only: rounds of optimisation, each checked on a
        validation pool of independent draws whose failed draws join the
        training draws of the next round; the best validated round is
        returned (:class:`~formation.robust.evaluation.Validation`; an int is the pool
        size). ``out`` then holds one run directory per round, ``round-0``,
        ``round-1``, ..., and the chosen round's best.yaml and result.json.

    Returns
    -------
    StudyReport
        For a validated study, of the round chosen; ``summary["validation"]``
        lists every round.
    """
    from formation.scenario.loading import require_scenario
    from formation.studies.optimisation_run import run_study

    scenario = require_scenario(scenario)
    spec = robust_objective(scenario, robust, draws, draw_seed, max_failure_rate, tie_break)
    out = None if out is None else Path(out)
    if validate is not None:
        return _validated(scenario, method, budget, seed, dict(options or {}), spec, validate,
                          prefilter, executor, out, list(listeners))
    result, problem = run_study(scenario, method, dict(options or {}), budget, seed, out,
                                listeners=list(listeners), prefilter=prefilter, spec=spec,
                                executor=executor)
    robust = robust_summary(problem)   # before the initial point adds its simulations
    given, scenario = scenario, problem.scenario   # the smooth objective's for a gradient method
    summary = summarise(scenario, method, seed, result, *initial_objective(scenario, problem))
    if problem.spec.metric != spec.metric:     # formation.studies.smooth: report the scenario's
        from formation.api import simulate

        reported = simulate(given, result.best_design)
        summary["reported"] = {spec.metric: float(reported.metrics[spec.metric][0]),
                               "minimised": problem.spec.metric}
    summary["prefilter"] = {"name": prefilter, "rejected": problem.rejected,
                            "simulated": problem.evaluations - problem.rejected}
    summary["robust"] = robust
    if out is not None:
        from formation.figures.run_figures import write_optimize_figures
        from formation.output import write_json

        write_json(out / "result.json", summary)
        write_optimize_figures(out, scenario, result, method)
    return StudyReport(summary, result, problem, out)


def _validated(scenario, method, budget, seed, options, spec, validate, prefilter, executor, out,
               listeners) -> StudyReport:
    """Optimise, validate out of sample, add the failed validation draws, repeat."""
    import shutil

    from formation.scenario.robust_spec import RobustError
    from formation.robust.evaluation import Validation
    from formation.robust.objective import RobustEvaluator
    from formation.scenario.loading import build
    from formation.studies.optimisation_run import run_study
    from formation.scenario.uncertainty import VALIDATION_STREAM

    validation = validate if isinstance(validate, Validation) else Validation(validate)
    if spec.robust is None:
        raise RobustError("--validate: only with --robust STAT (or objective.robust in the scenario)")
    seed_of = scenario.uncertainty.seed_of(spec.robust.seed)
    pool = scenario.uncertainty.sample(validation.draws, seed_of, stream=VALIDATION_STREAM)
    checker = RobustEvaluator(scenario, spec, executor, draw_values=pool)
    sense = checker.senses.get(spec.metric, "min")
    current, added, rounds, runs = scenario, [], [], []
    for r in range(validation.rounds):
        round_spec = dataclasses.replace(spec, robust=dataclasses.replace(
            spec.robust, extra_draws=tuple(pool[k] for k in added)))
        run_dir = None if out is None else out / f"round-{r}"
        result, problem = run_study(current, method, options, budget, seed, run_dir,
                                    listeners=listeners, prefilter=prefilter, spec=round_spec,
                                    executor=executor)
        check = checker.inspect(result.best_design)
        runs.append((result, problem))
        rounds.append({"round": r, "training_draws": problem.robust.count,
                       "best_objective": result.best_objective, "feasible": bool(result.feasible),
                       "evaluations": int(result.evaluations), "wall_time": result.wall_time,
                       "validation_failures": check.failures,
                       "validation_worst": check.worst(sense),
                       "best_design": [float(x) for x in result.best_design]})
        new = [k for k in check.hardest_failures(len(pool)) if k not in added][:validation.add]
        rounds[-1]["added_draws"] = new
        stalled = r > 0 and np.array_equal(result.best_design, runs[-2][0].best_design)
        if (stalled and not new) or (check.failures and not new):
            break  # the next round would repeat this one
        added += new
        current = build(scenario.with_design(result.best_design), scenario.source)
    chosen = _choose_round(rounds, sense)
    result, problem = runs[chosen]
    robust = robust_summary(problem)
    robust["simulations"] = sum(p.robust.simulated for _, p in runs)
    robust["skipped_by_racing"] = sum(p.robust.skipped for _, p in runs)
    total = robust["simulations"] + robust["skipped_by_racing"]
    robust["skipped_share"] = robust["skipped_by_racing"] / total if total else 0.0
    robust["validation_simulations"] = checker.simulated
    first = runs[0][1]
    summary = summarise(scenario, method, seed, result, *initial_objective(scenario, first))
    summary["evaluations_all_rounds"] = sum(int(r.evaluations) for r, _ in runs)
    summary["wall_time_all_rounds"] = sum(r.wall_time for r, _ in runs)
    summary["prefilter"] = {"name": prefilter, "rejected": problem.rejected,
                            "simulated": problem.evaluations - problem.rejected}
    summary["robust"] = robust
    passed = rounds[chosen]["validation_failures"] == 0 and rounds[chosen]["feasible"]
    summary["validation"] = {**validation.as_dict(), "seed": seed_of, "stream": VALIDATION_STREAM,
                             "passed": bool(passed), "chosen_round": chosen, "rounds": rounds}
    if out is not None:
        from formation.figures.run_figures import write_optimize_figures
        from formation.output import write_json

        shutil.copyfile(out / f"round-{chosen}" / "best.yaml", out / "best.yaml")
        write_json(out / "result.json", summary)
        write_optimize_figures(out, scenario, result, method)
    return StudyReport(summary, result, problem, out)


def _choose_round(rounds: list[dict], sense: str = "min") -> int:
    """The round to return: of those feasible with no failed validation draw, the best worst
    case over the validation pool (the same pool for every round); else the fewest failures."""
    sign = -1.0 if sense == "max" else 1.0

    def worst(row):
        return np.inf if row["validation_worst"] is None else sign * row["validation_worst"]

    return min(range(len(rounds)), key=lambda i: (not rounds[i]["feasible"],
                                                  rounds[i]["validation_failures"],
                                                  worst(rounds[i]), i))


def robust_summary(problem) -> dict | None:
    """The robust objective of a run and what racing saved (``None`` for a nominal run)."""
    evaluator = problem.robust
    if evaluator is None:
        return None
    total = evaluator.simulated + evaluator.skipped
    return {**problem.spec.robust.as_dict(), "draws": evaluator.count, "seed": evaluator.seed,
            "simulations": evaluator.simulated, "skipped_by_racing": evaluator.skipped,
            "skipped_share": evaluator.skipped / total if total else 0.0}


def initial_objective(scenario, problem) -> tuple[float | None, str | None]:
    """The scenario's initial point judged like every candidate: its objective metric
    (``None`` for no value) and its failure (``None`` when it has none)."""
    metric = problem.spec.metric
    if problem.robust is not None:  # over the draws
        initial = problem.robust.evaluate(scenario.design.initial[None])
        value = float(initial.metrics[metric][0])
        return (None if np.isnan(value) else value), initial.failure[0]
    from formation.api import simulate

    row = simulate(scenario, None).row(0)
    return row[metric], None if row["feasible"] else row["failure"]


def summarise(scenario, method: str, seed: int, result, initial: float | None,
              initial_failure: str | None) -> dict:
    """A run's summary as plain data (what ``--json`` prints and result.json holds)."""
    design = scenario.design
    best = result.best_design
    return {
        "scenario": scenario.name, "method": method, "seed": seed,
        "best_objective": result.best_objective, "best_design": [float(x) for x in best],
        "feasible": bool(result.feasible), "evaluations": int(result.evaluations),
        "wall_time": result.wall_time, "objective": scenario.objective.metric,
        "initial_design": design.initial.tolist(),
        "initial_objective": initial, "initial_failure": initial_failure,
        "returned": [None if r is None else [float(x) for x in r] for r in result.returned],
        "variables": [{"name": v.name, "sets": v.sets, "scale": v.scale, "unit": v.unit,
                       "initial": v.initial, "optimised": float(x),
                       "initial_effective": v.initial * v.scale,
                       "optimised_effective": float(x) * v.scale}
                      for v, x in zip(design.variables, best)],
    }
