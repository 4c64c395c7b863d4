"""The Python API of Pareto studies: ``formation.pareto``, one seed or several.

The command line (``formation pareto``) parses its options and calls
:func:`pareto`; everything a study does and writes happens here::

    import formation

    scenario = formation.load_scenario("paper")
    report = formation.pareto(scenario, ["settling_time", "obstacle_clearance"], budget=10_000,
                              constraints=["final_leader_distance<=30"], seeds=5, out="runs/pareto")
    report["spread"]["ends"]["settling_time"]["median"]      # what --json prints
"""

from __future__ import annotations

import re
from pathlib import Path

PYMOO_SEED_MAX = 2**32 - 1
"""pymoo seeds numpy's legacy generator, which takes seeds below 2^32."""

CONSTRAINT = re.compile(r"^\s*([A-Za-z_][\w]*)\s*(>=|<=)\s*([-+0-9.eE]+)\s*$")


def check_no_tie_break(spec) -> None:
    """A front compares designs by dominance, not by one objective: refuse a tie-break."""
    from formation.scenario.robust_spec import RobustError

    if spec.robust is not None and spec.robust.tie_break is not None:
        raise RobustError("--tie-break: only for optimize and compare (a front ranks designs "
                          "by dominance over its objectives' statistics); remove it, or pass "
                          "--tie-break none to override the scenario's objective.robust.tie_break")


def pareto(scenario, objectives=None, budget: int = 10_000, seed: int = 0, seeds: int = 1,
           pop_size: int = 100, constraints=(), initial_from=(), extremes: str = "cmaes",
           extreme_share=None, options: dict | None = None, prefilter: str = "none",
           log_objectives=None, reference_point=None, marks=(), robust=None, draws=None,
           draw_seed=None, max_failure_rate=None, executor=None, out=None, progress=None,
           refine_share=None, tie_break=None) -> dict:
    """The non-dominated front of ``objectives`` (what ``formation pareto --json`` prints).

    Parameters
    ----------
    scenario : Scenario
    objectives : sequence of str, optional
        Metric names (aliases allowed); default: the scenario's ``objective.objectives``.
    budget, seed, seeds, pop_size : int
        ``seeds > 1`` runs seeds ``seed .. seed + seeds - 1`` and reports their spread.
    constraints : sequence of str
        ``"metric>=value"`` / ``"metric<=value"``.
    initial_from : sequence of path
        Run directories whose front or best design start the study.
    extremes, extreme_share, options
        The optimiser that searches each objective's extreme first (``"none"``:
        no search), its share of the budget and its options.
    prefilter : {"none", "stability"}
    log_objectives : str, optional
        Comma-separated objectives NSGA sees as their logarithm (``"none"``: none).
    reference_point : sequence of float, optional
        Hypervolume reference, one value per objective in its own unit.
    marks : sequence of path
        best.yaml files whose designs to mark on the plot.
    robust, draws, draw_seed, max_failure_rate : optional
        Every objective a statistic over the uncertainty draws
        (:func:`~formation.studies.optimize.robust_objective`).
    tie_break : optional
        Refused (:func:`check_no_tie_break`): accepted only to say so.
    executor : Executor, optional
    out : str or Path, optional
        The study's directory (with ``seeds > 1``: ``out/seed-S`` per seed).
    progress : callable, optional
        A problem listener (``listener(problem, evaluation, first_index)``).
    refine_share : float, optional
        Part of the budget spent last on local steps from the front (0: none;
        default: :class:`~formation.studies.pareto.refine.Refinement`'s).

    Returns
    -------
    ParetoResult
        The study's document (a dict, as ``--json`` prints it) with attribute access, ``out``,
        ``to_dict()`` and ``to_frame()`` (one row per front point).
    """
    from formation.scenario.loading import require_scenario
    from formation.studies.pareto.front import resolve_objectives
    from formation.studies.pareto.extremes import ExtremeSearch, default_shares, designs_from_runs
    from formation.studies.pareto.refine import Refinement
    from formation.studies.optimize import robust_objective
    from formation.studies.results import ParetoResult

    scenario = require_scenario(scenario)
    names = list(objectives) if objectives else list(scenario.objective.objectives)
    metrics = resolve_objectives(scenario, [n.strip() for n in names])
    floors = parse_constraints(constraints, scenario)
    logged = parse_logged(log_objectives, scenario, metrics)
    check_reference(reference_point, metrics)
    check_seeds(seed, seeds)
    if extremes != "none":
        from formation.registry import registry

        registry().get("optimisers", extremes)
    search = ExtremeSearch(extremes, default_shares(len(metrics)) if extreme_share is None
                           else tuple(extreme_share), dict(options or {}))
    search.shares(len(metrics))
    refinement = Refinement() if refine_share is None else Refinement(share=float(refine_share))
    spec = robust_objective(scenario, robust, draws, draw_seed, max_failure_rate, tie_break)
    check_no_tie_break(spec)
    study = {"spec": spec,
             "initial": designs_from_runs(initial_from, scenario), "extremes": search,
             "log_objectives": logged, "refinement": refinement}
    if prefilter != "none":  # absent otherwise: earlier run directories stay resumable
        study["prefilter"] = prefilter
    out = None if out is None else Path(out)
    listeners = [progress] if progress is not None else []
    if seeds == 1:
        report = run_one(scenario, metrics, budget, seed, pop_size, floors, listeners, out, marks,
                         reference_point, executor=executor, **study)
    else:
        report = run_many(scenario, metrics, budget, range(seed, seed + seeds), pop_size, floors,
                          listeners, out, marks, reference_point, executor=executor, **study)
    return ParetoResult(report, out)


