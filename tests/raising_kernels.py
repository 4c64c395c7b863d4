"""A third party's plug-ins whose kernels raise, for tests/test_kernel_failures.py.

At module level so that a first compile's second process can import the kernels by
name (tests/ is on ``sys.path`` under pytest). All raise on both backends: the term
when its gain is above 1 and the guard when its own is (inside the compiled step
loop; the guard through a helper in another module), the metric at its value when
built with ``fail=True`` (in the compiled driver).
"""

from __future__ import annotations

import numpy as np

from formation.interfaces import ControllerTerm, Metric, column
from formation.kernels import MetricKernels, Packed, TermKernels, kernel
from formation.params import Param
from raising_helpers import check_gain


@kernel
def match_or_raise(i, gain, data, tune, velocities, leader_velocity):
    if gain > 1.0:
        raise ValueError("gain above 1")
    v, vl = velocities, leader_velocity
    ax = -gain * (v[i, 0] - vl[0])
    ay = -gain * (v[i, 1] - vl[1])
    az = -gain * (v[i, 2] - vl[2]) if v.shape[1] == 3 else 0.0
    return ax, ay, az


@kernel
def guarded(i, gain, data, tune):
    zero = check_gain(gain)
    return zero, zero, zero


@kernel
def count_update(data, tune, state):
    state[0] += 1.0


@kernel
def count_or_raise(data, tune, state):
    if data[0] > 0.0:
        raise ArithmeticError("asked to fail")
    return state[0]


class MatchOrRaise(ControllerTerm):
    """``-gain * (v_i - v_vl)``; raises for a gain above 1."""

    params = (Param("gain", "1/s", "leader velocity-match weight", role="gain", lower=0.0),)
    kernels = TermKernels(accelerate="raising_kernels:match_or_raise",
                          reads=("velocities", "leader_velocity"))

    def kernel_pack(self, layout):
        return Packed()

    def acceleration(self, ctx, params):
        if np.any(np.asarray(params["gain"]) > 1.0):
            raise ValueError("gain above 1")
        return -column(params["gain"]) * (ctx.velocities - ctx.leader_velocity[:, None, :])


class GuardOrRaise(ControllerTerm):
    """Nothing (zero acceleration); raises for a gain above 1, in a helper of another module."""

    params = (Param("gain", "-", "above 1: raise", role="gain", lower=0.0),)
    kernels = TermKernels(accelerate="raising_kernels:guarded", reads=())

    def kernel_pack(self, layout):
        return Packed()

    def acceleration(self, ctx, params):
        if np.any(np.asarray(params["gain"]) > 1.0):
            raise ValueError("guard gain above 1")
        return np.zeros_like(ctx.positions)


class CountOrRaise(Metric):
    """Observed steps; its value raises when built with ``fail=True``."""

    result_name = "observed_steps"
    params = (Param("fail", "-", "raise at the value", False, kind="bool"),)
    kernels = MetricKernels(update="raising_kernels:count_update",
                            value="raising_kernels:count_or_raise", reads=("state",))

    def kernel_pack(self, layout):
        return Packed([1.0 if self.fail else 0.0], state=1)

    def init_state(self, batch):
        return {"value": np.zeros(batch)}

    def update(self, ctx, params, state, dt):
        state["value"] += 1.0

    def value(self, state):
        if self.fail:
            raise ArithmeticError("asked to fail")
        return state["value"].copy()


def fail_in_a_worker():
    """A plug-in's failure raised in a worker process (tests/test_executors.py)."""
    from formation.errors import PluginFailure

    raise PluginFailure("controller.terms.swirl", "swirl", "formation-gusts", "ValueError: no",
                        group="terms")
