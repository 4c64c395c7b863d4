"""The formation equilibrium in the leader's frame.

Relative positions ``rho`` (agents minus leader) at which, with zero relative
velocity, the scenario's dynamics under the summed command keep every agent
moving with the leader (``d w / dt = 0``; without drag: every agent's summed
command is zero). Found with :func:`scipy.optimize.least_squares` (the
residual's Jacobian from the terms' and the dynamics' analytic derivatives
where they have them) from the scenario's initial formation, then from
several other starts to say whether the equilibrium is unique up to the
formation's symmetries.

Closed form for the paper's model (1/r repulsion ``k_ria``, ring spring
``k_rvl`` with rest radius ``d0``): for ``A`` agents evenly on a circle of
radius ``R`` round the leader, the repulsion on agent ``i`` from agent ``j``
at angle ``phi`` apart is ``(r_i - r_j) / |r_i - r_j|^2`` with
``|r_i - r_j|^2 = 2 R^2 (1 - cos phi)`` and radial component
``(r_i - r_j) . e_i = R (1 - cos phi)``: every pair pushes radially by
exactly ``1 / (2R)``, and the tangential parts cancel. So the push is
``k_ria (A - 1) / (2R)`` outwards (for the square: ``k_ria * 3 / (2R)``;
the adjacent pair contributes ``2 * 1/(2R)``, the opposite agent at ``2R``
gives ``2R / (2R)^2 = 1/(2R)``), and the balance with the spring
``k_rvl (R - d0)`` is ``R^2 - d0 R - (A - 1) k_ria / (2 k_rvl) = 0``::

    R = (d0 + sqrt(d0^2 + 2 (A - 1) k_ria / k_rvl)) / 2

The analysis does not know the paper's terms: each term that has such a
closed form says so through
:meth:`~formation.interfaces.ControllerTerm.ring_acceleration` (its radial
push on a regular ring), and :func:`ring_balance_radius` finds where the
pushes balance. :func:`ring_radius` is the paper's case written out.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from formation.analysis.closedloop import ClosedLoop
from formation.analysis.operating import AnalysisError, initial_offsets
from formation.analysis.symmetry import align, shape_signature, symmetries


BOUND = 1e4
"""An equilibrium lies within this many times the start's size of the leader."""


def ring_radius(k_ria: float, k_rvl: float, d0: float, agents: int) -> float:
    """Closed-form radius of the regular-polygon equilibrium of the paper's model, m.

    Parameters
    ----------
    k_ria : float
        1/r repulsion gain, m^2/s^2.
    k_rvl : float
        Ring-spring stiffness, 1/s^2 (> 0).
    d0 : float
        Ring rest radius, m.
    agents : int
    """
    return 0.5 * (d0 + np.sqrt(d0**2 + 2.0 * (agents - 1) * k_ria / k_rvl))


def ring_push(loop: ClosedLoop, radius: float) -> float | None:
    """The terms' summed outward push on a regular ring of ``radius`` (m/s^2), or ``None``.

    ``None`` when a term has no :meth:`~formation.interfaces.ControllerTerm.ring_acceleration`.
    Design 0 of ``loop``, its mode.
    """
    params = loop.params_for(1)
    mode = np.full(loop.batch, loop.point.mode)
    radii = np.full(loop.batch, float(radius))
    total = 0.0
    for term_id, term in loop.model.terms.items():
        push = term.ring_acceleration(radii, loop.agents, loop.term_params(params, term_id, mode))
        if push is None:
            return None
        total += float(np.asarray(push, dtype=np.float64)[0])
    return total


def ring_balance_radius(loop: ClosedLoop, near: float | None = None) -> float | None:
    """The closed-form ring radius: where the terms' ring pushes balance, m, or ``None``.

    It applies when every term provides
    :meth:`~formation.interfaces.ControllerTerm.ring_acceleration`, the
    obstacles are dropped, and the scenario's dynamics hold an agent moving
    with the leader without any command (no drag against a moving leader).
    The balance is bracketed on a logarithmic grid from 1e-6 to 1e6 m and
    polished with :func:`scipy.optimize.brentq`; of several roots, the one
    nearest ``near`` (else the smallest).
    """
    from scipy.optimize import brentq

    if loop.point.obstacles or loop.agents < 2 or loop.dim < 2:
        return None
    if ring_push(loop, 1.0) is None or not _rests_without_command(loop):
        return None
    grid = np.logspace(-6, 6, 241)
    values = np.array([ring_push(loop, r) for r in grid])
    roots = []
    for k in np.flatnonzero(np.sign(values[:-1]) * np.sign(values[1:]) < 0):
        roots.append(brentq(lambda r: ring_push(loop, r), grid[k], grid[k + 1], xtol=1e-300,
                            rtol=4 * np.finfo(float).eps))
    roots += [float(r) for r, v in zip(grid, values) if v == 0.0]
    if not roots:
        return None
    return float(min(roots, key=lambda r: abs(r - near)) if near is not None else min(roots))


