"""``formation fly``: fly a design on RotorPy multirotors and report it beside the point mass."""

from __future__ import annotations

from pathlib import Path

import click

from formation.cli.common import (NumberList, echo_json, echo_table, format_number, load,
                                  scenario_argument, set_option)

HEADLINE = ("settling_time", "min_agent_distance", "min_obstacle_distance", "saturated_steps")
"""Metrics reported first, flown beside point mass, in this order."""


def _wind(ctx, param, value: str):
    from formation.flight.wind import parse_wind

    try:
        return parse_wind(value)
    except ValueError as exc:
        raise click.BadParameter(str(exc), ctx, param) from None


@click.command()
@scenario_argument
@click.option("--design", type=NumberList(), default=None,
              help="Raw design vector, comma-separated (default: the scenario's initial point).")
@click.option("--vehicle", type=click.Choice(["crazyflie", "hummingbird"]), default="hummingbird",
              show_default=True, help="RotorPy's parameter set of every agent.")
@click.option("--wind", default="none", show_default=True, callback=_wind,
              metavar="none|constant:VX,VY,VZ|dryden:MX,MY,MZ,SX,SY,SZ",
              help="Wind in m/s, world frame: steady, or Dryden turbulence (mean and intensity "
                   "per axis; needs torch). Acts through aerodynamics only.")
@click.option("--aero/--no-aero", default=True, show_default=True,
              help="RotorPy's aerodynamic wrenches (parasitic and rotor drag, inflow, lift).")
@click.option("--attitude-gain-scale", type=click.FloatRange(min=0.0, min_open=True, max=1e3),
              default=1.0, show_default=True, metavar="K",
              help="Attitude loop K times faster: SE3 gains kp_att*K^2, kd_att*K.")
@click.option("--motor-speedup", type=click.FloatRange(min=0.0, min_open=True, max=1e3), default=1.0,
              show_default=True, metavar="M",
              help="Motors M times faster (RotorPy's tau_m / M): a fast attitude loop needs both.")
@click.option("--inertia-scale", type=click.FloatRange(min=0.0, min_open=True, max=1e3), default=1.0,
              show_default=True, metavar="S",
              help="Moments of inertia times S: 1/K^2 keeps a K-times faster attitude loop "
                   "within the motors' authority.")
@click.option("--position-gain-scale", type=click.FloatRange(min=0.0, min_open=True, max=1e3),
              default=1.0, show_default=True, metavar="P",
              help="SE3 position and velocity gains kp_pos*P^2, kd_pos*P.")
@click.option("--inner-rate", type=click.FloatRange(min=0.0, min_open=True, max=1e5), default=100.0,
              show_default=True, metavar="HZ",
              help="Rate of each vehicle's SE3 controller; must divide the scenario's dt.")
@click.option("--altitude", type=click.FloatRange(min=0.0, min_open=True, max=1e4), default=10.0,
              show_default=True, metavar="M", help="Altitude held by a 2-D scenario's vehicles.")
@click.option("--drag-feedforward/--no-drag-feedforward", default=True, show_default=True,
              help="Each vehicle cancels its own modelled drag at its ground velocity (it does "
                   "not know the wind); the formation's bound then limits the formation "
                   "command only.")
@click.option("--disturbance-observer", type=click.FloatRange(min=0.0, max=1e3), default=0.0,
              show_default=True, metavar="T",
              help="Each vehicle also cancels what its model misses (wind, model error), "
                   "estimated from its measured acceleration and low-passed with time constant "
                   "T seconds; 0 for none.")
@click.option("--draws", type=click.IntRange(min=1, max=100_000), default=None, metavar="K",
              help="Fly K draws of the scenario's uncertainty section (the draws formation "
                   "evaluate simulates) instead of the nominal scenario; prints each draw and "
                   "the failures.")
@click.option("--draw-seed", type=click.IntRange(min=0), default=None, metavar="SEED",
              help="Seed of --draws (default: the section's).")
@click.option("--jobs", type=click.IntRange(min=1, max=256), default=1, show_default=True,
              metavar="J", help="Processes flying --draws at once.")
@set_option
@click.option("--json", "as_json", is_flag=True, help="Print the result as one JSON object.")
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), default=None,
              metavar="DIR", help="Write result, flown trajectory, scenario and plots to DIR.")
