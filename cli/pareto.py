"""``formation pareto``: the trade-off between settling time and clearance (NSGA-II / NSGA-III)."""

from __future__ import annotations

import re
from pathlib import Path

import click

from formation.cli.common import (NumberList, echo_json, executor_options, load, objective_spec,
                                  open_executor, robust_options, set_option)
from formation.cli.optimize import DEFAULT_SCENARIO, option_option, parse_options, prefilter_option
from formation.cli.progress import Progress
from formation.cli.validation import PYMOO_SEED, declared

CONSTRAINT = re.compile(r"^\s*([A-Za-z_][\w]*)\s*(>=|<=)\s*([-+0-9.eE]+)\s*$")


def parse_constraints(items, scenario):
    """``metric>=value`` / ``metric<=value`` strings to objective bounds."""
    from formation.objective import Bound
    from formation.pareto import ParetoError, resolve_metric

    bounds = []
    for item in items:
        match = CONSTRAINT.match(item)
        if not match:
            raise ParetoError(f"--constraint: expected METRIC>=VALUE or METRIC<=VALUE, got {item!r}")
        name, op, value = match.groups()
        metric = resolve_metric(scenario, name, "--constraint")
        bounds.append(Bound(metric, float(value), None) if op == ">=" else Bound(metric, None, float(value)))
    return bounds


@click.command()
@click.argument("scenario", required=False, default=DEFAULT_SCENARIO, metavar="[SCENARIO]")
@click.option("--objectives", default=None,
              help="Comma-separated metrics (default: the scenario's objective.objectives), "
                   "e.g. settling_time,obstacle_clearance.")
@click.option("--budget", type=click.IntRange(min=2), default=10_000, show_default=True)
@click.option("--seed", type=PYMOO_SEED, default=0, show_default=True)
@click.option("--seeds", type=click.IntRange(min=1, max=1000), default=1, show_default=True,
              help="Run seeds SEED .. SEED+K-1; report the spread of the front's ends and "
                   "hypervolume (one shared reference point) and the union front.")
@click.option("--pop-size", type=click.IntRange(min=4), default=100, show_default=True,
              callback=declared("ga", "pop_size"))
@click.option("--constraint", "constraints", multiple=True, metavar="METRIC>=VALUE",
              help="A floor or ceiling on a metric (e.g. obstacle_clearance>=3). Repeatable.")
@click.option("--init-from", "init_from", multiple=True, type=click.Path(exists=True, file_okay=False),
              metavar="RUN_DIR", help="Start from the front (formation pareto) or best design "
                                      "(formation optimize) of an earlier run. Repeatable.")
@click.option("--extremes", "extreme_method", default="cmaes", show_default=True, metavar="METHOD",
              help="Optimiser plug-in that searches each objective's extreme first (none: no search).")
@click.option("--extreme-share", type=NumberList(), default=None, metavar="s1,s2,...",
              help="Part of the budget for each objective's extreme search (one number: split "
                   "equally; default 0.25 for the first objective, 0.05 for each other).")
@option_option
@prefilter_option
@click.option("--log", "log_objectives", default=None, metavar="METRICS",
              help="Comma-separated objectives NSGA sees as their logarithm, so that the crowding "
                   "distance spreads points over ratios, not differences (default: settling_time "
                   "if it is an objective; none: no logarithm).")
@click.option("--reference-point", type=NumberList(), default=None, metavar="v1,v2,...",
              help="Hypervolume reference point, one value per objective in its own unit "
                   "(default: just worse than every feasible point evaluated).")
@click.option("--mark", "marks", multiple=True, type=click.Path(exists=True, dir_okay=False),
              metavar="FILE", help="A scenario (best.yaml) whose design to mark on the plot. Repeatable.")
@robust_options
@executor_options
@set_option
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), default=None, metavar="DIR",
              help="Write front.csv, one scenario per front point, front.png, hypervolume.csv, "
                   "evaluations.csv (with --seeds: DIR/seed-S/ per seed, summary.json and the union "
                   "front in DIR).")
@click.option("--json", "as_json", is_flag=True, help="Print the front and hypervolume as JSON.")
def pareto(scenario, objectives, budget, seed, seeds, pop_size, constraints, init_from, extreme_method,
           extreme_share, options, prefilter, log_objectives, reference_point, marks, robust, draws,
           draw_seed, max_failure_rate, workers, scheduler, overrides, out, as_json):
    """Find the non-dominated designs of SCENARIO for two or more metrics.

    Failures (collision, obstacle hit, never settled) and --constraint floors
    are constraints the algorithm handles. The study evaluates the
    scenario's reference designs (and --init-from designs) first, then
    searches each objective's extreme with --extremes, then runs NSGA-II
    (NSGA-III for three or more objectives) from the best designs so far.
    The front is the non-dominated set of every feasible point evaluated;
    its knee point is named. With --robust every objective is a statistic
    over the scenario's uncertainty draws.

    \b
    Examples:
      formation pareto --objectives settling_time,obstacle_clearance --budget 10000 \\
        --constraint "final_leader_distance<=30" --seeds 5 --out runs/pareto
    """
    from formation.pareto import resolve_objectives
    from formation.pareto_extremes import ExtremeSearch, default_shares, designs_from_runs

    loaded = load(scenario, overrides)
    names = objectives.split(",") if objectives else list(loaded.objective.objectives)
    metrics = resolve_objectives(loaded, [n.strip() for n in names])
    floors = parse_constraints(constraints, loaded)
    logged = parse_logged(log_objectives, loaded, metrics)
    check_reference(reference_point, metrics)
    check_seeds(seed, seeds)
    if extreme_method != "none":
        from formation.registry import registry

        registry().get("optimisers", extreme_method)
    extremes = ExtremeSearch(extreme_method, default_shares(len(metrics)) if extreme_share is None
                             else tuple(extreme_share), parse_options(options))
    extremes.shares(len(metrics))
    study = {"spec": objective_spec(loaded, robust, draws, draw_seed, max_failure_rate),
             "initial": designs_from_runs(init_from, loaded), "extremes": extremes,
             "log_objectives": logged}
    if prefilter != "none":  # absent otherwise: earlier run directories stay resumable
        study["prefilter"] = prefilter
    progress = Progress(budget, "pareto")  # per seed: it restarts with each seed
    with open_executor(workers, scheduler) as executor, progress:
        if seeds == 1:
            report = run_one(loaded, metrics, budget, seed, pop_size, floors, progress, out, marks,
                             reference_point, executor=executor, **study)
        else:
            report = run_many(loaded, metrics, budget, range(seed, seed + seeds), pop_size, floors,
                              progress, out, marks, reference_point, executor=executor, **study)
    if as_json:
        echo_json(report)
    elif seeds == 1:
        print_front(report)
    else:
        print_spread(report)


