"""A stability pre-filter for optimisers: reject design vectors whose linearisation is unstable.

Each design is linearised (avoidance mode by default, obstacles dropped) at
its formation equilibrium, as :func:`~formation.analysis.linearise.linearise`
does (the scenario's own dynamics, continuous and sampled, with a stateful
dynamics' internal state) but for the whole batch at once. By default the criterion is the
*sampled* loop the engine simulates (command held over each step ``dt``):
a design whose continuous-time loop is stable may still be unstable at the
simulation's step (in the paper's box when the velocity gains times ``dt``
exceed 2; such a run chatters at the acceleration limit and never settles).
``sampled=False`` uses the continuous-time poles instead.

A design is rejected only when an equilibrium was found and every
equilibrium found for it is unstable. A design without any equilibrium is
not rejected (its run may still settle: the error measures velocities only).

Usage::

    pre = StabilityPrefilter(scenario)
    reject = pre.unstable(X)          # (B,) bool, X raw design vectors (B, n)
    pre.last                          # per-design figures of the last call
"""

from __future__ import annotations

import numpy as np

from formation.analysis.closedloop import ClosedLoop
from formation.analysis.operating import initial_offsets, operating_point
from formation.analysis.equilibrium import BOUND
from formation.analysis.internal import read_states, symmetry_basis
from formation.analysis.symmetry import symmetries
from formation.analysis.linearise import STABILITY_TOL, closed_loop_matrices, quotient


def _rotation(dim: int, angle: float) -> np.ndarray:
    rot = np.eye(dim)
    rot[:2, :2] = [[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]]
    return rot


