"""``formation simulate``: run one design vector and report, optionally writing a run directory."""

from __future__ import annotations

from pathlib import Path

import click

from formation.cli.common import (NumberList, echo_json, echo_table, format_number, load,
                                  scenario_argument, set_option)

RUN_FILES = ("result.json", "trajectory.npz", "trajectory.csv", "scenario.yaml", "paths.png",
             "error.png")
"""What ``--out DIR`` writes (and ``filter.png`` for a scenario with a safety filter)."""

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
        from formation.cli.simulate_many import simulate_many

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


def write_run(out: Path, scenario, result, row: dict) -> None:
    """Write every file of :data:`RUN_FILES` into ``out`` (created if missing), atomically each.

    Parameters
    ----------
    out : Path
    scenario : Scenario
    result : SimulationResult
        Simulated with ``record=True``.
    row : dict
        The JSON object of the run.
    """
    import yaml

    from formation import output

    out.mkdir(parents=True, exist_ok=True)
    trace = result.traces[0]
    output.write_json(out / "result.json", row)
    output.write_npz(out / "trajectory.npz", **trace_arrays(trace))
    output.write_text(out / "trajectory.csv", trajectory_csv(trace))
    header = (f"# {scenario.name} from {scenario.source}, with the design simulated by "
              f"'formation simulate' as its initial point\n")
    output.write_text(out / "scenario.yaml",
                      header + yaml.safe_dump(scenario.with_design(row["design"]), sort_keys=False))
    write_plots(out, scenario, trace, row)


def trace_arrays(trace) -> dict:
    """The recorded arrays of a :class:`~formation.engine.Trace` by field name."""
    names = ("time", "positions", "velocities", "acceleration", "leader_position",
             "leader_velocity", "mode", "error")
    arrays = {name: getattr(trace, name) for name in names}
    for name in ("filter_active", "filter_change", "filter_infeasibility", "barrier"):
        if getattr(trace, name, None) is not None:     # what the safety filter did, per step
            arrays[name] = getattr(trace, name)
    return arrays


def trajectory_csv(trace) -> str:
    """One row per observed step: time, leader position, each agent's position and velocity, error, mode."""
    import io

    import numpy as np

    steps, agents, dim = trace.positions.shape
    axes = "xyz"[:dim]
    columns = ["t"] + [f"leader_{a}" for a in axes]
    blocks = [trace.time[:, None], trace.leader_position]
    for agent in range(agents):
        columns += [f"agent{agent + 1}_{a}" for a in axes] + [f"agent{agent + 1}_v{a}" for a in axes]
        blocks += [trace.positions[:, agent, :], trace.velocities[:, agent, :]]
    columns += ["error", "mode"]
    blocks += [trace.error[:, None], trace.mode[:, None]]
    buffer = io.StringIO()
    np.savetxt(buffer, np.hstack(blocks), fmt="%.10g", delimiter=",", header=",".join(columns),
               comments="")
    return buffer.getvalue()


def write_plots(out: Path, scenario, trace, row: dict) -> None:
    """``paths.png`` (the paper's Figs. 1 and 5) and ``error.png`` (Fig. 4) of one run."""
    from formation.figures.run_figures import write_simulation_figures

    write_simulation_figures(out, scenario, trace, row)
