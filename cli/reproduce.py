"""``formation reproduce``: the paper's study in one command, our numbers beside the published."""

from __future__ import annotations

from pathlib import Path

import click

from formation.cli.common import echo_json, load, prefilter_option, set_option
from formation.cli.validation import SEED

PUBLISHED_OPTIMA = {"interior-point": "fmincon (Table 1)", "ga": "ga (Table 2)"}
"""Which of the scenario's references each of our methods is set against."""


@click.command()
@click.argument("scenario", required=False, default="paper", metavar="[SCENARIO]")
@click.option("--ip-budget", type=click.IntRange(min=1), default=300, show_default=True,
              help="Evaluations for our interior point (the paper's fmincon used 149).")
@click.option("--ga-budget", type=click.IntRange(min=1), default=10_000, show_default=True,
              help="Evaluations for our GA.")
@click.option("--seed", type=SEED, default=0, show_default=True, help="Seed of every random draw.")
@prefilter_option
@set_option
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), default=None, metavar="DIR",
              help="Write both runs (DIR/interior-point, DIR/ga), DIR/reproduce.json and the "
                   "figures (convergence.png, error.png, paths.png).")
@click.option("--json", "as_json", is_flag=True, help="Print the comparison as JSON.")
def reproduce(scenario, ip_budget, ga_budget, seed, prefilter, overrides, out, as_json):
    """Simulate the paper's three design vectors, run our interior point from the
    paper's initial point and our GA, and print our numbers beside the published
    ones (141.9 / 34.0 / 34.7 s).

    \b
    Examples:
      formation reproduce --out runs/reproduce
      formation reproduce paper --ga-budget 2000 --prefilter stability --json
    """
    from formation.api import simulate
    from formation.cli.progress import Progress
    from formation.errors import ScenarioError
    from formation.studies.optimisation_run import run_study

    from formation.studies.smooth import with_interpolated_metric

    loaded = with_interpolated_metric(load(scenario, overrides))  # one step loop for every run
    if not loaded.references:
        raise ScenarioError("the scenario has no 'references' (published design vectors) to "
                            "reproduce", source=loaded.source)
    result = simulate(loaded, [r["design"] for r in loaded.references])
    rows = [_reference_row(ref, result.row(i)) for i, ref in enumerate(loaded.references)]
    runs = []
    for method, budget in (("interior-point", ip_budget), ("ga", ga_budget)):
        with Progress(budget, method) as progress:
            found, problem = run_study(loaded, method, {}, budget, seed,
                                 out / method if out is not None else None, listeners=[progress],
                                 prefilter=prefilter)
        check = simulate(loaded, found.best_design).row(0)
        published = next((r for r in loaded.references if r["label"] == PUBLISHED_OPTIMA[method]), None)
        runs.append({"method": method, "budget": budget, "seed": seed, "prefilter": prefilter,
                     "evaluations": found.evaluations, "wall_time": found.wall_time,
                     "best_objective": found.best_objective, "best_design": found.best_design.tolist(),
                     "minimised": problem.spec.metric,
                     "resimulated": check["settling_time"], "min_agent_distance": check["min_agent_distance"],
                     "against": published["label"] if published else None,
                     "published": published["published"].get("settling_time") if published else None})
    report = {"scenario": loaded.name, "references": rows, "optimisations": runs}
    if out is not None:
        from formation.output import write_json

        write_json(out / "reproduce.json", report)
        from formation.figures.run_figures import write_reproduce_figures

        write_reproduce_figures(out, loaded, report)
    if as_json:
        echo_json(report)
    else:
        print_report(report)


def _reference_row(ref: dict, row: dict) -> dict:
    return {"label": ref["label"], "design": ref["design"],
            "published_settling_time": ref["published"].get("settling_time"),
            "settling_time": row["settling_time"],
            "published_min_agent_distance": ref["published"].get("min_agent_distance"),
            "min_agent_distance": row["min_agent_distance"], "feasible": row["feasible"]}


def _cell(value, digits) -> str:
    return "-" if value is None else f"{value:.{digits}f}"


def print_report(report: dict) -> None:
    table = [("design vector", "settling published [s]", "ours [s]", "closest pair published [m]", "ours [m]")]
    for r in report["references"]:
        table.append((r["label"], _cell(r["published_settling_time"], 1), _cell(r["settling_time"], 1),
                      _cell(r["published_min_agent_distance"], 4), _cell(r["min_agent_distance"], 4)))
    _print(table)
    click.echo("")
    table = [("our method", "budget", "evaluations", "wall time [s]", "best [s]", "re-simulated [s]",
              "published optimum [s]")]
    for r in report["optimisations"]:
        table.append((r["method"], str(r["budget"]), str(r["evaluations"]), f"{r['wall_time']:.1f}",
                      _cell(r["best_objective"], 1), _cell(r["resimulated"], 1),
                      f"{_cell(r['published'], 1)} ({r['against']})"))
    _print(table)
    for r in report["optimisations"]:
        if r["minimised"] != "settling_time":
            click.echo(f"{r['method']} minimised {r['minimised']} (objective.smooth: auto, "
                       f"docs/paper.md); re-simulated is the paper's settling time")


def _print(rows) -> None:
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    for r in rows:
        click.echo("  ".join(cell.ljust(w) for cell, w in zip(r, widths)).rstrip())
