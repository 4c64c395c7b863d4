"""One design's whole analysis: equilibrium, poles, margins, settling prediction, plots.

:func:`analyse` runs every step and returns an :class:`Analysis`;
``Analysis.to_dict()`` is what ``formation analyze --json`` prints,
``Analysis.rows()`` its table. :func:`root_locus` sweeps one design variable;
:func:`plot_pole_map` and :func:`plot_root_locus` draw them (matplotlib's Agg
canvas, as :mod:`formation.figures.plotting`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from formation.output import format_number
from formation.analysis.closedloop import ClosedLoop
from formation.analysis.operating import AnalysisError, OperatingPoint, operating_point
from formation.analysis.equilibrium import EquilibriumResult, equilibrium, nearest_equilibrium, ring_balance_radius, solve
from formation.analysis.linearise import Linearisation, linearise, loop_margins, nonlinear_system
from formation.analysis.settling import SettlingPrediction, predict_settling


def linearize_check(loop: ClosedLoop, offsets: np.ndarray, lin: Linearisation,
                    eps: float = 1e-6) -> float:
    """Largest distance between the analytic poles and those of ``control.linearize`` of the ``nlsys``."""
    import control
    from scipy.optimize import linear_sum_assignment

    system = nonlinear_system(loop)
    internal = lin.internal_rest if loop.plant.stateful else None
    x0 = loop.pack(offsets, np.zeros_like(offsets), internal)
    numeric = control.linearize(system, x0, np.zeros(loop.size), eps=eps)
    kept = np.arange(len(x0)) if lin.kept is None else lin.kept
    theirs = np.linalg.eigvals(np.asarray(numeric.A)[np.ix_(kept, kept)])
    ours = lin.poles
    cost = np.abs(theirs[:, None] - ours[None, :])
    rows, cols = linear_sum_assignment(cost)
    return float(cost[rows, cols].max())


@dataclass
class Analysis:
    """Everything :func:`analyse` found for one design."""

    scenario: str
    design: dict
    point: OperatingPoint
    equilibrium: EquilibriumResult
    linearisation: Linearisation
    closed_form_radius: float | None
    linearize_difference: float | None
    margins: dict | None
    settling: SettlingPrediction | None
    warnings: list = field(default_factory=list)
    dynamics: str = ""
    """The scenario's dynamics plug-in and its parameters, as linearised."""

    @property
    def stable(self) -> bool:
        return self.linearisation.stable

    def to_dict(self) -> dict:
        lin, eq = self.linearisation, self.equilibrium
        slowest = lin.slowest
        poles = lin.poles
        out = {
            "scenario": self.scenario,
            "design": self.design,
            "mode": self.point.mode_name,
            "obstacle_distance": self.point.obstacle_distance,
            "leader_time": self.point.t,
            "stable": self.stable,
            "verdict": lin.verdict,
            "sampled_stable": lin.sampled_verdict == "stable",
            "sampled_verdict": lin.sampled_verdict,
            "sampled_spectral_radius": (float(np.max(np.abs(lin.sampled_poles)))
                                        if len(lin.sampled_poles) else 0.0),
            "equilibrium": eq.offsets.tolist(),
            "equilibrium_radius": eq.radius.tolist(),
            "closed_form_radius": self.closed_form_radius,
            "equilibrium_residual": eq.residual,
            "equilibrium_unique": eq.unique,
            "equilibrium_unique_stable": eq.unique_stable,
            "other_equilibria": [{"equilibrium": o["offsets"].tolist(),
                                  "radius": np.linalg.norm(o["offsets"], axis=1).tolist(),
                                  "verdict": o["verdict"], "starts": o["starts"]}
                                 for o in eq.others],
            "equilibrium_starts": {"tried": eq.starts, "reached": eq.reached, "failed": eq.failed},
            "symmetries": lin.symmetry_names,
            "poles": [[float(p.real), float(p.imag)] for p in poles],
            "damping": [m.damping for m in lin.modes],
            "natural_frequency": [m.natural_frequency for m in lin.modes],
            "pole_labels": [m.label for m in lin.modes],
            "slowest_mode": None if slowest is None else slowest.as_dict(),
            "slowest_decay_rate": lin.slowest_decay_rate,
            "slowest_time_constant": (1.0 / lin.slowest_decay_rate
                                      if lin.slowest_decay_rate > 0 else None),
            "jacobian": lin.sources,
            "dynamics": self.dynamics,
            "dynamics_jacobian": lin.dynamics_source,
            "internal_states": lin.internal_states,
            "dropped_internal_states": list(lin.dropped_internal),
            "linearize_max_pole_difference": self.linearize_difference,
            "margins": self.margins,
            "predicted_settling_time": None if self.settling is None else self.settling.predicted,
            "simulated_settling_time": None if self.settling is None else self.settling.simulated,
            "settling": None if self.settling is None else self.settling.as_dict(),
            "warnings": list(self.warnings),
        }
        return out

    def rows(self) -> list[tuple[str, str]]:
        """The human report: ``(label, value)`` rows."""
        num = format_number
        lin, eq = self.linearisation, self.equilibrium
        obstacle = ("dropped" if self.point.obstacle_distance is None
                    else f"frozen, leader {num(self.point.obstacle_distance, 'm')} from it "
                         f"(t = {num(self.point.t, 's')})")
        design = ", ".join(f"{k}={num(v)}" for k, v in self.design.items())
        radius = eq.radius
        rad = (num(float(radius[0]), "m") if np.allclose(radius, radius[0], rtol=1e-9)
               else ", ".join(num(float(r)) for r in radius) + " m")
        spectral = float(np.max(np.abs(lin.sampled_poles))) if len(lin.sampled_poles) else 0.0
        rows = [("scenario", self.scenario), ("design", design or "(none)"),
                ("mode", self.point.mode_name), ("obstacle", obstacle),
                ("verdict", f"{lin.verdict} (continuous); {lin.sampled_verdict} as sampled "
                            f"at dt = {num(lin.dt, 's')} (spectral radius "
                            f"{num(spectral)})"),
                ("equilibrium radius", rad + ("" if self.closed_form_radius is None else
                                              f" (closed form {num(self.closed_form_radius, 'm')})"))]
        for i, offset in enumerate(eq.offsets):
            rows.append((f"  agent {i + 1}", "(" + ", ".join(f"{c:.4f}" for c in offset) + ") m"))
        others = ", ".join(f"{o['verdict']} ({o['starts']} starts)" for o in eq.others)
        rows.append(("uniqueness", f"unique ({eq.starts} starts)" if eq.unique else
                     f"{len(eq.others)} other equilibria: {others}"))
        rows.append(("symmetries", ", ".join(lin.symmetry_names) or "none"))
        slowest = lin.slowest
        if slowest is not None:
            rows.append(("slowest mode", f"{_pole_text(slowest.pole)}  decay "
                                         f"{num(slowest.decay_rate, '1/s')}, damping "
                                         f"{num(slowest.damping)}"
                                         + (f" ({slowest.label})" if slowest.label else "")))
        shown = _distinct_modes(lin.modes)
        rows.append(("poles", f"{len(lin.modes)} (a complex pair on one row, ±; a repeated "
                              f"pole once, xN); pole  damping  wn (rad/s)  mode"))
        for m, count in shown:
            times = f" x{count}" if count > 1 else ""
            rows.append(("", f"{_pole_text(m.pole) + times:>28}  {m.damping:7.4f}  "
                             f"{m.natural_frequency:9.4g}  {m.label}"))
        if lin.internal_states or lin.dropped_internal:
            rows.append(("internal state", f"{len(lin.internal_states)} states of {self.dynamics} "
                                           f"in the linearisation"
                         + (f"; {len(lin.dropped_internal)} that nothing reads left out"
                            if lin.dropped_internal else "")))
        rows.append(("jacobian", ", ".join(f"{k}: {v}" for k, v in lin.sources.items())
                     + f"; dynamics {self.dynamics}: {lin.dynamics_source}"))
        if self.linearize_difference is not None:
            rows.append(("linearize check", f"poles of control.linearize(nlsys) within "
                                            f"{self.linearize_difference:.2e} of these"))
        if self.margins is not None:
            m = self.margins
            rows.append((f"margins at {m['channel']}",
                         f"gain {num(m['gain_margin'])}, phase {num(m['phase_margin'], 'deg')} "
                         f"at {num(m['gain_crossover_frequency'], 'rad/s')}, stability "
                         f"{num(m['stability_margin'])}"))
        s = self.settling
        if s is not None:
            if s.fade_time is None:
                rows.append(("settling", f"no prediction: {s.reason}"))
            else:
                rows.append(("obstacle faded", f"t = {num(s.fade_time, 's')} (every agent's obstacle "
                                               f"term < {num(s.fade_threshold, 'm/s^2')}; "
                                               f"{s.mode} gains then)"))
                rows.append(("remaining settling", f"linear {num(s.predicted, 's')}, nonlinear "
                                                   f"{num(s.simulated, 's')}"
                                                   + (f" (ratio {s.ratio:.3f})" if s.ratio else "")
                                                   + f"; the metric stopped the run after "
                                                     f"{num(s.simulated_stop, 's')}"))
                rows.append(("", f"saturated {100 * (s.saturated_fraction or 0):.1f}% of agent-steps "
                                 f"after the fade; linear peak command "
                                 f"{num(s.linear_peak_acceleration, 'm/s^2')} (limit "
                                 f"{num(s.acceleration_limit, 'm/s^2')})"))
        for warning in self.warnings:
            rows.append(("warning", warning))
        return rows


