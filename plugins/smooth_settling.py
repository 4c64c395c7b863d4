"""A settling time continuous in the design: the paper's count, with the band crossings
located between samples (issue 30).

The paper's settling time (:class:`~formation.plugins.metrics.PaperSettling`) counts whole
steps: it moves in 0.1 s quanta, so a finite-difference gradient of it is zero or a cliff,
and which way a gradient method goes hangs on last-bit differences of the simulation. This
metric measures the same thing as a continuous function: with the velocity error ``E``
linear between two observed samples, it integrates the time ``E >= tolerance`` over the
paper's window (from the gain switch to the first settled sample after the leader's
passage),

    sum over the window's intervals [t_k, t_{k+1}] of dt * (share of it with E >= tolerance)

where an interval with both samples outside the band counts ``dt``, one with both inside
``0``, and one that crosses the band the share of ``dt`` on the outer side of the crossing,
``(E_k - tol) / (E_k - E_{k+1})`` leaving (or the mirror entering). A crossing sample moving
across the tolerance moves the value continuously. It reports ``interpolated_settling_time``
beside the scenario's own ``settling_time``; an optimiser minimises it with
``objective.metric: interpolated_settling_time`` while every table still shows the paper's
staircase. Use the settling metric's tolerance (the run stops when that one settles).
"""

from __future__ import annotations

import numpy as np

from formation.interfaces import Metric
from formation.kernels import MetricKernels, Packed
from formation.params import Param
from formation.plugins.metrics import _error_scratch, formation_velocity_error

_K = "formation.plugins.smooth_settling_kernels:"


def band_share(before: np.ndarray, after: np.ndarray, tolerance: float) -> np.ndarray:
    """Share of an interval with ``E >= tolerance``, ``E`` linear from ``before`` to ``after``.

    Parameters
    ----------
    before, after : ndarray, shape (B,)
    tolerance : float

    Returns
    -------
    ndarray, shape (B,), in [0, 1] (1 where either end is not finite)
    """
    out_before, out_after = before >= tolerance, after >= tolerance
    with np.errstate(invalid="ignore", divide="ignore"):
        leaving = (before - tolerance) / (before - after)
        entering = (after - tolerance) / (after - before)
    share = np.where(out_before & out_after, 1.0, 0.0)
    share = np.where(out_before & ~out_after, leaving, share)
    share = np.where(~out_before & out_after, entering, share)
    finite = np.isfinite(before) & np.isfinite(after)
    return np.where(finite, share, 1.0)


class InterpolatedSettling(Metric):
    """The paper's settling time with the band crossings interpolated: continuous in the design.

    Parameters
    ----------
    tolerance : float, m/s
        The band on the velocity error (the settling metric's: published 0.05 m/s).
    """

    result_name = "interpolated_settling_time"
    unit = "s"
    params = (Param("tolerance", "m/s", "band on the velocity error (the settling metric's)", 0.05,
                    lower=0.0, lower_open=True),)
    kernels = MetricKernels(start=_K + "start", update=_K + "update", value=_K + "value",
                            reads=("state", "dt", "mode", "leader_passed", "velocities",
                                   "leader_velocity", "scratch", "sum_workspace"))

    def kernel_pack(self, layout):
        """(tolerance); state (value, done, previous error, previous step counted)."""
        return Packed([self.tolerance], state=4, scratch=_error_scratch(layout))

    def init_state(self, batch):
        return {"value": np.zeros(batch), "done": np.zeros(batch, dtype=bool),
                "previous": np.full(batch, np.nan), "open": np.zeros(batch, dtype=bool)}

    def update(self, ctx, params, state, dt):
        error = formation_velocity_error(ctx.velocities, ctx.leader_velocity)
        counted = state["open"]
        share = band_share(state["previous"], error, self.tolerance)
        state["value"][counted] += (share * dt)[counted]
        state["done"] |= ctx.leader_passed & (error < self.tolerance)
        state["open"] = ~state["done"] & (ctx.mode > 0)
        state["previous"] = error

    def value(self, state):
        return np.where(state["done"], state["value"], np.nan)