class StabilityPrefilter:
    """Rejects design vectors whose linearised closed loop is unstable.

    Parameters
    ----------
    scenario : Scenario
    mode : str, optional
        Gain mode linearised (default ``avoidance`` when the schedule has it).
    sampled : bool
        Judge the held-command loop the engine simulates (default) rather than
        the continuous-time one.
    starts : int
        Equilibrium starts per design: the initial formation, then scaled and
        turned copies of it.
    tol : float
        Equilibrium accepted when the largest agent command left is below
        ``tol`` times the largest single term's command.

    Attributes
    ----------
    last : dict of str to ndarray (B,)
        Figures of the last :meth:`classify` / :meth:`unstable` call:
        ``found`` (an equilibrium), ``max_real`` (largest real part of the
        continuous poles, symmetry modes excluded), ``spectral_radius`` (of
        the sampled loop), ``unstable``.
    rejected, checked : int
        Running counts over every call (how many simulations were saved).
    """

    reason = "unstable linearisation"

    def __init__(self, scenario, mode: str | None = None, sampled: bool = True, starts: int = 5,
                 tol: float = 1e-9):
        self.scenario = scenario
        self.point = operating_point(scenario, mode)
        self.sampled = sampled
        self.starts = max(1, int(starts))
        self.tol = tol
        self.last: dict[str, np.ndarray] = {}
        self.rejected = 0
        self.checked = 0

    def _start_points(self) -> list[np.ndarray]:
        base = initial_offsets(self.scenario)
        dim = base.shape[1]
        rng = np.random.default_rng(0)
        size = max(float(np.sqrt(np.mean(np.sum(base**2, axis=1)))), 1.0)
        out = [base]
        for k, factor in enumerate((2.0, 4.0, 8.0, 16.0, 1.0, 3.0, 6.0)):
            if len(out) >= self.starts:
                break
            shaped = factor * base @ _rotation(dim, 0.3 + 0.7 * k).T
            out.append(shaped + rng.normal(0.0, 0.05 * size * factor, base.shape))
        return out

    @staticmethod
    def _solve(loop: ClosedLoop, start: np.ndarray, iterations: int = 150):
        """Batched Levenberg-Marquardt from ``start`` (B, A, D); returns (offsets, relative residual)."""
        x = start.copy()
        n = loop.size
        with np.errstate(all="ignore"):
            f = loop.rest_residual(x[:, None])[:, 0].reshape(len(x), -1)
            cost = np.sum(f**2, axis=1)
            cost = np.where(np.isfinite(cost), cost, np.inf)
            mu = np.full(len(x), 1e-3)
            eye = np.eye(f.shape[1])
            for _ in range(iterations):
                jac = loop.rest_stiffness(x)[:, n:]
                jac = np.where(np.isfinite(jac), jac, 0.0)
                h = np.swapaxes(jac, 1, 2) @ jac
                g = np.einsum("bji,bj->bi", jac, np.where(np.isfinite(f), f, 0.0))
                # Marquardt's scaling (the diagonal of J^T J) plus a small floor for the
                # directions in which J^T J is singular (the formation's rotation)
                floor = 1e-6 * np.max(np.abs(h), axis=(1, 2)) + 1e-12
                damp = mu[:, None, None] * (h * eye + floor[:, None, None] * eye)
                try:
                    step = -np.linalg.solve(h + damp, g[..., None])[..., 0]
                except np.linalg.LinAlgError:
                    step = -np.einsum("bij,bj->bi", np.linalg.pinv(h + damp), g)
                trial = x + step.reshape(x.shape)
                f_new = loop.rest_residual(trial[:, None])[:, 0].reshape(len(x), -1)
                cost_new = np.sum(f_new**2, axis=1)
                better = np.isfinite(cost_new) & (cost_new < cost)
                x[better] = trial[better]
                f[better] = f_new[better]
                cost[better] = cost_new[better]
                mu = np.where(better, np.maximum(mu / 3.0, 1e-12), np.minimum(mu * 4.0, 1e12))
                if np.all(cost <= 1e-26):
                    break
            scales = []
            for points in (x, start):
                ctx = loop.context(points, np.zeros_like(points))
                scales.append(np.max(np.stack([np.max(np.linalg.norm(a, axis=-1), axis=1)
                                               for a in loop.term_accelerations(ctx).values()]),
                                     axis=0))
            scale = np.maximum(np.maximum(*scales), 1e-12)
            residual = np.max(np.linalg.norm(f.reshape(x.shape), axis=-1), axis=1)
            size = np.maximum(np.max(np.abs(start).reshape(len(x), -1), axis=1), 1.0)
            far = np.max(np.abs(x).reshape(len(x), -1), axis=1) > BOUND * size
        return x, np.where(far, np.inf, residual / scale)

    def _within_limits(self, loop: ClosedLoop, offsets: np.ndarray) -> np.ndarray:
        """Bool (B,): the limits do not clip the command that holds ``offsets`` (B, A, D)."""
        w = np.zeros_like(offsets)[:, None]
        with np.errstate(all="ignore"):
            command = loop.acceleration(offsets[:, None], w)[:, 0]
            clipped = loop.acceleration(offsets[:, None], w, limited=True)[:, 0] - command
            held = np.max(np.linalg.norm(command, axis=-1), axis=1)
            return np.max(np.linalg.norm(clipped, axis=-1), axis=1) <= self.tol * np.maximum(1.0, held)

    def classify(self, design) -> dict[str, np.ndarray]:
        """Per-design figures (see :attr:`last`) for raw design vectors (B, n)."""
        loop = ClosedLoop(self.scenario, design, self.point)
        batch = loop.batch
        best_real = np.full(batch, np.inf)
        best_radius = np.full(batch, np.inf)
        found = np.zeros(batch, dtype=bool)
        calm = np.zeros(batch, dtype=bool)          # some equilibrium is not unstable (continuous)
        calm_sampled = np.zeros(batch, dtype=bool)  # ... as sampled
        for start in self._start_points():
            offsets, residual = self._solve(loop, np.repeat(start[None], batch, axis=0))
            ok = (np.isfinite(residual) & (residual <= self.tol)
                  & self._within_limits(loop, offsets))
            if not ok.any():
                continue
            index = np.flatnonzero(ok)
            sub = ClosedLoop(self.scenario, loop.design[index], self.point)
            rho = offsets[index]
            w = np.zeros_like(rho)
            d_r, d_v = sub.jacobian(rho)
            limit = sub.limit_jacobian(rho)
            command = sub.acceleration(rho[:, None], w[:, None], limited=True)[:, 0]
            plant = sub.plant
            rest_x, rest_u = plant.jacobian(rho, w, command)
            internal = plant.rest_internal(rho, w, command)
            f_x, f_u = ((rest_x, rest_u) if not plant.stateful
                        else plant.full_jacobian(rho, w, internal, command))
            a, _, gain = closed_loop_matrices(f_x, f_u, d_r, d_v, limit)
            phi_x, phi_u = plant.full_step_jacobian(rho, w, internal, command)
            phi = phi_x + phi_u @ gain
            stiffness = rest_x[:, :, :sub.size] + rest_u @ d_r
            tangent = (plant.rest_internal_jacobian(rho, w, command) @ (limit @ d_r)
                       if plant.stateful else None)
            for k, b in enumerate(index):
                _, pos = symmetries(rho[k], stiffness[k])
                kept = read_states(f_x[k], phi_x[k], 2 * sub.size)
                basis = symmetry_basis(pos, None if tangent is None else tangent[k], kept)
                a_k, phi_k = a[k][np.ix_(kept, kept)], phi[k][np.ix_(kept, kept)]
                real = float(np.max(np.linalg.eigvals(quotient(a_k, basis)).real))
                radius = float(np.max(np.abs(np.linalg.eigvals(quotient(phi_k, basis)))))
                scale = max(1.0, float(np.max(np.abs(np.linalg.eigvals(a_k)))))
                best_real[b] = min(best_real[b], real)
                best_radius[b] = min(best_radius[b], radius)
                calm[b] |= real <= STABILITY_TOL * scale
                calm_sampled[b] |= radius <= 1.0 + STABILITY_TOL
            found |= ok
        unstable = found & ~(calm_sampled if self.sampled else calm)
        self.last = {"found": found, "max_real": np.where(found, best_real, np.nan),
                     "spectral_radius": np.where(found, best_radius, np.nan), "unstable": unstable}
        return self.last

    def unstable(self, design) -> np.ndarray:
        """Bool (B,): the design's linearised loop is unstable; reject it before simulating.

        Parameters
        ----------
        design : array_like, shape (B, n) or (n,)
            Raw design vectors.
        """
        unstable = self.classify(design)["unstable"]
        self.checked += len(unstable)
        self.rejected += int(unstable.sum())
        return unstable
