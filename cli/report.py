"""``formation report``: one self-contained HTML page for a run directory."""

from __future__ import annotations

from pathlib import Path

import click

from formation.cli.common import echo_json


@click.command()
@click.argument("run_dir", metavar="RUN_DIR", type=click.Path(path_type=Path))
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path), default=None, metavar="FILE.html",
              help="Where to write the page (default: RUN_DIR/report.html).")
@click.option("--json", "as_json", is_flag=True, help="Print what was written as one JSON object.")
def report(run_dir, out, as_json):
    """Write one HTML page for RUN_DIR (from simulate, optimize, compare, reproduce or pareto --out).

    The page embeds every figure of the directory and shows the command,
    versions, resolved scenario, results table and a safety summary (with a
    safety filter: when it acted, also printed here); it needs no other file
    to display.

    \b
    Examples:
      formation simulate paper --out runs/sim && formation report runs/sim
      formation report runs/compare --out compare.html
    """
    from formation.figures.filter_activity import describe
    from formation.runs.report import read_run, safety_sections, write_report

    run = read_run(run_dir)
    target = write_report(run_dir, out, run=run)
    filtered = [(title, summary["filter"]) for title, summary, _ in safety_sections(run)
                if summary.get("filter")]
    if as_json:
        echo_json({"run_dir": str(run_dir), "kind": run.kind, "out": str(target),
                   "figures": [str(f.relative_to(run.path)) for f in run.figures],
                   "filter": {title: activity for title, activity in filtered}})
    else:
        click.echo(f"written {target}: {run.kind} run, {len(run.figures)} figures")
        for title, activity in filtered:
            line = (describe(activity) if activity.get("recorded", True)
                    else "not recorded in this run's trajectory")
            click.echo(f"safety filter, {title}: {line}")