def _pole_text(pole: complex) -> str:
    if abs(pole.imag) < 1e-12:
        return f"{pole.real:.6g}"
    return f"{pole.real:.6g} ± {abs(pole.imag):.6g}j"


def _distinct_modes(modes, tolerance: float = 1e-9) -> list[tuple]:
    """``(mode, multiplicity)`` per distinct pole, a complex pair once (its upper member),
    slowest first; poles within ``tolerance`` (relative) of each other are one repeated pole."""
    upper = sorted((m for m in modes if m.pole.imag >= -1e-12),
                   key=lambda m: (m.pole.real, m.pole.imag), reverse=True)
    shown: list[list] = []
    for m in upper:
        if shown and abs(m.pole - shown[-1][0].pole) <= tolerance * max(1.0, abs(m.pole)):
            shown[-1][1] += 1
        else:
            shown.append([m, 1])
    return [(m, count) for m, count in shown]


def analyse(scenario, design=None, mode: str | None = None, obstacle_distance: float | None = None,
            starts: int = 8, seed: int = 0, settling: bool = True, margins: bool = True,
            check: bool = True, channel: tuple[int, int] = (0, 0)) -> Analysis:
    """Analyse one design of a scenario.

    Parameters
    ----------
    scenario : Scenario
    design : array_like (n,), optional
        Raw design vector; the scenario's initial point by default.
    mode : str, optional
        Gain mode; ``avoidance`` by default when the schedule has it.
    obstacle_distance : float, optional
        Keep the obstacles, frozen with the leader this far from the nearest
        (default: dropped).
    starts, seed
        Equilibrium starts (see :func:`~formation.analysis.equilibrium.equilibrium`).
    settling : bool
        Predict the remaining settling time (simulates the design twice).
    margins : bool
        Loop-at-a-time margins at ``channel`` (agent index, axis index).
    check : bool
        Compare the poles with ``control.linearize`` of the ``nlsys``.

    Raises
    ------
    AnalysisError, DesignError
    """
    x = scenario.design.as_batch(design)[0]
    point = operating_point(scenario, mode, obstacle_distance)
    loop = ClosedLoop(scenario, x, point)
    eq = equilibrium(loop, starts=starts, seed=seed)
    lin = linearise(loop, eq.offsets)
    warnings = []
    if not eq.unique_stable:
        warnings.append("several stable equilibria: the formation reached depends on where it starts")
    if eq.verdict != "stable":
        warnings.append("no stable equilibrium was found from the starts tried")
    radius = ring_balance_radius(loop, near=float(np.mean(eq.radius)))
    difference = linearize_check(loop, eq.offsets, lin) if check else None
    margin = loop_margins(lin, *channel) if margins else None
    prediction = None
    if settling and point.obstacle_distance is None:
        reference = {}

        def equilibrium_of(fade_loop, target):
            key = fade_loop.point.mode
            if key not in reference:
                reference[key] = (eq.offsets if key == point.mode
                                  else equilibrium(fade_loop, starts=starts, seed=seed).offsets)
            return nearest_equilibrium(fade_loop, reference[key], target)

        prediction = predict_settling(scenario, x, equilibrium_of, linearise)
        if prediction.reason:
            warnings.append(f"settling prediction: {prediction.reason}")
    names = scenario.design.names
    return Analysis(scenario.name, {n: float(v) for n, v in zip(names, x)}, point, eq, lin, radius,
                    difference, margin, prediction, warnings, dynamics_label(scenario.model.dynamics))


