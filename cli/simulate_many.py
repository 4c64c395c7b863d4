"""``formation simulate`` with several ``--design`` options: one batch, one overlay.

Each design is labelled by the scenario's ``references`` entry it equals
(``fmincon (Table 1)``), else ``design K``. ``--out DIR`` writes every design
as a single-run directory ``DIR/K-LABEL`` (exactly what one ``--design``
writes), ``DIR/simulate.json`` (the list ``--json`` prints) and
``DIR/error.png`` with every design's error overlaid.
"""

from __future__ import annotations

import re
from pathlib import Path

import click

from formation.cli.common import design_labels, echo_json, format_number

MANY_FILE = "simulate.json"


def simulate_many(scenario, designs: list[list[float]], as_json: bool, out: Path | None) -> None:
    """Simulate ``designs`` in one batch; print a table (or JSON) and write ``out``."""
    from formation.api import simulate
    from formation.cli.simulate import write_run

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
    from formation.cli.simulate import HEADLINE, outcome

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
