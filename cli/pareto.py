"""``formation pareto``: the trade-off between settling time and clearance (NSGA-II / NSGA-III)."""

from __future__ import annotations

import re
from pathlib import Path

import click

from formation.cli.common import echo_json, load, set_option
from formation.cli.optimize import DEFAULT_SCENARIO, Progress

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
@click.option("--seed", type=int, default=0, show_default=True)
@click.option("--pop-size", type=click.IntRange(min=4), default=100, show_default=True)
@click.option("--constraint", "constraints", multiple=True, metavar="METRIC>=VALUE",
              help="A floor or ceiling on a metric (e.g. obstacle_clearance>=3). Repeatable.")
@click.option("--mark", "marks", multiple=True, type=click.Path(exists=True, dir_okay=False),
              metavar="FILE", help="A scenario (best.yaml) whose design to mark on the plot. Repeatable.")
@set_option
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), default=None, metavar="DIR",
              help="Write front.csv, one scenario per front point, front.png, hypervolume.csv.")
@click.option("--json", "as_json", is_flag=True, help="Print the front and hypervolume as JSON.")
def pareto(scenario, objectives, budget, seed, pop_size, constraints, marks, overrides, out, as_json):
    """Find the non-dominated designs of SCENARIO for two or more metrics.

    Failures (collision, obstacle hit, never settled) and --constraint floors
    are constraints the algorithm handles. The front is the non-dominated set
    of every feasible point evaluated; its knee point is named.
    """
    from formation.pareto import resolve_objectives, run_pareto

    loaded = load(scenario, overrides)
    names = objectives.split(",") if objectives else list(loaded.objective.objectives)
    metrics = resolve_objectives(loaded, [n.strip() for n in names])
    floors = parse_constraints(constraints, loaded)
    progress = Progress(budget, "pareto ")
    front, _, _ = run_pareto(loaded, metrics, budget, seed, pop_size, floors, listeners=[progress])
    progress.close()
    report = summarise(front, loaded)
    if out is not None:
        write_study(out, loaded, front, report, marks)
    if as_json:
        echo_json(report)
    else:
        print_front(report)


def summarise(front, scenario) -> dict:
    points = [{"design": [float(x) for x in d],
               "objectives": {name: float(v) for name, v in zip(front.objectives, row)}}
              for d, row in zip(front.design, front.values)]
    return {"scenario": scenario.name, "objectives": front.objectives, "senses": front.senses,
            "evaluations": front.evaluations, "front": points,
            "knee": front.knee if len(points) else None,
            "hypervolume": front.hypervolume[-1] if front.hypervolume else 0.0,
            "hypervolume_history": front.hypervolume,
            "reference_point": [float(v) for v in front.reference_point]}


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


def write_study(out: Path, scenario, front, report: dict, marks) -> None:
    """front.csv, front-NNN.yaml per point, hypervolume.csv, front.png, pareto.json (atomic)."""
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
    write_text(out / "hypervolume.csv", "generation,hypervolume\n" + "".join(
        f"{g + 1},{hv!r}\n" for g, hv in enumerate(front.hypervolume)))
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