def dynamics_label(dynamics) -> str:
    """``double-integrator(integrator=zoh, drag=0)``: a dynamics plug-in and its parameters."""
    args = ", ".join(f"{k}={format_number(v) if isinstance(v, float) else v}"
                     for k, v in dynamics.get_params().items())
    return f"{dynamics.display_name()}({args})"


# -- root locus -------------------------------------------------------------------

def locus_variable(scenario, name: str, mode_index: int):
    """The design variable ``name`` and its index, checked to move the poles of ``mode_index``."""
    names = scenario.design.names
    if name not in names:
        from formation.suggest import suggest

        raise AnalysisError(f"--locus-gain: unknown design variable {name!r}{suggest(name, names)}; "
                            f"design variables: {', '.join(names)}")
    index = names.index(name)
    var = scenario.design.variables[index]
    target = var.target
    if target.component == "gains" and target.mode != mode_index:
        raise AnalysisError(f"--locus-gain: {name} sets a gain of mode "
                            f"{scenario.modes[target.mode]!r}, not of the analysed mode "
                            f"{scenario.modes[mode_index]!r}")
    if target.component != "gains" and not target.component.startswith("terms."):
        raise AnalysisError(f"--locus-gain: {name} sets {var.sets}, which no controller term reads "
                            f"(the linearisation does not depend on it)")
    return var, index


