"""``formation compare``: every method on the same budget and seeds, one table, one plot."""

from __future__ import annotations

from pathlib import Path

import click
import numpy as np

from formation.cli.common import echo_json, load, set_option
from formation.cli.optimize import DEFAULT_SCENARIO, Progress, budget_option, prefilter_option


@click.command()
@click.argument("scenario", required=False, default=DEFAULT_SCENARIO, metavar="[SCENARIO]")
@click.option("--methods", default="interior-point,ga,random-search", show_default=True,
              help="Comma-separated optimiser plug-ins.")
@budget_option
@click.option("--seeds", type=click.IntRange(min=1), default=3, show_default=True,
              help="Seeds 0 .. K-1, the same for every method.")
@prefilter_option
@set_option
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), default=None, metavar="DIR",
              help="Write each run to DIR/METHOD/seed-S, plus DIR/compare.json and DIR/convergence.png.")
@click.option("--json", "as_json", is_flag=True, help="Print the table as JSON.")
def compare(scenario, methods, budget, seeds, prefilter, overrides, out, as_json):
    """Run every method of --methods with the same budget on seeds 0 .. K-1 of SCENARIO.

    Prints best / median / worst objective, evaluations and wall time per
    method; with --out also a convergence plot (best so far against
    evaluations, the paper's Figs. 6 and 7).
    """
    from formation.registry import registry
    from formation.study import run_study

    names = [m.strip() for m in methods.split(",") if m.strip()]
    for name in names:  # fail on a misspelt method before any run starts
        registry().get("optimisers", name)
    loaded = load(scenario, overrides)
    table, histories = [], {}
    for name in names:
        runs, rejected = [], []
        for seed in range(seeds):
            progress = Progress(budget, f"{name} seed {seed} ")
            run_dir = out / name / f"seed-{seed}" if out is not None else None
            result, problem = run_study(loaded, name, {}, budget, seed, run_dir, listeners=[progress],
                                        prefilter=prefilter)
            progress.close()
            runs.append(result)
            rejected.append(problem.rejected)
        histories[name] = [r.history for r in runs]
        table.append({**_row(name, runs), "rejected": int(np.mean(rejected))})
    if out is not None:
        from formation.output import write_json

        write_json(out / "compare.json", {"scenario": loaded.name, "budget": budget, "seeds": seeds,
                                          "methods": table})
        plot_convergence(histories, loaded.objective.metric, out / "convergence.png")
    if as_json:
        echo_json({"scenario": loaded.name, "budget": budget, "seeds": seeds, "methods": table})
    else:
        print_table(table, loaded.objective.metric, budget, seeds)


def _row(name: str, runs) -> dict:
    best = np.array([r.best_objective for r in runs])
    return {"method": name, "best": float(best.min()), "median": float(np.median(best)),
            "worst": float(best.max()), "feasible": int(sum(r.feasible for r in runs)),
            "evaluations": int(np.mean([r.evaluations for r in runs])),
            "wall_time": float(np.mean([r.wall_time for r in runs])),
            "per_seed": [float(b) for b in best],
            "best_design": [float(x) for x in min(runs, key=lambda r: r.best_objective).best_design]}


def print_table(table: list[dict], metric: str, budget: int, seeds: int) -> None:
    click.echo(f"{metric} over {seeds} seeds, budget {budget} evaluations each")
    header = ("method", "best", "median", "worst", "feasible", "evaluations", "wall time [s]")
    rows = [header] + [(r["method"], f"{r['best']:.6g}", f"{r['median']:.6g}", f"{r['worst']:.6g}",
                        f"{r['feasible']}/{seeds}", str(r["evaluations"]), f"{r['wall_time']:.1f}")
                       for r in table]
    widths = [max(len(r[i]) for r in rows) for i in range(len(header))]
    for r in rows:
        click.echo("  ".join(cell.ljust(w) for cell, w in zip(r, widths)).rstrip())


def plot_convergence(histories: dict, metric: str, path: Path) -> None:
    """Write the convergence plot of ``histories`` to ``path``."""
    from formation.output import save_figure
    from formation.plotting import plot_convergence as draw

    save_figure(draw(histories, metric), path)