def _rests_without_command(loop: ClosedLoop) -> bool:
    """Zero command keeps an agent moving with the leader (``d rho/dt = d w/dt = 0`` at rest),
    for every design (a design may set the dynamics' drag)."""
    rho = np.ones((loop.batch, loop.agents, loop.dim))
    zero = np.zeros_like(rho)
    drift, rate = loop.plant.derivative(rho, zero, zero)
    scale = max(1.0, float(np.max(np.abs(loop.point.leader_velocity))))
    return bool(np.max(np.abs(drift)) <= 1e-12 * scale and np.max(np.abs(rate)) <= 1e-12 * scale)


# -- solving --------------------------------------------------------------------

@dataclass
class EquilibriumResult:
    """An equilibrium of one design.

    Attributes
    ----------
    offsets : ndarray, shape (A, D)
        Agents' positions relative to the leader, m.
    residual : float
        Largest agent command left, m/s^2.
    scale : float
        Largest single term's command there, m/s^2 (what the residual is small against).
    symmetry_names : list of str
        Continuous symmetries of the equilibrium (``rotation xy``...).
    others : list of dict
        Distinct equilibria reached from other starts: ``offsets``, ``starts``
        (how many starts reached it), ``signature``, ``verdict`` (of its
        linearisation: ``stable``, ``marginal``, ``unstable``).
    starts : int
        Starts tried.
    reached : int
        Starts that converged to the primary equilibrium (up to symmetry and relabelling).
    failed : int
        Starts that did not converge.
    verdict : str
        The primary equilibrium's linear stability.
    """

    offsets: np.ndarray
    residual: float
    scale: float
    symmetry_names: list = field(default_factory=list)
    others: list = field(default_factory=list)
    starts: int = 1
    reached: int = 1
    failed: int = 0
    verdict: str = ""

    @property
    def unique_stable(self) -> bool:
        """No other *stable* equilibrium was found (the others, if any, are saddles)."""
        return not any(o["verdict"] == "stable" for o in self.others)

    @property
    def radius(self) -> np.ndarray:
        """Each agent's distance from the leader, m."""
        return np.linalg.norm(self.offsets, axis=1)

    @property
    def unique(self) -> bool:
        """No other equilibrium was found from the starts tried."""
        return not self.others


def rest_error(loop: ClosedLoop, rho: np.ndarray) -> float:
    """Largest agent drift ``|d rho / dt|`` at rest at ``rho`` (A, D), m/s."""
    drift = loop.rest_drift(rho[None, None])
    return float(np.max(np.linalg.norm(drift, axis=-1)))


def _check_at_rest(loop: ClosedLoop, offsets: np.ndarray, tol: float) -> None:
    """Raise ``AnalysisError`` unless agents at ``offsets`` (A, D) really rest in the leader's frame.

    Their positions must follow their velocities (no drift), and the command
    that holds them there must pass the limits unclipped.
    """
    drift = rest_error(loop, offsets)
    name = loop.model.dynamics.display_name()
    if drift > tol * max(1.0, float(np.max(np.abs(loop.point.leader_velocity)))):
        raise AnalysisError(f"dynamics {name}: agents at rest in the leader's frame drift "
                            f"(d rho/dt = {drift:.3g} m/s); the analysis needs positions that "
                            f"follow the velocities")
    rho, w = offsets[None, None], np.zeros((1, 1) + offsets.shape)
    command = loop.acceleration(rho, w)
    clipped = float(np.max(np.linalg.norm(loop.acceleration(rho, w, limited=True) - command,
                                          axis=-1)))
    held = float(np.max(np.linalg.norm(command, axis=-1)))
    if clipped > tol * max(1.0, held):
        raise AnalysisError(f"no equilibrium within the limits: moving with the leader against "
                            f"the dynamics of {name} needs a command of {held:.4g} m/s^2, which "
                            f"the limits clip")
    if loop.plant.stateful:
        rho, w = offsets[None], np.zeros((1,) + offsets.shape)
        command = loop.acceleration(rho[:, None], w[:, None], limited=True)[:, 0]
        internal = loop.plant.rest_internal(rho, w, command)
        _, _, rate = loop.plant.full_derivative(rho, w, internal, command)
        moving = float(np.max(np.abs(rate))) if rate.size else 0.0
        if not np.isfinite(moving) or moving > tol * max(1.0, float(np.max(np.abs(internal),
                                                                            initial=0.0))):
            raise AnalysisError(f"dynamics {name}: its steady_internal() is not at rest under the "
                                f"equilibrium's command (d internal/dt = {moving:.3g}); the "
                                f"analysis linearises round a rest state")