def root_locus(scenario, design=None, variable: str = "x1", mode: str | None = None,
               obstacle_distance: float | None = None, points: int = 41,
               values: np.ndarray | None = None) -> dict:
    """Poles over a sweep of one design variable (the others fixed).

    The equilibrium is followed by continuation (each value starts from the
    previous one's equilibrium). Values where none is found are skipped.

    Returns
    -------
    dict
        ``variable``, ``values`` (raw, the swept ones that worked), ``poles``
        (list of complex arrays), ``design`` (the base design).
    """
    x = scenario.design.as_batch(design)[0]
    point = operating_point(scenario, mode, obstacle_distance)
    var, index = locus_variable(scenario, variable, point.mode)
    if values is None:
        low, high = var.lower, var.upper
        if low <= 0.0 and high > 0.0:
            low = high * 1e-3
        values = np.linspace(low, high, points)
    values = np.asarray(values, dtype=np.float64)
    order = np.argsort(np.abs(values - x[index]))
    kept: dict[float, np.ndarray] = {}
    base_loop = ClosedLoop(scenario, x, point)
    base = equilibrium(base_loop).offsets
    previous: list[tuple[float, np.ndarray]] = []
    for k in order:
        value = values[k]
        xv = x.copy()
        xv[index] = value
        loop = ClosedLoop(scenario, xv, point)
        start = base if not previous else min(previous, key=lambda p: abs(p[0] - value))[1]
        offsets, _, _, ok = solve(loop, start)
        if not ok:
            continue
        previous.append((value, offsets))
        kept[float(value)] = linearise(loop, offsets).poles
    swept = sorted(kept)
    return {"variable": variable, "values": swept, "poles": [kept[v] for v in swept],
            "design": x, "label": var.label()}


# -- plots ------------------------------------------------------------------------

def _figure(size):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=size, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def plot_pole_map(analysis: Analysis):
    """Pole map of the linear closed loop; with a zoom on the slowest poles when they are far apart."""
    lin = analysis.linearisation
    poles = lin.poles
    labels = [m.label for m in lin.modes]
    symmetric = np.array([bool(lab) and not lab.endswith(" rate") for lab in labels])
    slowest = lin.slowest
    rate = abs(lin.slowest_decay_rate) if np.isfinite(lin.slowest_decay_rate) else 1.0
    rate = max(rate, 1e-6)
    fastest = float(np.max(np.abs(poles.real))) if len(poles) else 1.0
    zoom = fastest > 20.0 * rate
    fig = _figure((10.0, 4.2) if zoom else (6.0, 4.5))
    axes = fig.subplots(1, 2) if zoom else [fig.add_subplot()]
    for ax, zoomed in zip(axes, (False, True)):
        ax.axvline(0.0, color="0.6", lw=0.8)
        ax.axhline(0.0, color="0.6", lw=0.8)
        ax.scatter(poles[~symmetric].real, poles[~symmetric].imag, marker="x", color="C0",
                   label="poles")
        if symmetric.any():
            ax.scatter(poles[symmetric].real, poles[symmetric].imag, marker="o", facecolors="none",
                       edgecolors="C2", s=70, label="rotation mode (neutral, not an instability)")
        if slowest is not None:
            ax.scatter([slowest.pole.real], [slowest.pole.imag], marker="s", facecolors="none",
                       edgecolors="C3", s=90,
                       label=f"slowest: {_pole_text(slowest.pole)} (decay {slowest.decay_rate:.4g} 1/s)")
        ax.set_xlabel("real part (1/s)")
        ax.set_ylabel("imaginary part (rad/s)")
        ax.grid(True, alpha=0.3)
        if zoomed:
            span = 10.0 * rate
            near = poles[np.abs(poles.real) <= span]
            height = max(span * 0.5, float(np.max(np.abs(near.imag))) * 1.2 if len(near) else 0.0)
            ax.set_xlim(-span, 0.2 * span)
            ax.set_ylim(-height, height)
            ax.set_title("zoom on the slowest poles")
        else:
            where = ("obstacle dropped" if analysis.point.obstacle_distance is None
                     else f"obstacle at {analysis.point.obstacle_distance:g} m")
            ax.set_title(f"{analysis.scenario}: {analysis.point.mode_name} mode, {where}: "
                         f"{lin.verdict}", fontsize=10)
            ax.margins(x=0.08, y=0.15)
    handles, names = axes[0].get_legend_handles_labels()
    fig.legend(handles, names, loc="outside lower center", ncol=3, fontsize=8)
    return fig


