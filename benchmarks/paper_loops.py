"""The paper's closed loop written three ways outside the toolkit, for benchmarks/performance.py.

* :func:`tight_one` / :func:`tight_batch`: the tightest straight compiled loop
  of the model (settling time and the checks only, sums in scalars): the
  floor a compiled simulator of this model can reach.
* :func:`reference_one` / :func:`reference_batch`: a plain compiled scalar
  loop (numba ``@njit``, one candidate at a time, the model hard-coded), the
  reference the fast path is measured against. It computes what the fast
  path reports for the paper scenario: the settling time, the failure, and
  the five metrics (closest agent pair, closest approach to the obstacle
  surface, saturated agent-steps, peak speed, control effort).
* :func:`python_control_run`: the same loop as a discrete-time
  ``control.nlsys`` (state: positions, velocities, the held command and the
  avoidance latch; the update map propagates with the held command, then
  computes and clips the next one), simulated by
  ``control.input_output_response`` on the grid ``t = k dt``.
* :func:`solve_ivp_run`: the double integrator integrated by
  ``scipy.integrate.solve_ivp`` (RK45) over each step with the command held,
  the command recomputed in Python between steps.

The last two are what a Python user would otherwise write. Neither has the
engine's early stop, so each simulates the grid up to a given number of
steps (the fast path's stop for that design); the failure checks and the
paper's settling rule are then applied to the sampled trajectory
(:func:`judge`). Zero-order hold at dt = 0.1 s makes all of them the paper's
model: RK4 and RK45 are exact on a double integrator with a held command, so
every version reproduces the published settling times (141.9 / 34.0 / 34.7 s).

All follow the paper's step order (docs/architecture.md, "Step orders"):
at step k, propagate with u_k, choose the gains from the leader at k+1
(latched) and compute u_{k+1}, then judge the state at k with the mode of
step k+1.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

DT = 0.1
LEADER_START = np.array([-50.0, -50.0])
LEADER_VELOCITY = np.array([5.0, 5.0])
RADIUS, REACH, RING, MAX_ACC = 20.0, 30.0, 1.5, 2.0          # m, m, m, m/s^2
MIN_SEPARATION, MIN_CLEARANCE, TOLERANCE = 2.0, 1.5, 0.05    # m, m, m/s
CRUISE = np.array([0.5, 0.25, 0.5, 0.25, 0.0])               # k_ria, k_via, k_rvl, k_vvl, k_obs
AGENTS = 4


def avoidance_gains(x) -> np.ndarray:
    """The avoidance gains of a design vector: [x1, x2/10, x3/100, x4/10, x5]."""
    return np.array([x[0], x[1] / 10.0, x[2] / 100.0, x[3] / 10.0, x[4]])


# -- the compiled scalar reference --------------------------------------------------

@njit(cache=True)
def _command(r, v, lx, ly, g, out):
    """u of every agent (into ``out``) from positions ``r``, velocities ``v`` (A, 2), clipped.

    Returns how many agents were clipped.
    """
    n = r.shape[0]
    saturated = 0
    for i in range(n):
        ax = ay = 0.0
        for j in range(n):
            if j != i:
                dx, dy = r[i, 0] - r[j, 0], r[i, 1] - r[j, 1]
                q = dx * dx + dy * dy
                ax += g[0] * dx / q - g[1] * (v[i, 0] - v[j, 0])
                ay += g[0] * dy / q - g[1] * (v[i, 1] - v[j, 1])
        ox, oy = r[i, 0] - lx, r[i, 1] - ly
        dist = math.sqrt(ox * ox + oy * oy)
        ax -= g[2] * ox / dist * (dist - RING) + g[3] * (v[i, 0] - 5.0)
        ay -= g[2] * oy / dist * (dist - RING) + g[3] * (v[i, 1] - 5.0)
        dist = math.sqrt(r[i, 0] * r[i, 0] + r[i, 1] * r[i, 1])
        w = g[4] * (REACH / dist) ** 4
        ax += w * r[i, 0] / dist
        ay += w * r[i, 1] / dist
        norm = math.sqrt(ax * ax + ay * ay)
        if norm > MAX_ACC:
            ax, ay = ax / norm * MAX_ACC, ay / norm * MAX_ACC
            saturated += 1
        out[i, 0], out[i, 1] = ax, ay
    return saturated


@njit(cache=True)
def reference_one(x, r0, v0, steps, metrics):
    """One design ``x`` (6,) from the state ``r0``, ``v0`` (A, 2) for at most ``steps`` steps.

    Returns (settling time or nan, observed steps, failed); ``metrics`` (5,)
    receives min agent distance, min obstacle clearance, saturated agent-steps,
    peak speed, control effort.
    """
    n = r0.shape[0]
    avoid = np.array([x[0], x[1] / 10.0, x[2] / 100.0, x[3] / 10.0, x[4]])
    r, v, u = r0.copy(), v0.copy(), np.zeros((n, 2))
    rn, vn, un = np.empty((n, 2)), np.empty((n, 2)), np.empty((n, 2))
    avoiding, settling, sat, saturated = False, 0.0, 0, 0
    closest = clearance = np.inf
    peak = effort = 0.0
    for k in range(steps):
        for i in range(n):                  # 1. propagate from k to k+1 with u_k
            for d in range(2):
                rn[i, d] = r[i, d] + v[i, d] * DT + u[i, d] * (DT * DT / 2.0)
                vn[i, d] = v[i, d] + u[i, d] * DT
        lead = -50.0 + 5.0 * ((k + 1) * DT)  # 2. gains from the leader at k+1, u_{k+1}
        avoiding = avoiding or math.sqrt(2.0) * abs(lead) < x[5]
        sat_next = _command(rn, vn, lead, lead, avoid if avoiding else CRUISE, un)
        saturated += sat
        spread = lag = 0.0                  # 3. checks and metrics on the state at k
        for i in range(n):
            clearance = min(clearance, math.sqrt(r[i, 0] ** 2 + r[i, 1] ** 2) - RADIUS)
            peak = max(peak, math.sqrt(v[i, 0] ** 2 + v[i, 1] ** 2))
            effort += (u[i, 0] ** 2 + u[i, 1] ** 2) * DT
            lag += (v[i, 0] - 5.0) ** 2 + (v[i, 1] - 5.0) ** 2
            for j in range(i + 1, n):
                pair = math.sqrt((r[i, 0] - r[j, 0]) ** 2 + (r[i, 1] - r[j, 1]) ** 2)
                closest = min(closest, pair)
                spread += (v[i, 0] - v[j, 0]) ** 2 + (v[i, 1] - v[j, 1]) ** 2
        failed = closest < MIN_SEPARATION or clearance < MIN_CLEARANCE
        settled = math.sqrt(spread) + math.sqrt(lag) < TOLERANCE
        passed = -50.0 + 5.0 * (k * DT) > 0.0  # the leader moves along the diagonal
        metrics[0], metrics[1], metrics[2] = closest, clearance, saturated
        metrics[3], metrics[4] = peak, effort
        if failed:
            return np.nan, k + 1, True
        if passed and settled:               # 4. the paper's settling rule
            return settling, k + 1, False
        if avoiding and not settled:
            settling += DT
        r[:], v[:], u[:] = rn, vn, un
        sat = sat_next
    return np.nan, steps, False


@njit(cache=True)
def tight_one(x, r0, v0, steps):
    """The tightest straight loop of the paper's model: settling time and closest pair only.

    No metric beyond what the paper reports (settling time, the closest pair
    for the collision check) and the obstacle check; per-agent sums kept in
    scalars, the leader's position in closed form, the paper's four agents a
    constant (so that the compiler unrolls the loops over them, as it does
    in the fast path's loop, generated for one agent count). Returns
    (settling time or nan, observed steps).
    """
    n = AGENTS
    g0, g1, g2, g3, g4 = x[0], x[1] / 10.0, x[2] / 100.0, x[3] / 10.0, x[4]
    r, v, u = r0.copy(), v0.copy(), np.zeros((n, 2))
    rn, vn, un = np.empty((n, 2)), np.empty((n, 2)), np.empty((n, 2))
    avoiding, settling = False, 0.0
    for k in range(steps):
        for i in range(n):
            rn[i, 0] = r[i, 0] + v[i, 0] * DT + u[i, 0] * (DT * DT / 2.0)
            rn[i, 1] = r[i, 1] + v[i, 1] * DT + u[i, 1] * (DT * DT / 2.0)
            vn[i, 0] = v[i, 0] + u[i, 0] * DT
            vn[i, 1] = v[i, 1] + u[i, 1] * DT
        lead = -50.0 + 5.0 * ((k + 1) * DT)
        avoiding = avoiding or math.sqrt(2.0) * abs(lead) < x[5]
        if avoiding:
            a0, a1, a2, a3, a4 = g0, g1, g2, g3, g4
        else:
            a0, a1, a2, a3, a4 = 0.5, 0.25, 0.5, 0.25, 0.0
        for i in range(n):
            px = py = cx = cy = 0.0
            for j in range(n):
                if j != i:
                    dx, dy = rn[i, 0] - rn[j, 0], rn[i, 1] - rn[j, 1]
                    d2 = dx * dx + dy * dy
                    px += dx / d2
                    py += dy / d2
                cx += vn[i, 0] - vn[j, 0]
                cy += vn[i, 1] - vn[j, 1]
            ox, oy = rn[i, 0] - lead, rn[i, 1] - lead
            dist = math.sqrt(ox * ox + oy * oy)
            stretch = (dist - RING) / dist
            cd = math.sqrt(rn[i, 0] ** 2 + rn[i, 1] ** 2)
            w = (REACH / cd) ** 4 / cd
            ax = a0 * px - a1 * cx - a2 * ox * stretch - a3 * (vn[i, 0] - 5.0) + a4 * rn[i, 0] * w
            ay = a0 * py - a1 * cy - a2 * oy * stretch - a3 * (vn[i, 1] - 5.0) + a4 * rn[i, 1] * w
            norm = math.sqrt(ax * ax + ay * ay)
            if norm > MAX_ACC:
                ax, ay = ax / norm * MAX_ACC, ay / norm * MAX_ACC
            un[i, 0], un[i, 1] = ax, ay
        closest, clearance, spread, lag = np.inf, np.inf, 0.0, 0.0
        for i in range(n):
            clearance = min(clearance, math.sqrt(r[i, 0] ** 2 + r[i, 1] ** 2) - RADIUS)
            lag += (v[i, 0] - 5.0) ** 2 + (v[i, 1] - 5.0) ** 2
            for j in range(i + 1, n):
                closest = min(closest, (r[i, 0] - r[j, 0]) ** 2 + (r[i, 1] - r[j, 1]) ** 2)
                spread += (v[i, 0] - v[j, 0]) ** 2 + (v[i, 1] - v[j, 1]) ** 2
        if closest < MIN_SEPARATION * MIN_SEPARATION or clearance < MIN_CLEARANCE:
            return np.nan, k + 1
        settled = math.sqrt(spread) + math.sqrt(lag) < TOLERANCE
        if -50.0 + 5.0 * (k * DT) > 0.0 and settled:
            return settling, k + 1
        if avoiding and not settled:
            settling += DT
        for i in range(n):
            for d in range(2):
                r[i, d], v[i, d], u[i, d] = rn[i, d], vn[i, d], un[i, d]
    return np.nan, steps


@njit(cache=True)
def tight_batch(X, r0, v0, steps, settling, observed):
    """:func:`tight_one` for every design of ``X`` (B, 6), from ``r0``, ``v0`` (4, 2)."""
    if r0.shape != (AGENTS, 2) or v0.shape != (AGENTS, 2):
        raise ValueError("the tight loop is written for the paper's four agents in 2-D")
    for b in range(X.shape[0]):
        settling[b], observed[b] = tight_one(X[b], r0, v0, steps)


@njit(cache=True)
def reference_batch(X, r0, v0, steps, settling, observed, metrics):
    """Every design of ``X`` (B, 6), one after the other; fills the (B,) and (B, 5) outputs."""
    for b in range(X.shape[0]):
        settling[b], observed[b], _ = reference_one(X[b], r0, v0, steps, metrics[b])


# -- what a Python user would write ---------------------------------------------------

def command(r, v, t, gains):
    """The paper's controller in numpy for one candidate: u (A, 2) clipped, from r, v (A, 2)."""
    rl = LEADER_START + LEADER_VELOCITY * t
    diff = r[:, None, :] - r[None, :, :]
    d2 = np.sum(diff**2, axis=-1)
    np.fill_diagonal(d2, np.inf)
    e_ria = np.sum(diff / d2[..., None], axis=1)
    e_via = np.sum(v[:, None, :] - v[None, :, :], axis=1)
    offset = r - rl
    dist = np.linalg.norm(offset, axis=1)[:, None]
    e_rvl = offset / dist * (dist - RING)
    e_vvl = v - LEADER_VELOCITY
    centre = np.linalg.norm(r, axis=1)[:, None]
    e_obs = r / centre * (REACH / centre) ** 4
    u = gains[0] * e_ria - gains[1] * e_via - gains[2] * e_rvl - gains[3] * e_vvl + gains[4] * e_obs
    norm = np.linalg.norm(u, axis=1)[:, None]
    return np.where(norm > MAX_ACC, u / np.maximum(norm, 1e-300) * MAX_ACC, u)


def _latched(latch: bool, t: float, switch: float) -> bool:
    """The latched gain switch at time ``t``: the leader closer than ``switch`` to the centre."""
    return bool(latch or np.linalg.norm(LEADER_START + LEADER_VELOCITY * t) < switch)


def _step(t, r, v, u, latch, x):
    """One step of the loop: (r, v, u, latch) at k -> at k+1."""
    r_next = r + v * DT + u * (DT * DT / 2.0)
    v_next = v + u * DT
    latch = _latched(latch, t + DT, x[5])
    gains = avoidance_gains(x) if latch else CRUISE
    return r_next, v_next, command(r_next, v_next, t + DT, gains), latch


def judge(positions, velocities, latch) -> tuple[float, int, bool]:
    """The checks and the paper's settling rule on a sampled trajectory.

    ``positions``, ``velocities`` (K + 1, A, 2) and ``latch`` (K + 1,) at
    ``t = k dt``; the state at k is judged with the mode of step k + 1.
    Returns (settling time or nan, observed steps, failed).
    """
    settling = 0.0
    agents = positions.shape[1]
    upper_i, upper_j = np.triu_indices(agents, k=1)
    for k in range(len(positions) - 1):
        r, v = positions[k], velocities[k]
        pairs = np.linalg.norm(r[upper_i] - r[upper_j], axis=1)
        if pairs.min() < MIN_SEPARATION or np.linalg.norm(r, axis=1).min() - RADIUS < MIN_CLEARANCE:
            return math.nan, k + 1, True
        error = (math.sqrt(np.sum((v[upper_i] - v[upper_j]) ** 2))
                 + math.sqrt(np.sum((v - LEADER_VELOCITY) ** 2)))
        leader = LEADER_START + LEADER_VELOCITY * k * DT
        if leader @ LEADER_VELOCITY > 0.0 and error < TOLERANCE:
            return settling, k + 1, False
        if latch[k + 1] and error >= TOLERANCE:
            settling += DT
    return math.nan, len(positions) - 1, False


def python_control_system(x):
    """The closed loop for design ``x`` as a discrete-time ``control.nlsys`` (dt = 0.1 s).

    State (A = 4): positions (8), velocities (8), the held command (8), the latch (1).
    """
    import control

    def update(t, state, _inputs, params):
        r, v, u = state[:8].reshape(4, 2), state[8:16].reshape(4, 2), state[16:24].reshape(4, 2)
        r, v, u, latch = _step(t, r, v, u, state[24] > 0.5, x)
        return np.concatenate([r.ravel(), v.ravel(), u.ravel(), [1.0 if latch else 0.0]])

    return control.nlsys(update, None, inputs=0, outputs=25, states=25, dt=DT, name="paper")


def python_control_run(x, r0, v0, steps) -> tuple[float, int, bool]:
    """Design ``x`` on the grid of ``steps + 1`` points by ``control.input_output_response``."""
    import control

    system = python_control_system(x)
    state0 = np.concatenate([r0.ravel(), v0.ravel(), np.zeros(8), [0.0]])
    times = np.arange(steps + 1) * DT
    response = control.input_output_response(system, times, 0.0, state0)
    states = response.states
    positions = states[:8].T.reshape(-1, 4, 2)
    velocities = states[8:16].T.reshape(-1, 4, 2)
    return judge(positions, velocities, states[24] > 0.5)


def _double_integrator(t, y, u):
    return np.concatenate([y[8:], u])


def solve_ivp_run(x, r0, v0, steps) -> tuple[float, int, bool]:
    """Design ``x`` for ``steps`` steps, each integrated by ``solve_ivp`` (RK45) with u held."""
    from scipy.integrate import solve_ivp

    r, v, u, latch = r0.copy(), v0.copy(), np.zeros_like(r0), False
    positions, velocities, latches = [r], [v], [latch]
    gains = avoidance_gains(x)
    for k in range(steps):
        t = k * DT
        y = solve_ivp(_double_integrator, (t, t + DT), np.concatenate([r.ravel(), v.ravel()]),
                      args=(u.ravel(),)).y[:, -1]
        r, v = y[:8].reshape(4, 2), y[8:].reshape(4, 2)
        latch = _latched(latch, t + DT, x[5])
        u = command(r, v, t + DT, gains if latch else CRUISE)
        positions.append(r)
        velocities.append(v)
        latches.append(latch)
    return judge(np.array(positions), np.array(velocities), np.array(latches))
