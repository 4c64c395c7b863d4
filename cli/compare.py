"""``formation compare``: every method on the same budget and seeds, one table, one plot."""

from __future__ import annotations

from pathlib import Path

import click

from formation.cli.common import (DEFAULT_SCENARIO, budget_option, echo_json, executor_options, load,
                                  open_executor, prefilter_option, robust_options, set_option)
from formation.cli.progress import Progress
from formation.cli.validation import name_list


@click.command()
@click.argument("scenario", required=False, default=DEFAULT_SCENARIO, metavar="[SCENARIO]")
@click.option("--methods", default="interior-point,ga,random-search", show_default=True, callback=name_list,
              help="Comma-separated optimiser plug-ins.")
@budget_option
@click.option("--seeds", type=click.IntRange(min=1), default=3, show_default=True,
              help="Seeds 0 .. K-1, the same for every method.")
@click.option("--option", "options", multiple=True, metavar="METHOD.KEY=VALUE",
              help="An option of one method of --methods, value parsed as YAML "
                   "(e.g. --option ga.pop_size=50). Repeatable.")
@prefilter_option
@robust_options
@executor_options
@set_option
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), default=None, metavar="DIR",
              help="Write each run to DIR/METHOD/seed-S, plus DIR/compare.json and DIR/convergence.png.")
@click.option("--json", "as_json", is_flag=True, help="Print the table as JSON.")
def compare(scenario, methods, budget, seeds, options, prefilter, robust, draws, draw_seed,
            max_failure_rate, tie_break, workers, scheduler, overrides, out, as_json):
    """Run every method of --methods with the same budget on seeds 0 .. K-1 of SCENARIO.

    Prints best / median / worst objective, evaluations and wall time per
    method; with --out also a convergence plot (best so far against
    evaluations, the paper's Figs. 6 and 7).

    \b
    Examples:
      formation compare paper --methods interior-point,ga,de --budget 2000 --seeds 3 --out runs/compare
      formation compare paper --methods ga,de --option ga.pop_size=50 --budget 500 --json
    """
    from formation.studies.compare import compare as run_compare

    loaded = load(scenario, overrides)
    with open_executor(workers, scheduler, loaded) as executor:
        document = run_compare(loaded, methods, budget, seeds, robust, draws, draw_seed,
                               max_failure_rate, prefilter, executor, out,
                               progress=lambda name, seed: Progress(budget, f"{name} seed {seed}"),
                               options=parse_method_options(options, methods),
                               tie_break=tie_break)
    document.pop("histories")
    if as_json:
        echo_json(document)
    else:
        robust = document["robust"]
        metric = loaded.objective.metric if robust is None else (
            f"{robust['statistic']} {loaded.objective.metric} of {robust['draws'] or 'the'} draws")
        print_table(document["methods"], metric, budget, seeds)


def parse_method_options(items, methods: list[str]) -> dict:
    """``METHOD.KEY=VALUE`` strings to ``{method: {key: value}}`` (values as YAML)."""
    from formation.cli.common import parse_options
    from formation.errors import PluginError
    from formation.registry import suggest

    grouped: dict[str, list[str]] = {}
    for item in items:
        method, dot, rest = item.partition(".")
        if not dot or not method.strip() or "=" not in rest:
            raise PluginError(f"--option: expected METHOD.KEY=VALUE (e.g. ga.pop_size=50), got {item!r}")
        method = method.strip()
        if method not in methods:
            raise PluginError(f"--option {item}: {method!r} is not one of --methods"
                              f"{suggest(method, methods)}: {', '.join(methods)}")
        grouped.setdefault(method, []).append(rest)
    return {method: parse_options(values) for method, values in grouped.items()}


def print_table(table: list[dict], metric: str, budget: int, seeds: int) -> None:
    click.echo(f"{metric} over {seeds} seeds, budget {budget} evaluations each")
    header = ("method", "best", "median", "worst", "feasible", "evaluations", "wall time [s]")
    rows = [header] + [(r["method"], f"{r['best']:.6g}", f"{r['median']:.6g}", f"{r['worst']:.6g}",
                        f"{r['feasible']}/{seeds}", str(r["evaluations"]), f"{r['wall_time']:.1f}")
                       for r in table]
    widths = [max(len(r[i]) for r in rows) for i in range(len(header))]
    for r in rows:
        click.echo("  ".join(cell.ljust(w) for cell, w in zip(r, widths)).rstrip())
