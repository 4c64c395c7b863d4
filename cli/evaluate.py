"""``formation evaluate``: one design (or several) over the scenario's uncertainty draws."""

from __future__ import annotations

from pathlib import Path

import click

from formation.cli.common import (FiniteFloat, NumberList, echo_json, executor_options, load, open_executor,
                                  scenario_argument, set_option)

FILES = ("summary.json", "draws.csv", "histogram.png")
"""What ``--out DIR`` writes."""


class LabelledDesign(NumberList):
    """``LABEL=v1,v2,...`` or ``v1,v2,...`` as ``(label or None, [floats])``."""

    name = "[LABEL=]v1,v2,..."

    def convert(self, value, param, ctx):
        if isinstance(value, tuple):
            return value
        label, eq, numbers = str(value).rpartition("=")
        if not eq:
            return None, super().convert(value, param, ctx)
        if not label.strip():
            self.fail(f"expected LABEL=v1,v2,... with a label before '=', got {value!r}", param, ctx)
        return label.strip(), super().convert(numbers, param, ctx)



@click.command()
@scenario_argument
@click.option("--design", "designs", type=LabelledDesign(), multiple=True, metavar="[LABEL=]v1,v2,...",
              help="Raw design vector, comma-separated, optionally named: 'robust=20,30,...' "
                   "(default: the scenario's initial point; unnamed designs take their "
                   "reference label, else 'design N'). Repeat to compare designs on the same "
                   "draws.")
@click.option("--draws", type=click.IntRange(min=1, max=1_000_000), default=None,
              help="Number of draws (default: the scenario's uncertainty.draws).")
@click.option("--draw-seed", type=click.IntRange(min=0, max=2**63 - 1), default=None,
              help="Seed of the draws (default: the scenario's uncertainty.seed).")
@click.option("--metric", default="settling_time", show_default=True,
              help="The metric summarised: a result name (or an alias such as obstacle_clearance, "
                   "reported as min_obstacle_distance).")
@click.option("--cvar", "cvar_level", type=FiniteFloat(min=0.0, max=1.0, min_open=True),
              default=0.1, show_default=True, help="CVaR level: the mean of this worst share.")
@executor_options
@set_option
@click.option("--json", "as_json", is_flag=True, help="Print every draw and the summary as JSON.")
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), default=None,
              metavar="DIR", help="Write summary.json, draws.csv and histogram.png to DIR.")
def evaluate(scenario, designs, draws, draw_seed, metric, cvar_level, workers, scheduler,
             overrides, as_json, out):
    """Simulate a design on every draw of SCENARIO's uncertainty section.

    Every design sees the same draws. Prints mean, median, 95th percentile,
    worst and CVaR of the metric over the draws that did not fail, and the
    failure rate with its 95 % (Clopper-Pearson) interval. With --json,
    each draw's sampled values (keyed by their --set path, so that
    'formation simulate SCENARIO --set PATH=VALUE' re-simulates it), its
    metrics, feasible and failure.

    \b
    Example:
      formation evaluate paper --design 24.0777,0.0021,66.2946,16.8299,22.0434,50.8013 \\
        --draws 256 --draw-seed 99 --out runs/evaluate-fmincon
    """
    from formation.cli.progress import stage
    from formation.scenario.metric_names import resolve_metric
    from formation.robust.evaluation import evaluate as run_evaluate

    loaded = load(scenario, overrides)
    metric = resolve_metric(loaded, metric, "--metric")
    batch = [list(vector) for _, vector in designs] or [list(loaded.design.initial)]
    names = [name for name, _ in designs] or [None]
    count = draws if draws is not None else getattr(loaded.uncertainty, "draws", "?")
    label = f"evaluate: {len(batch)} design{'s' * (len(batch) > 1)} x {count} draws"
    with open_executor(workers, scheduler, loaded) as executor, stage(label):
        results = run_evaluate(loaded, batch, draws=draws, seed=draw_seed, executor=executor)
    labels = [name or design_label(loaded, d, i) for i, (name, d) in enumerate(zip(names, batch))]
    reports = [report(loaded, label, result, metric, cvar_level)
               for label, result in zip(labels, results)]
    document = reports[0] if len(reports) == 1 else {"scenario": loaded.name, "designs": reports}
    if out is not None:
        write_evaluation(out, document, reports, results, metric, loaded.name)
    if as_json:
        echo_json(document)
    else:
        print_summary(loaded, reports, out)