def fly(scenario, design, vehicle, wind, aero, attitude_gain_scale, motor_speedup, inertia_scale,
        position_gain_scale, inner_rate, altitude, drag_feedforward, disturbance_observer, draws, draw_seed, jobs,
        overrides, as_json, out):
    """Fly a design of SCENARIO on RotorPy multirotors, one vehicle per agent.

    The scenario's formation controller (the numpy engine's terms, schedule,
    filter and limits) runs at the scenario's dt on the vehicles' measured
    states; each vehicle tracks its held acceleration command with RotorPy's
    SE3 controller at --inner-rate, altitude held. The flown run is judged by
    the scenario's own checks and metrics and printed beside the point mass
    (formation simulate) of the same design. --out writes the run directory
    of formation simulate --out (the flown trajectory), readable by
    formation report.

    A vehicle step costs milliseconds of Python: a flight that never settles
    runs to the scenario's horizon (the paper's 3000 s is hours), so cap it,
    e.g. --set time.horizon=120. Needs the flight extra: pip install
    "formation-toolkit[flight]".

    \b
    Examples:
      formation fly paper --design 91.9202,1.5019,82.4238,14.4036,34.2422,409.643 --vehicle crazyflie
      formation fly paper --design 24.0777,0.0021,66.2946,16.8299,22.0434,50.8013 \\
        --no-aero --attitude-gain-scale 3 --inertia-scale 0.1111 --position-gain-scale 3 --out runs/fly
      formation fly paper --wind constant:3,0,0 --json
      formation fly paper-lag --draws 16 --draw-seed 7 --jobs 2 --set time.horizon=90
    """
    from formation.flight import fly as fly_design
    from formation.flight.errors import FlightError, require_rotorpy
    from formation.flight.fleet import FlightSettings, inner_steps

    require_rotorpy()
    loaded = load(scenario, overrides)
    try:
        inner_steps(loaded.model.dt, inner_rate)
    except FlightError as exc:
        raise click.BadParameter(str(exc).partition(": ")[2], param_hint="'--inner-rate'") from None
    settings = FlightSettings(vehicle, wind, aero=aero, attitude_gain_scale=attitude_gain_scale,
                              inner_rate=inner_rate, motor_speedup=motor_speedup,
                              inertia_scale=inertia_scale, position_gain_scale=position_gain_scale,
                              altitude=altitude, drag_feedforward=drag_feedforward,
                              disturbance_observer=disturbance_observer)
    if draws is None and (draw_seed is not None or jobs != 1):
        raise click.BadParameter("only with --draws K (each flight takes minutes: say how many)",
                                 param_hint="'--draw-seed'" if draw_seed is not None else "'--jobs'")
    if draws is not None:
        _fly_draws(loaded, design, settings, draws, draw_seed, jobs, as_json, out)
        return
    result = fly_design(loaded, design, settings, record=out is not None)
    row = {"scenario": loaded.name, **result.row(0)}
    if out is not None:
        from formation.cli.run_files import write_run

        write_run(out, loaded, result.flown, row, command="formation fly")
    if as_json:
        echo_json(row)
    else:
        echo_table(summary_rows(loaded, row, result.flown.units, out))


def _fly_draws(loaded, design, settings, draws, seed, jobs, as_json, out) -> None:
    """``--draws``: every draw flown; a line per draw and the summary (or JSON; ``out/flights.json``)."""
    from formation.flight.draws import fly_draws
    from formation.output import write_json

    flown = fly_draws(loaded, design, settings, draws, seed, jobs)
    document = {"scenario": loaded.name, "flight": flown.rows[0]["flight"] if flown.rows else None,
                "summary": flown.summary(), "draws": [
                    {"draw": k, "values": values, **row}
                    for k, (values, row) in enumerate(zip(flown.values, flown.rows))]}
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        write_json(out / "flights.json", document)
    if as_json:
        echo_json(document)
        return
    for k, row in enumerate(flown.rows):
        point_mass = row["point_mass"]
        click.echo(f"draw {k:3d}  {_outcome(row):28s} settling {format_number(row['settling_time'], 's')}"
                   f" ({format_number(point_mass['settling_time'], 's')} point mass), closest pair "
                   f"{format_number(row['min_agent_distance'], 'm')}, clearance "
                   f"{format_number(row['min_obstacle_distance'], 'm')}")
    summary = flown.summary()
    for key, label in (("flown", "flown"), ("point_mass", "point mass")):
        part = summary[key]
        click.echo(f"{label}: {part['failures']} of {summary['draws']} failed; settling mean "
                   f"{format_number(part['mean_settling_time'], 's')}, worst "
                   f"{format_number(part['worst_settling_time'], 's')}; closest pair "
                   f"{format_number(part['min_agent_distance'], 'm')}, clearance "
                   f"{format_number(part['min_obstacle_distance'], 'm')}")
    if out is not None:
        click.echo(f"written {out / 'flights.json'}")


def summary_rows(scenario, row: dict, units: dict[str, str], out: Path | None) -> list[tuple[str, str]]:
    """The human report: ``(label, value)`` rows, each metric flown beside point mass.

    Parameters
    ----------
    scenario : Scenario
    row : dict
        :meth:`FlightResult.row`, with ``scenario``.
    units : dict of str to str
    out : Path or None
    """
    flight, point_mass = row["flight"], row["point_mass"]
    design = ", ".join(f"{name}={format_number(value)}"
                       for name, value in zip(scenario.design.names, row["design"]))
    rows = [("scenario", scenario.name), ("design", design or "(none)"),
            ("vehicle", f"{flight['vehicle']}, aero {'on' if flight['aero'] else 'off'}, wind "
                        f"{flight['wind']}, attitude gains x{format_number(flight['attitude_gain_scale'])}"
                        f", motors x{format_number(flight['motor_speedup'])}"
                        f", inertia x{format_number(flight['inertia_scale'])}"
                        f", position gains x{format_number(flight['position_gain_scale'])}"
                        f", {format_number(flight['inner_rate'], 'Hz')}"
                        f", drag feedforward {'on' if flight['drag_feedforward'] else 'off'}"
                        f", disturbance observer "
                        f"{format_number(flight['disturbance_observer'], 's') if flight['disturbance_observer'] else 'off'}"),
            ("", "flown  |  point mass"),
            ("outcome", f"{_outcome(row)}  |  {_outcome(point_mass)}")]
    names = [m for m in HEADLINE if m in units] + [m for m in units if m not in HEADLINE]
    rows += [(name.replace("_", " "), f"{format_number(row[name], units[name])}  |  "
                                      f"{format_number(point_mass[name], units[name])}")
             for name in names]
    rows.append(("simulated", f"{row['steps']} steps  |  {point_mass['steps']} steps"))
    if flight["peak_altitude_error"] is not None:
        rows.append(("peak altitude error", format_number(flight["peak_altitude_error"], "m")))
    rows.append(("flight wall time", format_number(flight["wall_time"], "s")))
    if out is not None:
        rows.append(("written", f"{out}"))
    return rows


def _outcome(row: dict) -> str:
    if not row["feasible"]:
        return f"failed: {row['failure']}"
    return "settled" if row["settled"] else "not settled"