def plot_root_locus(locus: dict, analysis: Analysis | None = None):
    """Poles over the sweep, coloured by the swept variable's raw value."""
    fig = _figure((7.0, 5.0))
    ax = fig.add_subplot()
    values = np.asarray(locus["values"])
    if len(values):
        rep = np.concatenate([np.full(len(p), v) for v, p in zip(values, locus["poles"])])
        pts = np.concatenate(locus["poles"])
        scale = max(1.0, float(np.max(np.abs(pts))))
        pts = np.where(np.abs(pts.imag) < 1e-9 * scale, pts.real + 0j, pts)   # rounding noise
        sc = ax.scatter(pts.real, pts.imag, c=rep, s=8, cmap="viridis")
        fig.colorbar(sc, ax=ax, label=locus["label"])
    if analysis is not None:
        poles = analysis.linearisation.poles
        ax.scatter(poles.real, poles.imag, marker="x", color="C3", label="this design")
        ax.legend(loc="best", fontsize=8)
    ax.axvline(0.0, color="0.6", lw=0.8)
    ax.axhline(0.0, color="0.6", lw=0.8)
    if len(values):
        reals = np.abs(pts.real)
        reals = reals[reals > 1e-9 * scale]
        if len(reals) and reals.max() > 50.0 * reals.min():
            thresh = 10.0 ** np.floor(np.log10(0.5 * reals.min()))
            ax.set_xscale("symlog", linthresh=float(thresh), linscale=0.5)
            top = 10.0 ** np.ceil(np.log10(reals.max()))
            decades = 10.0 ** np.arange(np.log10(thresh), np.log10(top) + 0.5)
            ax.set_xticks(np.concatenate([-decades[::-1], [0.0]]))
            ax.set_xticklabels([f"-{d:g}" for d in decades[::-1]] + ["0"])
            right = max(float(pts.real.max()), 0.0)
            ax.set_xlim(-1.2 * top, right + thresh)
        height = float(np.max(np.abs(pts.imag)))
        if height == 0.0:
            ax.set_ylim(-1.0, 1.0)
    ax.set_xlabel("real part (1/s)" + (", symmetric log scale" if ax.get_xscale() == "symlog" else ""))
    ax.set_ylabel("imaginary part (rad/s)")
    ax.set_title(f"root locus over {locus['variable']}")
    ax.grid(True, alpha=0.3)
    return fig


def plot_settling(prediction: SettlingPrediction, title: str = ""):
    """Settling error after the fade moment: the linear model against the simulation (log scale)."""
    fig = _figure((7.0, 4.0))
    ax = fig.add_subplot()
    curves = prediction.curves
    if curves:
        ax.semilogy(curves["nonlinear_time"], curves["nonlinear_error"], color="C0",
                    label="simulation (nonlinear, acceleration limit)")
        ax.semilogy(curves["time"], curves["linear_error"], color="C1", ls="--",
                    label="linear model from the same state")
        ax.axhline(prediction.tolerance, color="0.4", lw=0.8, ls=":", label="tolerance")
        for value, color in ((prediction.simulated, "C0"), (prediction.predicted, "C1")):
            if value is not None:
                ax.axvline(value, color=color, lw=0.8)
        end = 1.3 * max(prediction.simulated or 0.0, prediction.predicted or 0.0) + 5.0
        ax.set_xlim(0.0, end)
        shown = np.concatenate([curves["nonlinear_error"][curves["nonlinear_time"] <= end],
                                curves["linear_error"][curves["time"] <= end]])
        shown = shown[np.isfinite(shown) & (shown > 0)]
        if len(shown):
            ax.set_ylim(0.5 * min(shown.min(), prediction.tolerance), 2.0 * shown.max())
        ax.legend(loc="best", fontsize=8)
    ax.set_xlabel(f"time after the obstacle's influence faded (t = {prediction.fade_time:.4g} s), s")
    ax.set_ylabel("settling error (m/s)")
    ax.set_title(title or "remaining settling: linear prediction against simulation", fontsize=10)
    ax.grid(True, which="both", alpha=0.3)
    return fig
