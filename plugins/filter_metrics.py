"""Metrics of the safety filter: what it did over a run, read from the step context.

Each reads the fields the engine records after the filter
(``ctx.filter_active``, ``ctx.filter_change``, ``ctx.filter_infeasibility``,
``ctx.barrier``); in a scenario without a filter they are ``None`` and the
metrics report that nothing happened (``min_barrier`` is then ``nan``).
Their kernels (:mod:`formation.plugins.filter_kernels`) read the same
quantities from the compiled loop, which holds zeros (and a ``nan``
barrier) when there is no filter.
"""

from __future__ import annotations

import numpy as np

from formation.interfaces import Metric
from formation.kernels import MetricKernels, Packed

_K = "formation.plugins.filter_kernels:"


class MinBarrier(Metric):
    """Lowest barrier value the safety filter saw over the run, in m (below 0: inside a margin)."""

    result_name = "min_barrier"
    unit = "m"
    sense = "max"
    kernels = MetricKernels(update=_K + "min_barrier_update", value=_K + "value",
                            start=_K + "start_nan", reads=("state", "barrier"))

    def kernel_pack(self, layout):
        return Packed(state=1)

    def init_state(self, batch):
        return {"value": np.full(batch, np.nan)}

    def update(self, ctx, params, state, dt):
        if ctx.barrier is not None:
            np.fmin(state["value"], ctx.barrier, out=state["value"])


class FilterActiveSteps(Metric):
    """Steps on which the safety filter changed at least one agent's command."""

    result_name = "filter_active_steps"
    unit = "steps"
    kernels = MetricKernels(update=_K + "active_steps_update", value=_K + "value",
                            reads=("state", "filter_active"))

    def kernel_pack(self, layout):
        return Packed(state=1)

    def init_state(self, batch):
        return {"value": np.zeros(batch)}

    def update(self, ctx, params, state, dt):
        if ctx.filter_active is not None:
            state["value"] += np.any(ctx.filter_active, axis=1)


class FilterInfeasibleSteps(Metric):
    """Steps on which the safety filter could not meet every barrier constraint for some agent."""

    result_name = "filter_infeasible_steps"
    unit = "steps"
    kernels = MetricKernels(update=_K + "infeasible_steps_update", value=_K + "value",
                            reads=("state", "filter_infeasibility"))

    def kernel_pack(self, layout):
        return Packed(state=1)

    def init_state(self, batch):
        return {"value": np.zeros(batch)}

    def update(self, ctx, params, state, dt):
        if ctx.filter_infeasibility is not None:
            state["value"] += np.any(ctx.filter_infeasibility > 0.0, axis=1)


class FilterPeakInfeasibility(Metric):
    """Largest violation of a barrier constraint by a filtered command over the run, m/s^2 (0: always feasible)."""

    result_name = "filter_peak_infeasibility"
    unit = "m/s^2"
    kernels = MetricKernels(update=_K + "peak_infeasibility_update", value=_K + "value",
                            reads=("state", "filter_infeasibility"))

    def kernel_pack(self, layout):
        return Packed(state=1)

    def init_state(self, batch):
        return {"value": np.zeros(batch)}

    def update(self, ctx, params, state, dt):
        if ctx.filter_infeasibility is not None and ctx.filter_infeasibility.shape[1]:
            np.maximum(state["value"], np.max(ctx.filter_infeasibility, axis=1), out=state["value"])


class FilterMeanChange(Metric):
    """Mean change the safety filter made to an agent's command, over the agent-steps it changed, m/s^2."""

    result_name = "filter_mean_change"
    unit = "m/s^2"
    kernels = MetricKernels(update=_K + "mean_change_update", value=_K + "value",
                            reads=("state", "filter_change", "filter_active", "sum_workspace"))

    def kernel_pack(self, layout):
        """state: (value, sum, count)."""
        return Packed(state=3)

    def init_state(self, batch):
        return {"value": np.zeros(batch), "sum": np.zeros(batch), "count": np.zeros(batch)}

    def update(self, ctx, params, state, dt):
        if ctx.filter_change is not None:
            state["sum"] += np.sum(ctx.filter_change, axis=1)
            state["count"] += np.sum(ctx.filter_active, axis=1)
            np.divide(state["sum"], state["count"], out=state["value"], where=state["count"] > 0)


class FilterPeakChange(Metric):
    """Largest change the safety filter made to an agent's command over the run, m/s^2."""

    result_name = "filter_peak_change"
    unit = "m/s^2"
    kernels = MetricKernels(update=_K + "peak_change_update", value=_K + "value",
                            reads=("state", "filter_change"))

    def kernel_pack(self, layout):
        return Packed(state=1)

    def init_state(self, batch):
        return {"value": np.zeros(batch)}

    def update(self, ctx, params, state, dt):
        if ctx.filter_change is not None and ctx.filter_change.shape[1]:
            np.maximum(state["value"], np.max(ctx.filter_change, axis=1), out=state["value"])
