"""Every optimiser on one problem: :func:`compare`, what ``formation compare`` runs.

Each method runs on the same budget and seeds, each run a study of its own
(:func:`formation.studies.optimisation_run.run_study`) in ``OUT/METHOD/seed-K``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from formation.studies.optimize import robust_objective


def compare(scenario, methods, budget: int = 2000, seeds: int = 3, robust=None, draws=None,
            draw_seed=None, max_failure_rate=None, prefilter: str = "none", executor=None,
            out=None, progress=None, options: dict | None = None, tie_break=None):
    """Every method on the same budget and seeds 0 .. seeds-1 (``formation compare --json``).

    Parameters
    ----------
    methods : sequence of str
    robust, draws, draw_seed, max_failure_rate, tie_break : optional
        As for :func:`optimize`.
    progress : callable, optional
        ``progress(method, seed)`` returns a listener for that run (or ``None``).
    options : dict, optional
        Optimiser parameters per method, ``{"ga": {"pop_size": 50}}``; a method
        not named keeps its defaults.

    Returns
    -------
    CompareResult
        A dict ``{"scenario", "budget", "seeds", "methods": [row per method]}``; each
        row has best / median / worst, feasible count, evaluations, wall time,
        per-seed values and the best design. ``histories`` (not JSON) holds
        each method's best-so-far arrays per seed.
    """
    from formation.registry import registry
    from formation.runs.directory import claim, with_inputs
    from formation.scenario.loading import require_scenario
    from formation.studies.optimisation_run import run_study
    from formation.studies.results import CompareResult

    scenario = require_scenario(scenario)

    methods = list(methods)
    options = {name: dict(values) for name, values in (options or {}).items()}
    for name in methods:  # fail on a misspelt method or option before any run starts
        registry().get("optimisers", name)(**options.get(name, {}))
    spec = robust_objective(scenario, robust, draws, draw_seed, max_failure_rate, tie_break)
    out = None if out is None else Path(out)
    identity = {"scenario": scenario.source, "methods": methods, "budget": budget, "seeds": seeds,
                "prefilter": prefilter, "objective": spec.identity()}
    if any(options.values()):  # absent otherwise: earlier run directories stay resumable
        identity["options"] = options
    with claim(out, "compare", with_inputs(identity, scenario), scenario.tree):
        table, histories = _compare_runs(scenario, methods, budget, seeds, spec, prefilter,
                                         executor, out, progress, run_study, options)
    document = {"scenario": scenario.name, "budget": budget, "seeds": seeds, "methods": table,
                "objective": scenario.objective.metric,
                "robust": None if spec.robust is None else spec.robust.as_dict()}
    if out is not None:
        from formation.figures.run_figures import write_compare_figures
        from formation.output import write_json

        write_json(out / "compare.json", document)
        write_compare_figures(out, scenario, histories, table)
    return CompareResult({**document, "histories": histories}, out)


def _compare_runs(scenario, methods, budget, seeds, spec, prefilter, executor, out, progress,
                  run_study, options):
    table, histories = [], {}
    for name in methods:
        runs, rejected = [], []
        for seed in range(seeds):
            listener = progress(name, seed) if progress is not None else None
            run_dir = out / name / f"seed-{seed}" if out is not None else None
            result, problem = run_study(scenario, name, options.get(name, {}), budget, seed, run_dir,
                                        listeners=[listener] if listener else [],
                                        prefilter=prefilter, spec=spec, executor=executor,
                                        kind="compare")
            if listener is not None and hasattr(listener, "close"):
                listener.close()
            runs.append(_reported(scenario, spec, problem, result))
            rejected.append(problem.rejected)
        histories[name] = [r.history for r in runs]
        table.append({**_compare_row(name, runs), "rejected": int(np.mean(rejected))})
    return table, histories


def _reported(scenario, spec, problem, result):
    """``result`` with its best objective in the scenario's own metric: a gradient-based
    method minimised the interpolated settling time (formation.studies.smooth), so its best
    design is re-simulated for the table every method shares."""
    import dataclasses

    from formation.api import simulate

    metric = (spec if spec is not None else scenario.objective).metric
    if problem.spec.metric == metric:
        return result
    value = simulate(scenario, result.best_design).metrics[metric][0]
    return dataclasses.replace(result, best_objective=float(value))


def _compare_row(name: str, runs) -> dict:
    best = np.array([r.best_objective for r in runs])
    winner = min(runs, key=lambda r: r.best_objective)
    return {"method": name, "best": float(best.min()), "median": float(np.median(best)),
            "worst": float(best.max()), "feasible": int(sum(r.feasible for r in runs)),
            "evaluations": int(np.mean([r.evaluations for r in runs])),
            "wall_time": float(np.mean([r.wall_time for r in runs])),
            "per_seed": [float(b) for b in best],
            "best_design": [float(x) for x in winner.best_design]}