def parse_constraints(items, scenario):
    """``metric>=value`` / ``metric<=value`` strings to objective bounds."""
    from formation.scenario.objective import Bound
    from formation.studies.pareto.front import ParetoError, resolve_metric

    bounds = []
    for item in items:
        match = CONSTRAINT.match(item)
        if not match:
            raise ParetoError(f"--constraint: expected METRIC>=VALUE or METRIC<=VALUE, got {item!r}")
        name, op, value = match.groups()
        metric = resolve_metric(scenario, name, "--constraint")
        bounds.append(Bound(metric, float(value), None) if op == ">=" else Bound(metric, None, float(value)))
    return bounds


def run_one(scenario, metrics, budget, seed, pop_size, floors, listeners, out, marks, reference_point,
            **study) -> dict:
    """One seed's study, recorded in ``out``; its report."""
    from formation.studies.pareto.front import pareto_spec, run_pareto
    from formation.studies.pareto.seeds import plain_options, run_directory, study_identity

    spec = pareto_spec(scenario, study["spec"], floors)
    identity = study_identity(scenario, metrics, budget, seed, pop_size, spec, plain_options(study))
    with run_directory(out, identity, scenario.tree) as run:
        front, _, _ = run_pareto(scenario, metrics, budget, seed, pop_size, floors, listeners=listeners,
                                 reference_point=reference_point, record_to=run, **study)
        report = summarise(front, scenario)
        if out is not None:
            write_study(out, scenario, front, report, marks)
    return report


def run_many(scenario, metrics, budget, seeds, pop_size, floors, listeners, out, marks, reference_point,
             **study) -> dict:
    """The study once per seed (``out/seed-S``); the spread over seeds and the union front."""
    from formation.studies.pareto.front import pareto_spec
    from formation.studies.pareto.seeds import plain_options, run_directory, run_pareto_seeds, study_identity

    spec = pareto_spec(scenario, study["spec"], floors)
    identity = study_identity(scenario, metrics, budget, list(seeds), pop_size, spec, plain_options(study))
    with run_directory(out, identity, scenario.tree):
        spread, _ = run_pareto_seeds(scenario, metrics, budget, list(seeds), pop_size, floors, listeners,
                                     out=out, reference_point=reference_point, **study)
        report = {"scenario": scenario.name, **spread.summary(),
                  "union_front": summarise(spread.union, scenario)}
        if out is not None:
            from formation.output import write_json

            for seed, front in zip(spread.seeds, spread.fronts):
                write_study(out / f"seed-{seed}", scenario, front, summarise(front, scenario), marks)
            write_study(out, scenario, spread.union, report["union_front"], marks, history=False)
            write_json(out / "summary.json", report)
    return report