def design_label(scenario, design, index: int) -> str:
    """The label of a reference design equal to ``design``, else ``design N``."""
    for ref in scenario.references:
        if [float(x) for x in ref["design"]] == [float(x) for x in design]:
            return ref["label"]
    return f"design {index + 1}"


def report(scenario, label: str, result, metric: str, cvar_level: float) -> dict:
    """One design's JSON document: design, summary and every draw."""
    return {"scenario": scenario.name, "label": label,
            "design": [float(x) for x in result.design],
            "summary": result.summary(metric, cvar_level), "draws": result.draw_rows()}


def print_summary(scenario, reports: list[dict], out) -> None:
    from formation.output import format_number

    first = reports[0]["summary"]
    seed = "explicit samples" if first["seed"] is None else f"seed {first['seed']}"
    click.echo(f"{scenario.name}: {first['metric']} over {first['draws']} draws of the "
               f"uncertainty section ({seed}); statistics over the draws that did not fail")
    unit = first["unit"]
    header = ("design", "mean", "median", "p95", "worst", f"CVaR {first['cvar_level']:g}",
              "failed", "failure rate (95 % interval)")
    rows = [header]
    for doc in reports:
        s = doc["summary"]
        low, high = s["failure_rate_ci"]
        rows.append((doc["label"], *[format_number(s[k], unit) for k in ("mean", "median", "p95",
                                                                          "worst", "cvar")],
                     f"{s['failures']}/{s['draws']}",
                     f"{100 * s['failure_rate']:.1f} % ({100 * low:.1f}-{100 * high:.1f} %)"))
    widths = [max(len(r[i]) for r in rows) for i in range(len(header))]
    for r in rows:
        click.echo("  ".join(cell.ljust(w) for cell, w in zip(r, widths)).rstrip())
    for doc in reports:
        reasons = doc["summary"]["failure_reasons"]
        if reasons:
            click.echo(f"{doc['label']} failures: "
                       + ", ".join(f"{k} {v}" for k, v in reasons.items()))
    if out is not None:
        click.echo(f"written: {out}: {', '.join(FILES)}")


def write_evaluation(out: Path, document: dict, reports: list[dict], results, metric: str,
                     scenario_name: str) -> None:
    """summary.json, draws.csv (one row per design and draw) and histogram.png."""
    from formation import output

    out.mkdir(parents=True, exist_ok=True)
    output.write_json(out / "summary.json", document)
    output.write_text(out / "draws.csv", draws_csv(reports))
    from formation.figures.robust import plot_draw_histogram

    output.save_figure(plot_draw_histogram(results, [d["label"] for d in reports], metric,
                                           scenario_name), out / "histogram.png")


def draws_csv(reports: list[dict]) -> str:
    """design, draw index, each sampled value (one column per component), metrics, outcome."""
    import csv
    import io

    first = reports[0]["draws"]
    value_columns = []
    for path, value in first[0]["values"].items():
        flat = _flatten(value)
        value_columns += [path] if len(flat) == 1 and not isinstance(value, list) else \
            [f"{path}[{i}]" for i in range(len(flat))]
    metric_names = [k for k in first[0] if k not in ("index", "values", "feasible", "settled",
                                                     "failure")]
    buffer = io.StringIO()
    writer = csv.writer(buffer)
    writer.writerow(["design", "draw", *value_columns, *metric_names, "feasible", "settled",
                     "failure"])
    for doc in reports:
        for row in doc["draws"]:
            values = [repr(v) for value in row["values"].values() for v in _flatten(value)]
            writer.writerow([doc["label"], row["index"], *values,
                             *["" if row[m] is None else repr(row[m]) for m in metric_names],
                             int(row["feasible"]), int(row["settled"]), row["failure"] or ""])
    return buffer.getvalue()


def _flatten(value) -> list[float]:
    if isinstance(value, list):
        return [v for item in value for v in _flatten(item)]
    return [value]
