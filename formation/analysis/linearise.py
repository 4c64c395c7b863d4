"""The closed loop linearised at its equilibrium, as python-control systems.

State ``x = [rho (A*D), w (A*D)]`` (agents' positions and velocities relative
to the leader), input ``u`` (A*D): an acceleration added to every agent's
command before the limits. The linear model is

    dx/dt = F_x x + F_u L (K_r rho + K_w w + u)

with ``F_x``, ``F_u`` the Jacobians of the scenario's own dynamics
(:meth:`~formation.interfaces.Dynamics.derivative`; for the double
integrator with drag ``c``: ``d rho/dt = w``, ``d w/dt = command - c w``),
``K_r``, ``K_w`` the summed terms' Jacobians (analytic where a term
provides :meth:`~formation.interfaces.ControllerTerm.jacobian`, central
differences otherwise) and ``L`` the limits' derivative at the equilibrium
(the identity inside the limits).

A rotation-invariant formation (every term depends on the agents' offsets
from the leader only through rotation-invariant quantities) has a continuum
of equilibria: the same formation turned about the leader. Its tangent
``(g, 0)`` is an eigenvector of eigenvalue 0 (turning the formation changes
nothing); it is reported as the *rotation mode*, not as marginal stability.
The remaining poles are those of the system on the quotient by that
subspace (the symmetry subspace is invariant, so the Jacobian is block
triangular in a basis that starts with it), and decide the verdict.

Stateful dynamics (an actuator lag) add their internal state: ``x = [rho, w,
z]``, ``F_x``, ``F_u`` then the Jacobians of the full right-hand side
``(drho, dw, dz)`` at the internal state at rest (``steady_internal`` under
the equilibrium's command), the command a function of ``rho`` and ``w`` only
(its columns over ``z`` are zero). Internal states nothing reads are dropped
and the symmetry directions carry the internal state's turning
(:mod:`~formation.analysis.internal`).

The engine itself is a sampled-data loop: the command is held over each step
``dt``. :attr:`Linearisation.sampled_poles` are the eigenvalues of one engine
step linearised the same way (``Phi = Phi_x + Phi_u L [K_r, K_w]``, with
``Phi_x``, ``Phi_u`` the derivatives of the scenario's own
:meth:`~formation.interfaces.Dynamics.step`: its integrator and drag); a design
can be stable in continuous time and unstable as simulated (the velocity
loop overshoots when its gain times ``dt`` exceeds 2).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from formation.analysis.closedloop import ClosedLoop
from formation.analysis.internal import read_states, symmetry_basis
from formation.analysis.symmetry import symmetries

STABILITY_TOL = 1e-8
"""A pole is on the imaginary axis when ``|Re| <= STABILITY_TOL * max(1, max |pole|)``."""


def closed_loop_matrices(plant_state: np.ndarray, plant_input: np.ndarray, d_r: np.ndarray,
                         d_v: np.ndarray, limit: np.ndarray):
    """``(A, B, K)`` of the linear closed loop, batched.

    Parameters
    ----------
    plant_state, plant_input : ndarray, shapes (..., S, S), (..., S, n)
        The dynamics' ``F_x``, ``F_u``; ``S = 2n`` for a point mass, ``2n + m``
        with ``m`` internal states after the positions and velocities.
    d_r, d_v : ndarray, shape (..., n, n)
        The terms' summed Jacobians.
    limit : ndarray, shape (..., n, n)
        The limits' derivative.

    Returns
    -------
    a, b : ndarray, shapes (..., S, S), (..., S, n)
        ``dx/dt = a x + b u``.
    command : ndarray, shape (..., n, S)
        ``L [K_r, K_w, 0]``: the agents' command as a function of the state (the terms do
        not read the internal state).
    """
    command = limit @ np.concatenate([d_r, d_v], axis=-1)
    internal = plant_state.shape[-1] - command.shape[-1]
    if internal:
        command = np.concatenate([command, np.zeros(command.shape[:-1] + (internal,))], axis=-1)
    return plant_state + plant_input @ command, plant_input @ limit, command


def quotient(matrix: np.ndarray, basis: np.ndarray) -> np.ndarray:
    """``matrix`` restricted to the complement of its invariant subspace ``basis`` (n, m)."""
    n, m = basis.shape
    if m == 0:
        return matrix
    u, _, _ = np.linalg.svd(basis, full_matrices=True)
    comp = u[:, m:]
    return comp.T @ matrix @ comp


@dataclass
class Mode:
    """One pole of the linear closed loop."""

    pole: complex
    damping: float
    natural_frequency: float
    label: str = ""

    @property
    def decay_rate(self) -> float:
        return -self.pole.real

    def as_dict(self) -> dict:
        return {"pole": [self.pole.real, self.pole.imag], "damping": self.damping,
                "natural_frequency": self.natural_frequency, "decay_rate": self.decay_rate,
                "label": self.label}


@dataclass
class Linearisation:
    """The linearised closed loop of one design at its equilibrium.

    Attributes
    ----------
    a, b : ndarray
        ``dx/dt = a x + b u``, shapes (S, S), (S, n) with ``n = A*D`` and ``S = 2n``
        plus the internal states kept (stateful dynamics).
    d_r, d_v : ndarray, shape (n, n)
        The terms' summed Jacobians.
    command : ndarray, shape (n, S)
        ``L [d_r, d_v, 0]``: the agents' (limited) command as a function of the state.
    plant_state, plant_input : ndarray, shapes (S, S), (S, n)
        The scenario's dynamics linearised: ``F_x``, ``F_u``.
    sources : dict of str to str
        ``analytic`` or ``numeric``, per term.
    dynamics_source : str
        ``analytic`` (the dynamics' ``derivative_jacobian``) or ``numeric``.
    symmetry_names : list of str
    symmetry_basis : ndarray, shape (S, s)
        The neutral directions ``(g, 0)`` (``(g, 0, dz*/drho g)`` with internal states).
    modes : list of Mode
        Every pole, with ``control.damp``'s damping and natural frequency;
        the symmetry poles labelled (``rotation xy``), the pole whose
        eigenvector turns the formation at a decaying rate labelled
        ``rotation xy rate``.
    reduced_poles : ndarray
        The poles without the symmetry zeros.
    sampled_poles : ndarray
        Eigenvalues of one held-command engine step (symmetry ones at 1 removed).
    dt : float
    kept : ndarray of int, shape (S,)
        Which states of the full ``[rho, w, z]`` (2n + A*K) are linearised: all but the
        internal states nothing reads (:func:`~formation.analysis.internal.read_states`).
    internal_rest : ndarray, shape (A, K)
        The internal state at the equilibrium (K = 0 for a point mass).
    dropped_internal : list of str
        The internal states left out (nothing reads them).
    step_matrix : ndarray, shape (S, S)
        ``Phi``: one held-command engine step of the closed loop, linearised.
    """

    a: np.ndarray
    b: np.ndarray
    d_r: np.ndarray
    d_v: np.ndarray
    command: np.ndarray
    plant_state: np.ndarray
    plant_input: np.ndarray
    sources: dict
    dynamics_source: str
    symmetry_names: list
    symmetry_basis: np.ndarray
    modes: list
    reduced_poles: np.ndarray
    sampled_poles: np.ndarray
    dt: float
    agents: int = 1
    dim: int = 1
    state_names: list = field(default_factory=list)
    input_names: list = field(default_factory=list)
    kept: np.ndarray | None = None
    internal_rest: np.ndarray | None = None
    dropped_internal: list = field(default_factory=list)
    step_matrix: np.ndarray | None = None

    @property
    def internal_states(self) -> list[str]:
        """The names of the internal states in the linearisation (none for a point mass)."""
        return self.state_names[2 * self.agents * self.dim:]

    def state(self, d_rho: np.ndarray, w: np.ndarray, d_internal: np.ndarray | None = None):
        """The linear model's state (S,) of a deviation: ``d_rho``, ``w`` (A, D) and, with
        internal states, ``d_internal`` (A, K) from :attr:`internal_rest` (zero if omitted)."""
        parts = [np.ravel(d_rho), np.ravel(w)]
        if self.internal_rest is not None and self.internal_rest.size:
            parts.append(np.zeros(self.internal_rest.size) if d_internal is None
                         else np.ravel(d_internal))
        full = np.concatenate(parts)
        return full if self.kept is None else full[self.kept]

    @property
    def poles(self) -> np.ndarray:
        return np.array([m.pole for m in self.modes])

    @property
    def scale(self) -> float:
        return max(1.0, float(np.max(np.abs(self.reduced_poles)))) if len(self.reduced_poles) else 1.0

    @property
    def verdict(self) -> str:
        """``stable``, ``marginal`` (a pole on the imaginary axis besides the symmetries) or ``unstable``."""
        if len(self.reduced_poles) == 0:
            return "stable"
        worst = float(np.max(self.reduced_poles.real))
        tol = STABILITY_TOL * self.scale
        if worst > tol:
            return "unstable"
        return "marginal" if worst >= -tol else "stable"

    @property
    def stable(self) -> bool:
        return self.verdict == "stable"

    @property
    def sampled_verdict(self) -> str:
        """The same for the sampled loop (poles inside the unit circle)."""
        if len(self.sampled_poles) == 0:
            return "stable"
        worst = float(np.max(np.abs(self.sampled_poles)))
        if worst > 1.0 + STABILITY_TOL:
            return "unstable"
        return "marginal" if worst >= 1.0 - STABILITY_TOL else "stable"

    @property
    def slowest(self) -> Mode | None:
        """The least damped decaying mode (largest real part) outside the symmetries."""
        candidates = [m for m in self.modes if not m.label.startswith(("rotation ", "translation "))
                      or m.label.endswith(" rate")]
        if not candidates:
            return None
        return max(candidates, key=lambda m: (m.pole.real, -abs(m.pole.imag)))

    @property
    def slowest_decay_rate(self) -> float:
        """``-max Re`` of the non-symmetry poles, 1/s (negative when unstable)."""
        return float(-np.max(self.reduced_poles.real)) if len(self.reduced_poles) else np.inf

    def ss(self):
        """The linear closed loop as a python-control ``StateSpace`` (outputs: the states)."""
        import control

        n2 = self.a.shape[0]
        return control.ss(self.a, self.b, np.eye(n2), np.zeros((n2, self.b.shape[1])),
                          states=self.state_names or None, inputs=self.input_names or None,
                          outputs=self.state_names or None, name="formation_linear")


def _label_modes(a, poles, vectors, basis, names, n):
    """Labels of each pole: the symmetry zeros and the decaying rotation-rate modes."""
    labels = [""] * len(poles)
    m = basis.shape[1]
    if m == 0:
        return labels
    scale = max(1.0, float(np.max(np.abs(poles))))
    # the m poles nearest zero whose eigenvectors lie in the symmetry subspace
    proj = basis @ basis.T
    order = np.argsort(np.abs(poles))
    taken = 0
    for k in order:
        if taken == m or abs(poles[k]) > 1e-5 * scale:
            break
        v = vectors[:, k]
        if np.linalg.norm(proj @ v) >= 0.9 * np.linalg.norm(v):
            # which generator it follows most
            weights = np.abs(basis.T @ v)
            labels[k] = names[int(np.argmax(weights))] if len(names) == m else "symmetry"
            taken += 1
    # decaying partners: eigenvector's velocity part along a generator (a pair of them when an
    # actuator lag makes the turning rate oscillate)
    gens = basis[:n]
    for k in range(len(poles)):
        if labels[k]:
            continue
        v = vectors[:, k]
        vel = v[n:2 * n]
        if np.linalg.norm(vel) == 0:
            continue
        weights = np.abs(gens.T @ vel) / np.linalg.norm(vel)
        j = int(np.argmax(weights))
        if weights[j] >= 0.999:
            labels[k] = f"{names[j] if len(names) == m else 'symmetry'} rate"
    return labels


def linearise(loop: ClosedLoop, offsets: np.ndarray, numeric: bool | None = None,
              design: int = 0) -> Linearisation:
    """Linearise the closed loop of design ``design`` at equilibrium ``offsets`` (A, D).

    Parameters
    ----------
    loop : ClosedLoop
    offsets : ndarray, shape (A, D)
    numeric : bool, optional
        ``True``: every term by central differences; ``False``: analytic only;
        ``None`` (default): analytic where a term provides it.
    """
    import control

    single = loop if loop.batch == 1 else ClosedLoop(loop.scenario, loop.design[design], loop.point)
    rho = np.asarray(offsets, dtype=np.float64)[None]
    w = np.zeros_like(rho)
    d_r, d_v = single.jacobian(rho, numeric=numeric)
    limit = single.limit_jacobian(rho)
    command = single.acceleration(rho[:, None], w[:, None], limited=True)[:, 0]
    plant = single.plant
    rest_x, rest_u = plant.jacobian(rho, w, command)
    internal = plant.rest_internal(rho, w, command)
    f_x, f_u = ((rest_x, rest_u) if not plant.stateful
                else plant.full_jacobian(rho, w, internal, command))
    phi_x, phi_u = plant.full_step_jacobian(rho, w, internal, command)
    a, b, gain = (m[0] for m in closed_loop_matrices(f_x, f_u, d_r, d_v, limit))
    n = single.size
    kept = read_states(f_x[0], phi_x[0], 2 * n)
    a, b, gain = a[np.ix_(kept, kept)], b[kept], gain[:, kept]
    plant_state, plant_input = f_x[0][np.ix_(kept, kept)], f_u[0][kept]
    phi = phi_x[0][np.ix_(kept, kept)] + phi_u[0][kept] @ gain
    names, pos_basis = symmetries(offsets, rest_x[0][:, :n] + rest_u[0] @ d_r[0])
    tangent = None
    if plant.stateful:     # the internal state at rest follows the turned formation's command
        tangent = plant.rest_internal_jacobian(rho, w, command)[0] @ (limit[0] @ d_r[0])
    basis = symmetry_basis(pos_basis, tangent, kept)
    size = len(kept)
    system = control.ss(a, b, np.eye(size), np.zeros((size, n)))
    with np.errstate(invalid="ignore", divide="ignore"):
        wn, zeta, poles = control.damp(system, doprint=False)
    poles = np.asarray(poles, dtype=complex)
    from scipy.optimize import linear_sum_assignment

    eig_poles, vectors = np.linalg.eig(a)
    # match control.damp's ordering to numpy's eigenvectors, one to one
    rows, cols = linear_sum_assignment(np.abs(poles[:, None] - eig_poles[None, :]))
    vectors = vectors[:, cols[np.argsort(rows)]]
    labels = _label_modes(a, poles, vectors, basis, names, n)
    modes = [Mode(complex(p), float(z), float(f), lab) for p, z, f, lab in zip(poles, zeta, wn, labels)]
    reduced = np.linalg.eigvals(quotient(a, basis))
    sampled = np.linalg.eigvals(quotient(phi, basis))
    all_names = single.state_names(internal=True)
    dropped = sorted(set(range(len(all_names))) - set(kept.tolist()))
    return Linearisation(a=a, b=b, d_r=d_r[0], d_v=d_v[0], command=gain, plant_state=plant_state,
                         plant_input=plant_input, sources=dict(single.sources),
                         dynamics_source=plant.source, symmetry_names=names,
                         symmetry_basis=basis, modes=modes, reduced_poles=reduced,
                         sampled_poles=sampled, dt=loop.model.dt, agents=single.agents,
                         dim=single.dim, state_names=[all_names[k] for k in kept],
                         input_names=single.input_names(), kept=kept,
                         internal_rest=internal[0], dropped_internal=[all_names[k] for k in dropped],
                         step_matrix=phi)


def nonlinear_system(loop: ClosedLoop, design: int = 0, limited: bool = True):
    """The nonlinear closed loop in the leader's frame as a python-control ``nlsys``.

    States ``[rho, w]`` and, for stateful dynamics, every internal state
    ``z`` after them (``2n + A*K``, none dropped); inputs as the linear model;
    outputs are the states. The command is the scenario's terms summed, plus
    the input, through the limits (``limited``); the state moves by the
    scenario's own dynamics (:meth:`~formation.interfaces.Dynamics.derivative`).
    The speed limit, a clip applied after each engine step, has no
    continuous-time counterpart and is left out.
    """
    import control

    single = loop if loop.batch == 1 else ClosedLoop(loop.scenario, loop.design[design], loop.point)
    stateful = single.plant.stateful

    def update(t, x, u, params):
        x = np.asarray(x, dtype=np.float64)
        rho, w = single.unpack(x)
        ctx = single.context(rho[None], w[None])
        total = sum(single.term_accelerations(ctx).values())
        total = total + np.asarray(u, dtype=np.float64).reshape(1, single.agents, single.dim)
        if limited:
            total, _ = single.model.limits.limit(total, ctx.velocities)
        if not stateful:
            drho_dt, dw_dt = single.plant.derivative(rho[None], w[None], total)
            return np.concatenate([drho_dt.ravel(), dw_dt.ravel()])
        rates = single.plant.full_derivative(rho[None], w[None], single.unpack_internal(x)[None],
                                             total)
        return np.concatenate([part.ravel() for part in rates])

    names = single.state_names(internal=stateful)
    return control.nlsys(update, None, states=names, inputs=single.input_names(), outputs=names,
                         name="formation_nonlinear")


def loop_margins(lin: Linearisation, agent: int = 0, axis: int = 0) -> dict:
    """Loop-at-a-time margins with the loop broken at one agent's acceleration input.

    The loop transfer ``L(s) = -K_c (sI - A_c)^{-1} B_c`` from an acceleration
    injected at channel ``c`` (agent ``agent``, axis ``axis``) to the command
    the controller computes for that channel, every other loop closed;
    ``control.stability_margins`` of ``L`` (negative-feedback convention).

    Returns
    -------
    dict
        ``gain_margin`` (factor; ``inf`` when the phase never crosses -180 deg),
        ``phase_margin`` (deg), ``stability_margin`` (closest distance of the
        Nyquist curve to -1), and their frequencies (rad/s); ``channel``;
        ``frequency_range`` of the grid they were read on (``1e-2`` times the
        slowest to ``1e2`` times the fastest pole).
    """
    import control

    if not 0 <= agent < lin.agents or not 0 <= axis < lin.dim:
        raise ValueError(f"channel: expected agent < {lin.agents} and axis < {lin.dim}")
    c = agent * lin.dim + axis
    k_c = lin.command[c:c + 1, :]
    cut = lin.command.copy()
    cut[c, :] = 0.0                                   # the loop at channel c is cut
    a_open = lin.plant_state + lin.plant_input @ cut
    b_c = lin.plant_input[:, c:c + 1]
    open_loop = control.ss(a_open, b_c, -k_c, np.zeros((1, 1)))
    # On a frequency grid spanning the loop's poles: the double integrator of the cut channel
    # puts the phase at -180 deg as the frequency goes to 0, which python-control's state-space
    # search would report as a crossover at ~0 rad/s (a gain margin of ~0) from rounding noise.
    magnitudes = np.abs(np.concatenate([np.linalg.eigvals(a_open), np.linalg.eigvals(lin.a)]))
    magnitudes = magnitudes[magnitudes > 1e-6 * max(1.0, magnitudes.max())]
    low = 1e-2 * (magnitudes.min() if len(magnitudes) else 1.0)
    high = 1e2 * (magnitudes.max() if len(magnitudes) else 1.0)
    omega = np.logspace(np.log10(low), np.log10(high), 2000)
    response = control.frd(open_loop, omega)
    gm, pm, _, wpc, wgc, _ = control.stability_margins(response)
    distance = np.abs(1.0 + np.asarray(open_loop(1j * omega)).ravel())
    at = int(np.argmin(distance))
    sm, wms = float(distance[at]), float(omega[at])
    channel = lin.input_names[c] if lin.input_names else str(c)
    return {"channel": channel, "gain_margin": float(gm), "phase_margin": float(pm),
            "stability_margin": float(sm), "phase_crossover_frequency": float(wpc),
            "gain_crossover_frequency": float(wgc), "stability_margin_frequency": float(wms),
            "frequency_range": [float(low), float(high)]}
