"""The potential an agent sees around the obstacle and the formation (the paper's Fig. 2).

The built-in position terms are gradients of closed-form potentials, with the
command ``u = -grad U``:

=============================  ==============================================================
term                           potential ``U(p)`` of one agent at ``p``
=============================  ==============================================================
obstacle-power-repulsion       ``k R^p d^(1-p) / (p - 1)``, ``-k R ln d`` for ``p = 1``;
                               ``d`` from the centre (or the surface), ``R`` the reach
leader-ring-spring             ``k (|p - r_vl| - d0)^2 / 2``
inverse-distance-repulsion     ``-k sum_j ln |p - r_j|``
unit-vector-repulsion          ``-k sum_j |p - r_j|``
=============================  ==============================================================

Velocity terms (consensus, velocity match) have no potential and are left
out, as is any third-party term (named in the figure). The other agents and
the leader sit where a recorded run had them at the chosen time, and the
gains are those of the mode active then.
"""

from __future__ import annotations

from typing import Sequence

from formation.figures.canvas import (LEADER_COLOR, agent_style, index_at, new_figure, obstacle_center,
                     obstacle_radius)

POTENTIALS = ("obstacle-power-repulsion", "leader-ring-spring", "inverse-distance-repulsion",
              "unit-vector-repulsion")
"""Terms with a closed-form potential, by entry-point name."""


def obstacle_potential(distance, gain: float, reach: float, power: float):
    """``U`` of the obstacle term at ``distance`` (any shape) from the obstacle's core, m^2/s^2."""
    import numpy as np

    distance = np.asarray(distance, dtype=float)
    if abs(power - 1.0) < 1e-12:
        return -gain * reach * np.log(distance)
    return gain * reach**power * distance ** (1.0 - power) / (power - 1.0)


def field_values(scenario, design, trace, time: float, agent: int, grid):
    """The potential agent ``agent`` (0-based) sees on ``grid`` at ``time`` of ``trace``.

    Parameters
    ----------
    scenario : Scenario
    design : ndarray, shape (n_design,)
        The raw design simulated (its gains are used).
    trace : Trace
        The recorded run: the leader's and the other agents' positions.
    time : float
        s.
    agent : int
    grid : tuple of ndarray, each shape (M, N)
        x and y of the points, m.

    Returns
    -------
    potential : ndarray, shape (M, N)
        m^2/s^2; ``nan`` inside obstacles.
    used, skipped : list of str
        Term ids drawn, and term ids without a potential.
    mode : str
    """
    import numpy as np

    params = scenario.candidate_params(np.asarray(design, dtype=float)[None, :])
    i = index_at(trace, time)
    at = float(trace.time[i])
    round_obstacles = [(obstacle_center(o, at), float(o.radius_of(
        o.tunable_values(params.for_component(f"obstacles[{k}]"), 1), 1)[0]))
        for k, o in enumerate(scenario.model.obstacles)]
    mode = int(trace.mode[i])
    x, y = grid
    points = np.stack([x, y], axis=-1)                                   # (M, N, 2)
    leader = trace.leader_position[i, :2]
    others = [trace.positions[i, j, :2] for j in range(trace.positions.shape[1]) if j != agent]
    total = np.zeros(x.shape)
    used, skipped = [], []
    for term_id, term in scenario.model.terms.items():
        kind = getattr(term, "name", "")
        gains = params.gains.get(term_id, {})
        if kind not in POTENTIALS:
            if any(p.role == "gain" for p in term.params) and "velocity" not in kind:
                skipped.append(term_id)
            continue
        gain = float(gains["gain"][0, mode])
        if kind == "obstacle-power-repulsion":
            reach = float(params.components[f"terms.{term_id}"].get("reach", [term.reach])[0])
            for center, radius in round_obstacles:
                if center is None:
                    continue     # a geometry without a centre: no closed-form potential here
                d = np.linalg.norm(points - center, axis=-1)
                if term.measure == "surface":
                    d = d - radius
                with np.errstate(divide="ignore", invalid="ignore"):
                    total += obstacle_potential(np.maximum(d, 1e-9), gain, reach, float(term.power))
        elif kind == "leader-ring-spring":
            r = np.linalg.norm(points - leader, axis=-1)
            total += 0.5 * gain * (r - float(term.ring_radius)) ** 2
        elif kind == "inverse-distance-repulsion":
            for other in others:
                total -= gain * np.log(np.maximum(np.linalg.norm(points - other, axis=-1), 1e-9))
        else:
            for other in others:
                total -= gain * np.linalg.norm(points - other, axis=-1)
        used.append(term_id)
    for center, radius in round_obstacles:
        if center is not None:
            total[np.linalg.norm(points - center, axis=-1) < radius] = np.nan
    return total, used, skipped, scenario.modes[mode] if mode < len(scenario.modes) else str(mode)


