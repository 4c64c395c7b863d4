"""``formation optimize``: tune a scenario's design vector with one optimiser plug-in."""

from __future__ import annotations

import sys
from pathlib import Path

import click

from formation.cli.common import echo_json, load, set_option

DEFAULT_SCENARIO = "paper"

method_option = click.option("--method", default="interior-point", show_default=True,
                             help="Optimiser plug-in (see 'formation plugins').")
budget_option = click.option("--budget", type=click.IntRange(min=1), default=300, show_default=True,
                             help="Largest number of evaluations (simulations).")
prefilter_option = click.option("--prefilter", type=click.Choice(["none", "stability"]), default="none",
                                show_default=True,
                                help="stability: reject designs whose linearisation is unstable "
                                     "before simulating them.")
option_option = click.option("--option", "options", multiple=True, metavar="KEY=VALUE",
                             help="Optimiser option, value parsed as YAML "
                                  "(e.g. --option pop_size=50). Repeatable.")


def parse_options(items) -> dict:
    """``KEY=VALUE`` strings to the optimiser's keyword arguments (values as YAML)."""
    from formation.errors import PluginError
    from formation.yamlio import load_value

    options = {}
    for item in items:
        key, eq, value = item.partition("=")
        if not eq or not key.strip():
            raise PluginError(f"--option: expected KEY=VALUE, got {item!r}")
        options[key.strip()] = load_value(value, f"--option {key.strip()}")
    return options


class Progress:
    """A one-line progress display on stderr when it is a terminal; silent otherwise."""

    def __init__(self, budget: int, label: str = ""):
        self.budget = budget
        self.label = label
        self.enabled = sys.stderr.isatty()

    def __call__(self, problem, evaluation, first) -> None:
        if not self.enabled:
            return
        done = problem.evaluations
        width = 30
        filled = int(width * min(done, self.budget) / self.budget)
        best = problem.best.objective
        click.echo(f"\r{self.label}[{'#' * filled}{'.' * (width - filled)}] {done}/{self.budget} "
                   f"best {best:.6g}", nl=False, err=True)

    def close(self) -> None:
        if self.enabled:
            click.echo("", err=True)


@click.command()
@click.argument("scenario", required=False, default=DEFAULT_SCENARIO, metavar="[SCENARIO]")
@method_option
@budget_option
@click.option("--seed", type=int, default=0, show_default=True, help="Seed of every random draw.")
@option_option
@prefilter_option
@set_option
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), default=None, metavar="DIR",
              help="Run directory: evaluations.csv, best.yaml, result.json (resumed if present).")
@click.option("--json", "as_json", is_flag=True, help="Print the summary as one JSON object.")
def optimize(scenario, method, budget, seed, options, prefilter, overrides, out, as_json):
    """Tune the design vector of SCENARIO (default: the bundled paper scenario).

    Every optimiser stops at the same evaluation budget; every evaluation is
    recorded in DIR/evaluations.csv and the best design written into
    DIR/best.yaml, ready for 'formation simulate'. Ends with a table like the
    paper's Tables 1 and 2.
    """
    from formation.api import simulate
    from formation.study import run_study

    loaded = load(scenario, overrides)
    progress = Progress(budget, f"{method} ")
    result, problem = run_study(loaded, method, parse_options(options), budget, seed, out,
                                listeners=[progress], prefilter=prefilter)
    progress.close()
    before = simulate(loaded, None).row(0)
    summary = summarise(loaded, method, seed, result, before)
    summary["prefilter"] = {"name": prefilter, "rejected": problem.rejected,
                            "simulated": problem.evaluations - problem.rejected}
    if out is not None:
        from formation.output import write_json

        write_json(out / "result.json", summary)
    if as_json:
        echo_json(summary)
    else:
        print_table(loaded, summary)


def summarise(scenario, method: str, seed: int, result, before: dict) -> dict:
    """The run's summary as plain data (what ``--json`` prints and result.json holds)."""
    design = scenario.design
    best = result.best_design
    return {
        "scenario": scenario.name, "method": method, "seed": seed,
        "best_objective": result.best_objective, "best_design": [float(x) for x in best],
        "feasible": bool(result.feasible), "evaluations": int(result.evaluations),
        "wall_time": result.wall_time, "objective": scenario.objective.metric,
        "initial_design": design.initial.tolist(), "initial_objective": before[scenario.objective.metric],
        "returned": [None if r is None else [float(x) for x in r] for r in result.returned],
        "variables": [{"name": v.name, "sets": v.sets, "scale": v.scale, "unit": v.unit,
                       "initial": v.initial, "optimised": float(x),
                       "initial_effective": v.initial * v.scale, "optimised_effective": float(x) * v.scale}
                      for v, x in zip(design.variables, best)],
    }


def print_table(scenario, summary: dict) -> None:
    """The paper's Tables 1 and 2: each variable initial and optimised, raw and effective."""
    rows = [("variable", "sets", "initial", "optimised", "initial (eff.)", "optimised (eff.)")]
    for v in summary["variables"]:
        rows.append((v["name"], v["sets"].split(".", 2)[-1], f"{v['initial']:.6g}",
                     f"{v['optimised']:.6g}", f"{v['initial_effective']:.6g}",
                     f"{v['optimised_effective']:.6g}"))
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    for r in rows:
        click.echo("  ".join(cell.ljust(w) for cell, w in zip(r, widths)).rstrip())
    metric = summary["objective"]
    click.echo(f"\n{metric}: {_fmt(summary['initial_objective'])} at the initial point -> "
               f"{_fmt(summary['best_objective'])} ({summary['method']}, seed {summary['seed']}, "
               f"{summary['evaluations']} evaluations, {summary['wall_time']:.1f} s, "
               f"{'feasible' if summary['feasible'] else 'NOT feasible'})")
    pre = summary.get("prefilter", {})
    if pre.get("name", "none") != "none":
        click.echo(f"prefilter {pre['name']}: {pre['rejected']} designs rejected without simulating, "
                   f"{pre['simulated']} simulated")


def _fmt(value) -> str:
    return "-" if value is None else f"{value:.6g}"