def _residual_scale(loop: ClosedLoop, rho: np.ndarray) -> float:
    ctx = loop.context(rho[None], np.zeros_like(rho)[None])
    terms = loop.term_accelerations(ctx)
    return max([float(np.max(np.linalg.norm(a, axis=-1))) for a in terms.values()] + [0.0])


def solve(loop: ClosedLoop, start: np.ndarray, design: int = 0, tol: float = 1e-9):
    """Polish one start (A, D) to an equilibrium of design ``design``.

    Returns ``(offsets, residual, scale, converged)``.
    """
    from scipy.optimize import least_squares

    single = loop if loop.batch == 1 else ClosedLoop(loop.scenario, loop.design[design], loop.point)
    shape = start.shape
    n = single.size

    def fun(x):
        return single.rest_residual(x.reshape((1, 1) + shape)).ravel()

    def jac(x):
        return single.rest_stiffness(x.reshape((1,) + shape))[0][n:]

    x0 = np.asarray(start, dtype=np.float64).ravel()
    if not np.all(np.isfinite(fun(x0))):
        return start, np.inf, np.nan, False
    with np.errstate(all="ignore"):
        try:
            sol = least_squares(fun, x0, jac=jac, method="lm", xtol=1e-15, ftol=1e-15, gtol=1e-15,
                                max_nfev=400)
            x = sol.x
        except (ValueError, np.linalg.LinAlgError):
            return start, np.inf, np.nan, False
        for _ in range(3):           # Gauss-Newton polish (minimum-norm steps: symmetric directions)
            f = fun(x)
            if not np.all(np.isfinite(f)):
                break
            step = np.linalg.lstsq(jac(x), -f, rcond=1e-12)[0]
            if np.linalg.norm(fun(x + step)) < np.linalg.norm(f):
                x = x + step
    offsets = x.reshape(shape)
    f = fun(x).reshape(shape)
    residual = float(np.max(np.linalg.norm(f, axis=-1))) if np.all(np.isfinite(f)) else np.inf
    scale = _residual_scale(single, offsets)
    # small against the terms' commands both there and at the start (a formation that spreads
    # out without bound has vanishing commands but is no equilibrium), and not run off
    floor = max(scale, _residual_scale(single, np.asarray(start, dtype=np.float64)), 1e-12)
    size = max(float(np.max(np.abs(start))), 1.0)
    converged = bool(np.isfinite(residual) and residual <= tol * floor
                     and float(np.max(np.abs(offsets))) <= BOUND * size)
    return offsets, residual, scale, converged


def _starts(base: np.ndarray, count: int, seed: int) -> list[np.ndarray]:
    """The initial formation, rotated, scaled and perturbed copies (count in all)."""
    rng = np.random.default_rng(seed)
    size = max(float(np.sqrt(np.mean(np.sum(base**2, axis=1)))), 1.0)
    dim = base.shape[1]
    out = [base.copy()]
    factors = [0.5, 2.0, 4.0]
    k = 0
    while len(out) < count:
        kind = k % 4
        if kind < 3:
            angle = rng.uniform(0, 2 * np.pi)
            rot = np.eye(dim)
            rot[:2, :2] = [[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]]
            shaped = factors[kind] * base @ rot.T
            out.append(shaped + rng.normal(0.0, 0.2 * size, base.shape))
        else:
            out.append(rng.uniform(-2 * size, 2 * size, base.shape))
        k += 1
    return out[:count]


def relax(loop: ClosedLoop, start: np.ndarray, design: int = 0, duration: float = 200.0) -> np.ndarray:
    """Let ``start`` (A, D) flow along the rest residual, ``d rho / dt = (d w / dt)(rho, w = 0) * 1 s``.

    Without drag the residual is the command.

    For a controller whose position terms derive from a potential (the
    paper's) the flow runs downhill, so it ends near a stable formation
    rather than at a saddle that a root finder may converge to from a
    symmetric start. Returns the end point (not polished).
    """
    from scipy.integrate import solve_ivp

    single = loop if loop.batch == 1 else ClosedLoop(loop.scenario, loop.design[design], loop.point)
    shape = start.shape

    def flow(t, x):
        return single.rest_residual(x.reshape((1, 1) + shape)).ravel()

    rng = np.random.default_rng(1)
    size = max(float(np.max(np.abs(start))), 1.0)
    x0 = start.ravel() + rng.normal(0.0, 1e-3 * size, start.size)   # off any symmetric saddle
    with np.errstate(all="ignore"):
        sol = solve_ivp(flow, (0.0, duration), x0, method="LSODA", rtol=1e-6, atol=1e-9 * size)
    end = sol.y[:, -1].reshape(shape)
    return end if np.all(np.isfinite(end)) else start