def run_one(scenario, metrics, budget, seed, pop_size, floors, progress, out, marks, reference_point,
            **study) -> dict:
    """One seed's study, recorded in ``out``; its report."""
    from formation.pareto import pareto_spec, run_pareto
    from formation.pareto_seeds import plain_options, run_directory, study_identity

    spec = pareto_spec(scenario, study["spec"], floors)
    identity = study_identity(scenario, metrics, budget, seed, pop_size, spec, plain_options(study))
    with run_directory(out, identity, scenario.tree) as run:
        front, _, _ = run_pareto(scenario, metrics, budget, seed, pop_size, floors, listeners=[progress],
                                 reference_point=reference_point, record_to=run, **study)
        report = summarise(front, scenario)
        if out is not None:
            write_study(out, scenario, front, report, marks)
    return report


def run_many(scenario, metrics, budget, seeds, pop_size, floors, progress, out, marks, reference_point,
             **study) -> dict:
    """The study once per seed (``out/seed-S``); the spread over seeds and the union front."""
    from formation.pareto import pareto_spec
    from formation.pareto_seeds import plain_options, run_directory, run_pareto_seeds, study_identity

    spec = pareto_spec(scenario, study["spec"], floors)
    identity = study_identity(scenario, metrics, budget, list(seeds), pop_size, spec, plain_options(study))
    with run_directory(out, identity, scenario.tree):
        spread, _ = run_pareto_seeds(scenario, metrics, budget, list(seeds), pop_size, floors, [progress],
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
    from formation.pareto import ParetoError, default_logged, resolve_metric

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
    from formation.pareto import ParetoError

    if seed + seeds - 1 > PYMOO_SEED.max:
        raise ParetoError(f"--seeds: expected SEED + K - 1 <= {PYMOO_SEED.max} (pymoo's seed range), "
                          f"got {seed} + {seeds} - 1")


def check_reference(reference_point, metrics) -> None:
    from formation.pareto import ParetoError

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


def print_front(report: dict) -> None:
    names = report["objectives"]
    click.echo(f"{len(report['front'])} non-dominated feasible designs of {report['evaluations']} "
               f"evaluated; hypervolume {report['hypervolume']:.6g}")
    header = ["#", *names, "design"]
    rows = [header]
    for i, point in enumerate(report["front"]):
        mark = " knee" if i == report["knee"] else ""
        rows.append([f"{i}{mark}", *[f"{point['objectives'][n]:.6g}" for n in names],
                     ",".join(f"{x:.6g}" for x in point["design"])])
    widths = [max(len(r[i]) for r in rows) for i in range(len(header))]
    for r in rows:
        click.echo("  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip())


def print_spread(report: dict) -> None:
    """Each seed's front ends and hypervolume, their median and range, and the union front."""
    names, senses = report["objectives"], report["senses"]
    ends = [f"{sense} {name}" for name, sense in zip(names, senses)]
    rows = [["seed", "front points", *ends, "hypervolume"]]
    for row in report["per_seed"]:
        rows.append([str(row["seed"]), str(row["front_points"]), *[_number(row["ends"][n]) for n in names],
                     _number(row["hypervolume"])])
    spread = report["spread"]
    rows.append(["median", "", *[_number(spread["ends"][n]["median"]) for n in names],
                 _number(spread["hypervolume"]["median"])])
    rows.append(["range", "", *[_range(spread["ends"][n]) for n in names], _range(spread["hypervolume"])])
    union = report["union"]
    rows.append(["union", str(union["front_points"]), *[_number(union["ends"][n]) for n in names],
                 _number(union["hypervolume"])])
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    for r in rows:
        click.echo("  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip())
    click.echo("hypervolume reference point: " + ", ".join(
        f"{n} {v:.6g}" for n, v in zip(names, report["reference_point"])))


def _number(value) -> str:
    return "-" if value is None else f"{value:.6g}"


def _range(spread: dict) -> str:
    return f"{_number(spread['min'])}-{_number(spread['max'])}"


def write_study(out: Path, scenario, front, report: dict, marks, history: bool = True) -> None:
    """front.csv, front-NNN.yaml per point, hypervolume.csv (``history``), front.png, pareto.json (atomic)."""
    import yaml

    from formation.output import save_figure, write_json, write_text
    from formation.plotting import plot_front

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
    from formation.scenario import load_scenario

    labelled = [(ref["label"], ref["design"]) for ref in scenario.references]
    for path in marks:
        label = Path(path).parent.name or Path(path).stem
        labelled.append((label, load_scenario(path).design.initial.tolist()))
    if not labelled:
        return []
    result = simulate(scenario, [design for _, design in labelled])
    return [(label, result.row(i)) for i, (label, _) in enumerate(labelled)]
