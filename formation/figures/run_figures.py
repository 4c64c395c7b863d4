"""The figures (and safety summary) each command writes into its run directory.

The commands call these in one line each, after their own files are written:

==================  =====================================================================
command             writes
==================  =====================================================================
simulate            ``paths.png``, ``error.png``, ``filter.png`` with a safety filter
                    (:func:`write_simulation_figures`)
simulate (several)  ``error.png`` overlay, ``simulate.json``, one run directory per design
optimize            ``convergence.png``, ``paths.png``, ``error.png``, ``safety.json`` of the best
compare             ``convergence.png``, ``paths.png``, ``error.png``, ``safety.json`` of the best
reproduce           per method as optimize; ``convergence.png`` of both, ``error.png`` of the
                    published and our designs (Fig. 4), ``paths.png`` of our best
==================  =====================================================================

Every one also writes ``command.json`` (:func:`write_command`): the command,
its options and the versions of the toolkit and its main dependencies.
"""

from __future__ import annotations

import csv
import io
import sys
from pathlib import Path

from formation.figures.safety import SAFETY_FILE, safety_summary

COMMAND_FILE = "command.json"


def versions() -> dict[str, str]:
    """Versions of Python, formation-toolkit and the libraries the numbers depend on."""
    from importlib import metadata

    found = {"python": sys.version.split()[0]}
    for name in ("formation-toolkit", "numpy", "scipy", "numba", "matplotlib", "pymoo", "control"):
        try:
            found[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            found[name] = "not installed"
    return found


def write_command(out: Path) -> Path:
    """``command.json``: the command that wrote ``out`` (as the front end describes it,
    :func:`formation.notices.command_description`), its parameters, :func:`versions`."""
    from formation.notices import command_description
    from formation.output import json_ready, write_json

    described = command_description()
    out.mkdir(parents=True, exist_ok=True)
    return write_json(out / COMMAND_FILE, json_ready({"command": described["command"],
                                                     "params": described["params"],
                                                     "versions": versions()}))


def write_simulation_figures(out: Path, scenario, trace, row: dict, label: str = "this design") -> None:
    """``paths.png`` and ``error.png`` of one recorded run, and ``filter.png`` (when the safety
    filter acted, :mod:`~formation.figures.filter_activity`) for a run with a safety filter."""
    from formation.output import save_figure
    from formation.figures.error import error_figure
    from formation.figures.filter_activity import FILTER_FIGURE, filter_activity, filter_figure
    from formation.figures.paths import plot_paths

    save_figure(plot_paths(trace, scenario, row.get("settling_time")), out / "paths.png")
    save_figure(error_figure(scenario, [trace], [label], [row.get("settling_time")]), out / "error.png")
    activity = filter_activity(trace, row)
    if activity is not None:
        save_figure(filter_figure(trace, activity), out / FILTER_FIGURE)


def write_best_design_figures(out: Path, scenario, design, label: str = "best design") -> dict:
    """Simulate ``design`` recorded; write its ``paths.png``, ``error.png`` and ``safety.json``.

    Returns
    -------
    dict
        The simulated row (``SimulationResult.row``).
    """
    from formation.api import simulate
    from formation.output import write_json

    result = simulate(scenario, design, record=True)
    row = result.row(0)
    trace = result.traces[0]
    write_simulation_figures(out, scenario, trace, row, label)
    write_json(out / SAFETY_FILE, {"design": row["design"], "label": label,
                                   **safety_summary(trace, scenario, row)})
    return row


def write_optimize_figures(out: Path, scenario, result, method: str) -> None:
    """A run of ``formation optimize``: convergence, best design's figures, command."""
    from formation.output import save_figure
    from formation.figures.convergence import convergence_figure

    write_command(out)
    save_figure(convergence_figure({method: [result.history]}, scenario), out / "convergence.png")
    if result.best_design is not None:
        write_best_design_figures(out, scenario, result.best_design, f"best of {method}")


def write_compare_figures(out: Path, scenario, histories: dict, table: list[dict]) -> None:
    """A run of ``formation compare``: convergence of every method, the overall best's figures."""
    from formation.output import save_figure
    from formation.figures.convergence import convergence_figure

    write_command(out)
    save_figure(convergence_figure(histories, scenario), out / "convergence.png")
    best = min(table, key=lambda r: r["best"])
    write_best_design_figures(out, scenario, best["best_design"], f"best of {best['method']}")


def write_reproduce_figures(out: Path, scenario, report: dict) -> None:
    """A run of ``formation reproduce``: each method's figures, then the study's overlays."""
    from formation.api import simulate
    from formation.output import save_figure
    from formation.figures.convergence import convergence_figure
    from formation.figures.error import error_figure
    from formation.figures.paths import plot_paths

    write_command(out)
    histories = {}
    for run in report["optimisations"]:
        method_dir = out / run["method"]
        histories[run["method"]] = [best_so_far(method_dir / "evaluations.csv")]
        save_figure(convergence_figure({run["method"]: histories[run["method"]]}, scenario),
                    method_dir / "convergence.png")
        write_best_design_figures(method_dir, scenario, run["best_design"], f"best of {run['method']}")
    save_figure(convergence_figure(histories, scenario), out / "convergence.png")
    labels = [r["label"] for r in report["references"]] + [f"ours: {r['method']}"
                                                           for r in report["optimisations"]]
    designs = [r["design"] for r in report["references"]] + [r["best_design"]
                                                             for r in report["optimisations"]]
    result = simulate(scenario, designs, record=True)
    save_figure(error_figure(scenario, result.traces, labels, list(result.settling_time)), out / "error.png")
    best = min(range(len(report["references"]), len(designs)), key=lambda i: _order(result.settling_time[i]))
    save_figure(plot_paths(result.traces[best], scenario, result.settling_time[best],
                           title=f"{scenario.name}: paths of {labels[best]}"), out / "paths.png")


def _order(value) -> float:
    import math

    return value if math.isfinite(value) else math.inf


def best_so_far(evaluations_csv: Path):
    """The best feasible objective after each evaluation, ``(evaluations,)``, from ``evaluations.csv``.

    ``inf`` until the first feasible evaluation (drawn as a failure).
    """
    import numpy as np

    from formation.runs.files import read_text

    rows = list(csv.DictReader(io.StringIO(read_text(evaluations_csv), newline="")))
    objective = np.array([float(r["objective"]) if r["feasible"] == "1" else np.inf for r in rows])
    return np.minimum.accumulate(objective)