def parse_logged(text, scenario, metrics) -> list[str]:
    """``--log`` names (aliases allowed) as objectives to minimise."""
    from formation.studies.pareto.front import ParetoError, default_logged, resolve_metric

    if text is None:
        return default_logged(scenario, metrics)
    if text.strip() == "none":
        return []
    senses = {m.result_name: m.sense for m in scenario.model.all_metrics}
    logged = [resolve_metric(scenario, name.strip(), "--log") for name in text.split(",")]
    for name in logged:
        if name not in metrics or senses[name] != "min":
            raise ParetoError(f"--log: expected objectives to minimise among {', '.join(metrics)}, "
                              f"got {name!r}")
    return logged


def check_seeds(seed, seeds) -> None:
    from formation.studies.pareto.front import ParetoError

    if seed + seeds - 1 > PYMOO_SEED_MAX:
        raise ParetoError(f"--seeds: expected SEED + K - 1 <= {PYMOO_SEED_MAX} (pymoo's seed range), "
                          f"got {seed} + {seeds} - 1")


def check_reference(reference_point, metrics) -> None:
    from formation.studies.pareto.front import ParetoError

    if reference_point is not None and len(reference_point) != len(metrics):
        raise ParetoError(f"--reference-point: expected {len(metrics)} numbers (one per objective: "
                          f"{', '.join(metrics)}), got {len(reference_point)}")


def summarise(front, scenario) -> dict:
    points = [{"design": [float(x) for x in d],
               "objectives": {name: float(v) for name, v in zip(front.objectives, row)}}
              for d, row in zip(front.design, front.values)]
    return {"scenario": scenario.name, "objectives": front.objectives, "senses": front.senses,
            "evaluations": front.evaluations, "front": points,
            "knee": front.knee if len(points) else None,
            "hypervolume": front.hypervolume[-1] if front.hypervolume else 0.0,
            "hypervolume_history": front.hypervolume,
            "reference_point": [float(v) for v in front.reference_in_own_sense()]}


def write_study(out: Path, scenario, front, report: dict, marks, history: bool = True) -> None:
    """front.csv, front-NNN.yaml per point, hypervolume.csv (``history``), front.png, pareto.json (atomic)."""
    import yaml

    from formation.output import save_figure, write_json, write_text
    from formation.figures.plotting import plot_front

    out.mkdir(parents=True, exist_ok=True)
    names = scenario.design.names
    lines = [",".join(["point", *names, *front.objectives, "knee"])]
    for i, (d, row) in enumerate(zip(front.design, front.values)):
        lines.append(",".join([str(i), *map(repr, d.tolist()), *map(repr, row.tolist()),
                               "1" if i == front.knee else "0"]))
        write_text(out / f"front-{i:03d}.yaml", f"# front point {i}: "
                   + ", ".join(f"{n} = {v:.6g}" for n, v in zip(front.objectives, row)) + "\n"
                   + yaml.safe_dump(scenario.with_design(d), sort_keys=False))
    write_text(out / "front.csv", "\n".join(lines) + "\n")
    if history:
        write_text(out / "hypervolume.csv", "checkpoint,evaluations,hypervolume\n" + "".join(
            f"{g + 1},{n},{hv!r}\n" for g, (n, hv) in enumerate(zip(front.checkpoints, front.hypervolume))))
    write_json(out / "pareto.json", report)
    save_figure(plot_front(front, scenario, _marked(scenario, marks)), out / "front.png")


def _marked(scenario, marks) -> list[tuple[str, dict]]:
    """Points to mark, simulated: the scenario's references and each --mark file's design."""
    from formation.api import simulate
    from formation.scenario.loading import load_scenario

    labelled = [(ref["label"], ref["design"]) for ref in scenario.references]
    for path in marks:
        label = Path(path).parent.name or Path(path).stem
        labelled.append((label, load_scenario(path).design.initial.tolist()))
    if not labelled:
        return []
    result = simulate(scenario, [design for _, design in labelled])
    return [(label, result.row(i)) for i, (label, _) in enumerate(labelled)]