def plot_field(scenario, design, trace, time: float, agent: int = 0,
               compare_powers: Sequence[float] = (1.0,), half_width: float | None = None):
    """Map of the potential agent ``agent`` sees at ``time``, and the obstacle term's radial profile.

    Parameters
    ----------
    scenario : Scenario
    design : ndarray, shape (n_design,)
    trace : Trace
        A recorded run of ``design``.
    time : float
        s; the leader and the other agents are where the run had them.
    agent : int
        0-based.
    compare_powers : sequence of float
        Exponents drawn beside the scenario's in the profile (the paper compares 1 and 4).
    half_width : float, optional
        Half the side of the mapped square, m; default: the obstacle and the formation with a margin.

    Returns
    -------
    matplotlib.figure.Figure
        ``axes[0]`` the map (with its colour bar), ``axes[1]`` the profile.
    """
    import numpy as np
    from matplotlib.colors import SymLogNorm
    from matplotlib.patches import Circle

    i = index_at(trace, time)
    leader = trace.leader_position[i, :2]
    swarm = trace.positions[i, :, :2]
    rounds = [(obstacle_center(o, float(trace.time[i])), obstacle_radius(trace, k, o))
              for k, o in enumerate(scenario.model.obstacles)]
    rounds = [(c, r) for c, r in rounds if c is not None]        # (centre at this time, radius)
    anchors = [leader, *swarm] + [c for c, _ in rounds]
    middle = np.mean(np.array(anchors), axis=0)
    if half_width is None:
        spread = max(float(np.max(np.abs(np.array(anchors) - middle))), 1.0)
        radius = max((r for _, r in rounds), default=0.0)
        half_width = 1.25 * (spread + radius)
    axis = np.linspace(-half_width, half_width, 301)
    x, y = np.meshgrid(middle[0] + axis, middle[1] + axis)
    potential, used, skipped, mode = field_values(scenario, design, trace, time, agent, (x, y))
    fig = new_figure((12.5, 5.6))
    world, profile = fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2)
    finite = potential[np.isfinite(potential)]
    low, high = np.percentile(finite, [1, 99]) if finite.size else (0.0, 1.0)
    shift = potential - low                                                # >= 0 over most of the map
    norm = SymLogNorm(linthresh=max((high - low) * 1e-3, 1e-9), vmin=0.0, vmax=max(high - low, 1e-9))
    image = world.pcolormesh(x, y, np.clip(shift, 0.0, high - low), norm=norm, cmap="viridis",
                             shading="auto", rasterized=True)
    world.contour(x, y, np.clip(shift, 0.0, high - low), levels=12, colors="white", linewidths=0.5,
                  alpha=0.6, norm=norm)
    fig.colorbar(image, ax=world, label=f"U - {low:.3g} [m^2/s^2] (symmetric log scale)")
    for center, radius in rounds:
        world.add_patch(Circle(tuple(center), radius, facecolor="0.6", edgecolor="0.2",
                               label="obstacle"))
    world.plot(*leader, "o", color=LEADER_COLOR, markersize=8, markeredgecolor="white", label="virtual leader")
    for j in range(swarm.shape[0]):
        style = agent_style(j)
        world.plot(*swarm[j], style["marker"], color=style["color"], markersize=9 if j == agent else 7,
                   markeredgecolor="white" if j != agent else "black",
                   label=f"agent {j + 1}" + (" (sees this field)" if j == agent else ""))
    world.set(xlabel="x [m]", ylabel="y [m]", xlim=(x.min(), x.max()), ylim=(y.min(), y.max()),
              title=f"potential agent {agent + 1} sees at t = {trace.time[i]:.1f} s ({mode} gains)")
    world.set_aspect("equal")
    world.legend(loc="upper left", fontsize="x-small")
    note = f"terms: {', '.join(used) or 'none'}"
    if skipped:
        note += f"; no potential known for: {', '.join(skipped)}"
    world.text(0.01, 0.01, note + "; velocity terms have none", transform=world.transAxes,
               fontsize="x-small", color="white", va="bottom")
    _draw_profile(profile, scenario, compare_powers)
    fig.suptitle(f"{scenario.name}: artificial potential field")
    return fig


def _draw_profile(ax, scenario, compare_powers) -> None:
    """The obstacle term's push ``(R / d)^p`` (1 at the reach) against distance, per exponent."""
    import numpy as np

    terms = [t for t in scenario.model.terms.values() if getattr(t, "name", "") == "obstacle-power-repulsion"]
    radius = max((o.radius for o in scenario.model.obstacles), default=1.0)
    reach = float(terms[0].reach) if terms else 1.5 * radius
    own = float(terms[0].power) if terms else 4.0
    distance = np.linspace(0.5 * radius, 4.0 * reach, 400)
    powers = [own] + [p for p in compare_powers if abs(p - own) > 1e-12]
    for k, power in enumerate(powers):
        label = f"(R/d)^{power:g}" + (" - this scenario" if k == 0 else "")
        ax.plot(distance, (reach / distance) ** power, linewidth=2.0 if k == 0 else 1.3, label=label)
    ax.axvline(radius, color="0.3", linestyle="-", linewidth=1.0, label=f"obstacle surface ({radius:g} m)")
    ax.axvline(reach, color="0.3", linestyle="--", linewidth=1.0, label=f"reach R ({reach:g} m)")
    ax.set_yscale("log")
    ax.set(xlabel="distance d from the obstacle's centre [m]", ylabel="push / gain [-]",
           title="obstacle term: push (the potential's slope) per unit gain (Fig. 2)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize="small", loc="upper right")
