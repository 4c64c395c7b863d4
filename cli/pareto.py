"""``formation pareto``: the trade-off between settling time and clearance (NSGA-II / NSGA-III)."""

from __future__ import annotations

from pathlib import Path

import click

from formation.cli.common import (DEFAULT_SCENARIO, FiniteFloat, NumberList, echo_json, executor_options, load,
                                  open_executor, option_option, parse_options, prefilter_option,
                                  robust_options, set_option)
from formation.cli.progress import Progress
from formation.cli.validation import PYMOO_SEED, declared


@click.command()
@click.argument("scenario", required=False, default=DEFAULT_SCENARIO, metavar="[SCENARIO]")
@click.option("--objectives", default=None,
              help="Comma-separated metrics (default: the scenario's objective.objectives), "
                   "e.g. settling_time,obstacle_clearance.")
@click.option("--budget", type=click.IntRange(min=2), default=10_000, show_default=True,
              help="Simulations per seed: the extremes' searches, "
                   "NSGA-II and the refinement share it.")
@click.option("--seed", type=PYMOO_SEED, default=0, show_default=True,
              help="Seed of every random draw (the first seed with --seeds).")
@click.option("--seeds", type=click.IntRange(min=1, max=1000), default=1, show_default=True,
              help="Run seeds SEED .. SEED+K-1; report the spread of the front's ends and "
                   "hypervolume (one shared reference point) and the union front.")
@click.option("--pop-size", type=click.IntRange(min=4), default=100, show_default=True,
              callback=declared("ga", "pop_size"),
              help="NSGA-II's population: designs per generation.")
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
@click.option("--refine-share", type=FiniteFloat(), default=None, metavar="SHARE",
              help="Part of the budget spent last on small steps from the front's designs "
                   "(default 0.15; 0: NSGA spends the rest).")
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
           extreme_share, refine_share, options, prefilter, log_objectives, reference_point, marks, robust, draws,
           draw_seed, max_failure_rate, tie_break, workers, scheduler, overrides, out, as_json):
    """Find the non-dominated designs of SCENARIO for two or more metrics.

    Failures (collision, obstacle hit, never settled) and --constraint floors
    are constraints the algorithm handles. The study evaluates the
    scenario's reference designs (and --init-from designs) first, then
    searches each objective's extreme with --extremes, then runs NSGA-II
    (NSGA-III for three or more objectives) from the best designs so far,
    and spends the last --refine-share on small steps from the front.
    The front is the non-dominated set of every feasible point evaluated;
    its knee point is named. With --robust every objective is a statistic
    over the scenario's uncertainty draws.

    \b
    Examples:
      formation pareto --objectives settling_time,obstacle_clearance --budget 10000 \\
        --constraint "final_leader_distance<=30" --seeds 5 --out runs/pareto
    """
    from formation.studies.pareto.study import pareto as run_pareto_study

    loaded = load(scenario, overrides)
    progress = Progress(budget, "pareto")  # per seed: it restarts with each seed
    with open_executor(workers, scheduler, loaded) as executor, progress:
        report = run_pareto_study(
            loaded, objectives.split(",") if objectives else None, budget, seed, seeds, pop_size,
            constraints, init_from, extreme_method, extreme_share, parse_options(options),
            prefilter, log_objectives, reference_point, marks, robust, draws, draw_seed,
            max_failure_rate, executor, out, progress, refine_share=refine_share,
            tie_break=tie_break)
    if as_json:
        echo_json(report)
    elif seeds == 1:
        print_front(report)
    else:
        print_spread(report)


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