def equilibrium(loop: ClosedLoop, design: int = 0, start: np.ndarray | None = None, starts: int = 8,
                seed: int = 0, tol: float = 1e-9) -> EquilibriumResult:
    """The equilibrium of design ``design`` of ``loop``, and a check of its uniqueness.

    The starts, in order: the scenario's initial formation (relative to the
    leader) solved directly; the same formation relaxed along the command
    (:func:`relax`) then solved; rotated, scaled and perturbed copies and
    random formations. Every converged start is linearised; the *primary*
    equilibrium is the first stable one in start order (the first converged
    one if none is stable). Distinct equilibria are compared up to rotation,
    reflection and relabelling (:func:`shape_signature`).

    Parameters
    ----------
    loop : ClosedLoop
    design : int
        Which design of the loop's batch.
    start : ndarray (A, D), optional
        Where to start; default the scenario's initial formation.
    starts : int
        Starts in all (at least 1: the direct solve; 2 adds the relaxation).
    seed : int
    tol : float
        Converged when the largest agent command left is below ``tol`` times
        the largest single term's command.

    Raises
    ------
    AnalysisError
        None of the starts converged.
    """
    from formation.analysis.linearise import linearise

    base = initial_offsets(loop.scenario) if start is None else np.asarray(start, dtype=np.float64)
    single = loop if loop.batch == 1 else ClosedLoop(loop.scenario, loop.design[design], loop.point)
    starts = max(1, int(starts))
    initial = [base]
    if starts >= 2:
        initial.append(relax(single, base))
    if starts >= 3:
        initial += _starts(base, starts - 1, seed)[1:]
    found = []                   # dicts: offsets, residual, scale, signature, starts, verdict
    failed = 0
    for x0 in initial:
        offsets, residual, scale, ok = solve(single, x0, 0, tol)
        if not ok:
            failed += 1
            continue
        sig = shape_signature(offsets)
        for item in found:
            if np.allclose(item["signature"], sig, rtol=1e-6, atol=1e-9 * max(1.0, sig.max())):
                item["starts"] += 1
                break
        else:
            verdict = linearise(single, offsets).verdict
            found.append({"offsets": offsets, "residual": residual, "scale": scale,
                          "signature": sig, "starts": 1, "verdict": verdict})
    if not found:
        raise AnalysisError(f"no equilibrium: none of {starts} starts converged (the controller "
                            f"has no formation at rest in this mode)")
    primary = next((item for item in found if item["verdict"] == "stable"), found[0])
    _check_at_rest(single, primary["offsets"], tol)
    stiffness = single.rest_stiffness(primary["offsets"][None])[0]
    names, _ = symmetries(primary["offsets"], stiffness)
    others = [{k: item[k] for k in ("offsets", "starts", "signature", "verdict")}
              for item in found if item is not primary]
    return EquilibriumResult(primary["offsets"], primary["residual"], primary["scale"], names,
                             others, starts, primary["starts"], failed, primary["verdict"])


def nearest_equilibrium(loop: ClosedLoop, reference: np.ndarray, target: np.ndarray,
                        design: int = 0, tol: float = 1e-9, tries: int = 4) -> np.ndarray:
    """The copy of equilibrium ``reference`` (rotated, relabelled) nearest to ``target``, polished.

    Only copies congruent with ``reference`` count (a start that polishes to
    another equilibrium is dropped).

    Raises
    ------
    AnalysisError
        No aligned copy polishes to an equilibrium.
    """
    best = None
    signature = shape_signature(reference)
    for _, guess in align(reference, target)[:tries]:
        offsets, _, _, ok = solve(loop, guess, design, tol)
        same = np.allclose(shape_signature(offsets), signature, rtol=1e-6,
                           atol=1e-9 * max(1.0, signature.max()))
        if ok and same:
            distance = float(np.linalg.norm(offsets - target))
            if best is None or distance < best[0]:
                best = (distance, offsets)
    if best is None:
        raise AnalysisError("no equilibrium near the simulated formation")
    return best[1]
