"""``formation optimize``: tune a scenario's design vector with one optimiser plug-in."""

from __future__ import annotations

from pathlib import Path

import click

from formation.cli.common import (DEFAULT_SCENARIO, budget_option, constraint_option, echo_json,
                                  executor_options, load, method_option, open_executor,
                                  option_option, parse_options, prefilter_option, robust_options,
                                  set_option, with_constraints)
from formation.cli.progress import Progress
from formation.cli.validation import SEED


@click.command()
@click.argument("scenario", required=False, default=DEFAULT_SCENARIO, metavar="[SCENARIO]")
@method_option
@budget_option
@click.option("--seed", type=SEED, default=0, show_default=True, help="Seed of every random draw.")
@option_option
@prefilter_option
@robust_options
@click.option("--validate", "validate", type=click.IntRange(min=1, max=1_000_000), default=None,
              metavar="N",
              help="Robust only: check each round's best design on N validation draws (a "
                   "stream of their own), add the draws it fails to the training draws, "
                   "optimise again from it; return the best round with no failed validation "
                   "draw (see docs/robust.md).")
@click.option("--validate-rounds", type=click.IntRange(min=1, max=1000), default=None, metavar="R",
              help="With --validate: largest number of optimiser runs (default 4).")
@click.option("--validate-add", type=click.IntRange(min=1, max=1_000_000), default=None,
              metavar="M", help="With --validate: failed validation draws added per round "
                                "(default 8).")
@constraint_option
@executor_options
@set_option
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), default=None, metavar="DIR",
              help="Run directory: evaluations.csv, best.yaml, result.json (resumed if present).")
@click.option("--json", "as_json", is_flag=True, help="Print the summary as one JSON object.")
def optimize(scenario, method, budget, seed, options, prefilter, robust, draws, draw_seed,
             max_failure_rate, tie_break, validate, validate_rounds, validate_add, constraints,
             workers, scheduler, overrides, out, as_json):
    """Tune the design vector of SCENARIO (default: the bundled paper scenario).

    Every optimiser stops at the same evaluation budget; every evaluation is
    recorded in DIR/evaluations.csv and the best design written into
    DIR/best.yaml, ready for 'formation simulate'. Ends with a table like the
    paper's Tables 1 and 2. With --robust, each candidate is simulated on
    the same draws of the scenario's uncertainty section and the statistic
    over them is minimised (failures: the objective section's penalty or
    constraint, on the failure rate).

    \b
    Examples:
      formation optimize paper --method ga --budget 10000 --out runs/ga
      formation optimize paper --method ga --budget 3000 --robust worst --draws 64 \\
        --set objective.failure=constraint --workers 2 --out runs/robust-ga
      formation optimize paper --method de --constraint "min_obstacle_distance>=1.6"
    """
    from formation.studies.optimize import optimize as run_optimize

    validation = validation_option(validate, validate_rounds, validate_add)
    loaded = with_constraints(load(scenario, overrides), scenario, overrides, constraints)
    with open_executor(workers, scheduler, loaded) as executor, Progress(budget, method) as progress:
        study = run_optimize(loaded, method, budget, seed, parse_options(options), robust, draws,
                             draw_seed, max_failure_rate, prefilter, executor, out,
                             listeners=[progress], validate=validation, tie_break=tie_break)
    if as_json:
        echo_json(study.summary)
    else:
        print_table(loaded, study.summary)


def validation_option(validate, rounds, add):
    """``--validate N`` with its ``--validate-rounds`` and ``--validate-add`` (or ``None``)."""
    from formation.scenario.robust_spec import RobustError
    from formation.robust.evaluation import Validation

    if validate is None:
        given = [n for n, v in (("--validate-rounds", rounds), ("--validate-add", add)) if v is not None]
        if given:
            raise RobustError(f"{given[0]}: only with --validate N")
        return None
    defaults = Validation(validate)
    return Validation(validate, defaults.rounds if rounds is None else rounds,
                      defaults.add if add is None else add)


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
    if summary.get("robust"):
        metric = f"{summary['robust']['statistic']} {metric} over the draws"
    failed = summary.get("initial_failure")
    initial = _fmt(summary["initial_objective"]) + (f" ({failed})" if failed else "")
    click.echo(f"\n{metric}: {initial} at the initial point -> "
               f"{_fmt(summary['best_objective'])} ({summary['method']}, seed {summary['seed']}, "
               f"{summary['evaluations']} evaluations, {summary['wall_time']:.1f} s, "
               f"{'feasible' if summary['feasible'] else 'NOT feasible'})")
    reported = summary.get("reported")
    if reported:
        shown = {k: v for k, v in reported.items() if k != "minimised"}
        click.echo("; ".join(f"{name} of that design: {_fmt(value)}" for name, value in shown.items())
                   + f" (the scenario's own; {summary['method']} minimised {reported['minimised']}, "
                     f"objective.smooth: auto)")
    robust = summary.get("robust")
    if robust:
        ties = f" (ties broken by the {robust['tie_break']})" if robust.get("tie_break") else ""
        click.echo(f"robust: {robust['statistic']} of {summary['objective']}{ties} over "
                   f"{robust['draws']} draws "
                   f"(seed {robust['seed']}), at most {robust['max_failure_rate']:g} of them "
                   f"failed; {robust['simulations']} simulations, "
                   f"{robust['skipped_by_racing']} skipped by racing")
    validation = summary.get("validation")
    if validation:
        for row in validation["rounds"]:
            click.echo(f"round {row['round']}: {_fmt(row['best_objective'])} over "
                       f"{row['training_draws']} training draws"
                       f"{'' if row['feasible'] else ' (NOT feasible)'}; validation "
                       f"({validation['draws']} draws): worst {_fmt(row['validation_worst'])}, "
                       f"{row['validation_failures']} failed"
                       + (f", {len(row['added_draws'])} added" if row.get("added_draws") else ""))
        verdict = "passed" if validation["passed"] else "NOT passed (fewest failures)"
        click.echo(f"validated: round {validation['chosen_round']} chosen, {verdict}; "
                   f"{summary['evaluations_all_rounds']} evaluations in all rounds, "
                   f"{summary['wall_time_all_rounds']:.1f} s")
    pre = summary.get("prefilter", {})
    if pre.get("name", "none") != "none":
        click.echo(f"prefilter {pre['name']}: {pre['rejected']} designs rejected without simulating, "
                   f"{pre['simulated']} simulated")


def _fmt(value) -> str:
    return "-" if value is None else f"{value:.6g}"
