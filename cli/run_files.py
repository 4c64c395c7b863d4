"""The files of a single-run directory (``--out DIR`` of ``formation simulate`` and ``formation fly``).

A helper shared by the commands: ``formation report DIR`` reads what :func:`write_run` writes.
"""

from __future__ import annotations

from pathlib import Path

RUN_FILES = ("result.json", "trajectory.npz", "trajectory.csv", "scenario.yaml", "paths.png",
             "error.png")
"""What ``--out DIR`` writes (and ``filter.png`` for a scenario with a safety filter)."""


def write_run(out: Path, scenario, result, row: dict, command: str = "formation simulate") -> None:
    """Write every file of :data:`RUN_FILES` into ``out`` (created if missing), atomically each.

    Parameters
    ----------
    out : Path
    scenario : Scenario
    result : SimulationResult
        Simulated with ``record=True``.
    row : dict
        The JSON object of the run.
    command : str
        What produced the run, named in ``scenario.yaml``'s header.
    """
    import yaml

    from formation import output

    out.mkdir(parents=True, exist_ok=True)
    trace = result.traces[0]
    output.write_json(out / "result.json", row)
    output.write_npz(out / "trajectory.npz", **trace_arrays(trace))
    output.write_text(out / "trajectory.csv", trajectory_csv(trace))
    header = (f"# {scenario.name} from {scenario.source}, with the design simulated by "
              f"'{command}' as its initial point\n")
    output.write_text(out / "scenario.yaml",
                      header + yaml.safe_dump(scenario.with_design(row["design"]), sort_keys=False))
    write_plots(out, scenario, trace, row)


def trace_arrays(trace) -> dict:
    """The recorded arrays of a :class:`~formation.engine.numpy_engine.Trace` by field name."""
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
