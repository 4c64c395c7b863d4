"""``formation simulate``: run one design vector (or several, overlaid) and report, optionally writing a run directory."""

from __future__ import annotations

import re
from pathlib import Path

import click

from formation.cli.common import (NumberList, design_labels, echo_json, echo_table, format_number, load,
                                  scenario_argument, set_option)
from formation.cli.run_files import RUN_FILES, write_run

HEADLINE = ("settling_time", "min_agent_distance", "min_obstacle_distance")
"""Metrics reported first, in this order."""


@click.command()
@scenario_argument
@click.option("--design", "designs", type=NumberList(), multiple=True,
              help="Raw design vector, comma-separated (default: the scenario's initial point). "
                   "Repeat to overlay several designs in one error plot.")
@set_option
@click.option("--json", "as_json", is_flag=True, help="Print the result as one JSON object.")
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), default=None,
              metavar="DIR", help="Write result, trajectory, scenario and plots to DIR.")
def simulate(scenario, designs, overrides, as_json, out):
    """Simulate one design vector on SCENARIO (a file or a bundled name like 'paper').

    Prints the settling time, feasibility and every metric; with --out also
    writes result.json, trajectory.npz/.csv, the scenario with this design as
    scenario.yaml (simulating it again reproduces the run), paths.png and
    error.png.

    With several --design options every design is simulated; --json prints a
    list of result objects, and --out writes one run directory per design
    (DIR/1-LABEL, ...), DIR/simulate.json and DIR/error.png with every
    design's error overlaid (the paper's Fig. 4).

    \b
    Examples:
      formation simulate paper --design 24.0777,0.0021,66.2946,16.8299,22.0434,50.8013
      formation simulate paper --set time.horizon=60 --out runs/sim --json
      formation simulate paper --design 20,30,50,20,30,50 \\
        --design 91.9202,1.5019,82.4238,14.4036,34.2422,409.643 --out runs/fig4
    """
    from formation.api import simulate as run_simulation

    loaded = load(scenario, overrides)
    if len(designs) > 1:
        simulate_many(loaded, list(designs), as_json, out)
        return
    design = designs[0] if designs else None
    result = run_simulation(loaded, design, record=out is not None, one_off=True)
    row = {"scenario": loaded.name, **result.row(0)}
    if out is not None:
        write_run(out, loaded, result, row)
    if as_json:
        echo_json(row)
    else:
        echo_table(summary_rows(loaded, row, result.units, out))


def summary_rows(scenario, row: dict, units: dict[str, str], out: Path | None) -> list[tuple[str, str]]:
    """The human report: ``(label, value)`` rows.

    Parameters
    ----------
    scenario : Scenario
    row : dict
        ``result.row(0)``.
    units : dict of str to str
        Unit of each metric.
    out : Path or None
        The run directory, if one was written.
    """
    design = ", ".join(f"{name}={format_number(value)}"
                       for name, value in zip(scenario.design.names, row["design"]))
    rows = [("scenario", scenario.name),
            ("source", scenario.source),
            ("design", design or "(none)"),
            ("outcome", outcome(row))]
    metrics = [m for m in HEADLINE if m in units] + [m for m in units if m not in HEADLINE]
    rows += [(name.replace("_", " "), format_number(row[name], units[name])) for name in metrics]
    rows.append(("simulated", f"{row['steps']} steps, {format_number(row['duration'], 's')}"))
    if out is not None:
        files = RUN_FILES + (("filter.png",) if scenario.model.filter is not None else ())
        rows.append(("written", f"{out}: {', '.join(files)}"))
    return rows


def outcome(row: dict) -> str:
    """``feasible, settled``, ``feasible, not settled`` or ``failed: <reason>``."""
    if not row["feasible"]:
        return f"failed: {row['failure']}"
    return "feasible, settled" if row["settled"] else "feasible, not settled within the horizon"


# Several --design options: one batch, one overlay. Each design is labelled by the
# scenario's `references` entry it equals, else `design K`; --out DIR writes each as a
# single-run directory DIR/K-LABEL, DIR/simulate.json and DIR/error.png (every error overlaid).
MANY_FILE = "simulate.json"


def simulate_many(scenario, designs: list[list[float]], as_json: bool, out: Path | None) -> None:
    """Simulate ``designs`` in one batch; print a table (or JSON) and write ``out``."""
    from formation.api import simulate

    result = simulate(scenario, designs, record=out is not None, one_off=True)
    labels = design_labels(scenario, designs)
    rows = [{"scenario": scenario.name, "label": label, **result.row(i)} for i, label in enumerate(labels)]
    if out is not None:
        from formation.figures.error import error_figure
        from formation.figures.run_figures import write_command
        from formation.output import save_figure, write_json

        out.mkdir(parents=True, exist_ok=True)
        for i, row in enumerate(rows):
            single = {k: v for k, v in row.items() if k != "label"}
            write_run(out / run_name(i, labels[i]), scenario, _one(result, i), single)
        write_json(out / MANY_FILE, rows)
        save_figure(error_figure(scenario, result.traces, labels, list(result.settling_time)),
                    out / "error.png")
        write_command(out)
    if as_json:
        echo_json(rows)
    else:
        print_table(rows, result.units, out)


def run_name(index: int, label: str) -> str:
    """``2-fmincon-table-1``: the 1-based index and the label as a file name."""
    slug = re.sub(r"[^a-z0-9]+", "-", label.lower()).strip("-")
    return f"{index + 1}-{slug}"


def _one(result, i: int):
    """Candidate ``i`` of ``result`` as a one-row result (what write_run expects)."""
    from dataclasses import replace

    return replace(result, design=result.design[i:i + 1],
                   metrics={k: v[i:i + 1] for k, v in result.metrics.items()},
                   feasible=result.feasible[i:i + 1], failure=result.failure[i:i + 1],
                   settled=result.settled[i:i + 1], steps=result.steps[i:i + 1],
                   duration=result.duration[i:i + 1], partial=result.partial[i:i + 1],
                   traces=result.traces[i:i + 1] if result.traces is not None else None)


def print_table(rows: list[dict], units: dict[str, str], out: Path | None) -> None:
    """One line per design: label, outcome and the headline metrics with units."""
    names = [m for m in HEADLINE if m in units]
    header = ["design", *[f"{n} [{units[n]}]" for n in names], "outcome"]
    table = [header] + [[row["label"], *[format_number(row[n]) for n in names], outcome(row)]
                        for row in rows]
    widths = [max(len(r[i]) for r in table) for i in range(len(header))]
    for r in table:
        click.echo("  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip())
    if out is not None:
        click.echo(f"written: {out}: {MANY_FILE}, error.png, "
                   + ", ".join(run_name(i, row["label"]) for i, row in enumerate(rows)) + "/")
