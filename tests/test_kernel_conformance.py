"""Kernel conformance: every registered plug-in's kernels give its numpy methods' results, bit
for bit, and kernels that do not are caught with a message that names them.

Each kernel is called from Python (numba compiles it on its own), as the generated step loop
calls it, on the kit's random contexts: see :mod:`formation.testing.kernels`.
"""

from __future__ import annotations

import numpy as np
import pytest

import formation.testing as kit
from formation.engine import fast
from formation.kernels import MetricKernels, NoKernel, Packed, ScheduleKernels, TermKernels, kernel
from formation.plugins.metrics import MinAgentDistance
from formation.plugins.schedules import LatchedDistanceSwitch
from formation.plugins.terms import LeaderVelocityMatch

pytestmark = pytest.mark.skipif(not fast.available(), reason="numba is not installed")

KERNEL_PLUGINS = kit.registered_kernel_plugins() if fast.available() else []


@pytest.mark.parametrize("group, name", [pytest.param(g, n, id=f"{g}:{n}")
                                         for g, n in KERNEL_PLUGINS])
def test_registered_kernels_are_bit_identical(group, name):
    report = kit.check_registered_kernels(group, name)[(group, name)]
    assert report.checks and report.configurations
    assert not report.skipped, report.skipped
    assert any("D=3" in c for c in report.checks) or group == "leaders"


def test_every_kernel_group_is_covered():
    groups = {g for g, _ in KERNEL_PLUGINS}
    assert groups == set(kit.KERNEL_GROUPS)
    assert len(KERNEL_PLUGINS) >= 25


# -- test doubles: a built-in term, metric and schedule with wrong kernels ----------------

_HERE = __name__


@kernel
def match_reassociated(i, gain, data, tune, velocities, leader_velocity):
    """``-gain v + gain v_l`` where numpy computes ``-gain (v - v_l)``: off in the last bits."""
    v, vl = velocities, leader_velocity
    pz = -gain * v[i, 2] + gain * vl[2] if v.shape[1] == 3 else 0.0
    return -gain * v[i, 0] + gain * vl[0], -gain * v[i, 1] + gain * vl[1], pz


@kernel
def match_flat(i, gain, data, tune, velocities, leader_velocity):
    """Right in 2-D, but forgets the third axis."""
    v, vl = velocities, leader_velocity
    return -gain * (v[i, 0] - vl[0]), -gain * (v[i, 1] - vl[1]), 0.0


@kernel
def match_scribbling(i, gain, data, tune, velocities, leader_velocity):
    """Right, but writes into the loop's velocities."""
    v, vl = velocities, leader_velocity
    x = -gain * (v[i, 0] - vl[0])
    velocities[i, 0] = 0.0
    pz = -gain * (v[i, 2] - vl[2]) if v.shape[1] == 3 else 0.0
    return x, -gain * (v[i, 1] - vl[1]), pz


_READS = ("velocities", "leader_velocity")


class ReassociatedMatch(LeaderVelocityMatch):
    kernels = TermKernels(accelerate=f"{_HERE}:match_reassociated", reads=_READS)


class FlatMatch(LeaderVelocityMatch):
    kernels = TermKernels(accelerate=f"{_HERE}:match_flat", reads=_READS)


class ScribblingMatch(LeaderVelocityMatch):
    kernels = TermKernels(accelerate=f"{_HERE}:match_scribbling", reads=_READS)


class MissingMatch(LeaderVelocityMatch):
    kernels = TermKernels(accelerate=f"{_HERE}:no_such_kernel", reads=_READS)


class PeekingMatch(LeaderVelocityMatch):
    kernels = TermKernels(accelerate=f"{_HERE}:match_flat", reads=("acceleration", "velocities"))


class OverridingMatch(ReassociatedMatch):
    """Overrides the numpy method below the class that declares the kernels: it has none."""

    def acceleration(self, ctx, params):
        return 1.0 * super().acceleration(ctx, params)


class WorldOnlyMatch(LeaderVelocityMatch):
    kernels = TermKernels(accelerate="formation.plugins.terms_kernels:velocity_match", reads=_READS)

    def kernel_pack(self, layout):
        if layout.dim == 3:
            raise NoKernel("no kernel in 3-D")
        return Packed()


@kernel
def min_start_zero(data, tune, state):
    """Forgets that a minimum starts at +inf (the state stays 0)."""
    state[0] = 0.0


class ZeroStartMinDistance(MinAgentDistance):
    kernels = MetricKernels(update="formation.plugins.metrics_kernels:min_agent_update",
                            value="formation.plugins.metrics_kernels:value",
                            start=f"{_HERE}:min_start_zero",
                            reads=("state", "closest_pair_distance"))


@kernel
def unlatched(data, tune, state, leader_obstacle_distance):
    """Avoidance only while near: forgets the latch."""
    return 1 if leader_obstacle_distance < tune[0] else 0


class UnlatchedSwitch(LatchedDistanceSwitch):
    kernels = ScheduleKernels(select=f"{_HERE}:unlatched",
                              reads=("state", "leader_obstacle_distance"))


def kernel_failure(component, **kwargs) -> str:
    with pytest.raises(AssertionError) as caught:
        kit.check_kernels(component, **kwargs)
    return str(caught.value)


def test_a_wrong_kernel_is_caught_and_named():
    message = kernel_failure(ReassociatedMatch())
    for words in ("ReassociatedMatch kernel 'accelerate'", f"{_HERE}:match_reassociated",
                  "acceleration()", "seed=", "D=", "O=", "candidate", "agent", "largest difference",
                  "bit-identical"):
        assert words in message, message


def test_a_wrong_kernel_within_a_tolerance_passes():
    report = kit.check_kernels(ReassociatedMatch(), rtol=kit.THIRD_PARTY_RTOL)
    assert report.checks and not report.skipped


def test_a_kernel_wrong_in_3d_names_the_dimension():
    kit.check_kernels(FlatMatch(), dims=(2,))
    message = kernel_failure(FlatMatch())
    assert "D=3" in message and "axis z" in message and f"{_HERE}:match_flat" in message, message
    assert "largest difference" in message


def test_a_kernel_writing_into_its_input_is_caught():
    message = kernel_failure(ScribblingMatch(), dims=(2,))
    assert "match_scribbling" in message and "wrote into its argument 'velocities'" in message, \
        message


def test_a_metric_kernel_with_a_wrong_start_is_caught():
    message = kernel_failure(ZeroStartMinDistance())
    assert "ZeroStartMinDistance kernels 'start', 'update', 'value'" in message, message
    assert f"{_HERE}:min_start_zero" in message and "value()" in message, message
    assert "step 0" in message and "seed=0" in message, message


def test_a_schedule_kernel_that_loses_its_state_is_caught():
    message = kernel_failure(UnlatchedSwitch(switch_distance=16.0))
    assert "UnlatchedSwitch kernel 'select'" in message and "select()" in message, message
    assert "step" in message, message


def test_kernels_the_backend_cannot_use_fail():
    assert "does not import" in kernel_failure(MissingMatch())
    message = kernel_failure(PeekingMatch())
    assert "cannot use" in message and "'acceleration'" in message, message


def test_what_runs_on_numpy_is_skipped():
    assert kit.check_kernels(OverridingMatch()).skipped[0].startswith(
        "OverridingMatch: overrides acceleration()")
    report = kit.check_kernels(WorldOnlyMatch())
    assert report.checks and all("D=2" in c for c in report.checks)
    assert report.skipped and all("no kernel in 3-D" in s for s in report.skipped)

    class NoKernels(LeaderVelocityMatch):
        kernels = None

    assert "no kernels" in kit.check_kernels(NoKernels()).skipped[0]


def test_check_kernels_wants_an_instance():
    with pytest.raises(TypeError, match="check_plugin_kernels"):
        kit.check_kernels(LeaderVelocityMatch)
    report = kit.check_plugin_kernels(LeaderVelocityMatch, seeds=(0,))
    assert report.configurations == [{}]


def test_derived_reads_follow_the_loop():
    from formation.testing.kernels import closest_pair_distance, min_clearance

    r = np.array([[0.0, 0.0, 0.0], [3.0, 4.0, 0.0], [1.0, 1.0, 1.0]])
    assert closest_pair_distance(r) == np.sqrt(3.0)
    assert closest_pair_distance(r[:1]) == np.inf
    assert np.isnan(closest_pair_distance(np.array([[np.nan, 0.0], [1.0, 1.0], [5.0, 5.0]])))
    assert min_clearance(np.zeros((0, 4)), np.zeros(0)) == np.inf
    assert min_clearance(np.array([[5.0, 7.0], [4.0, 9.0]]), np.array([2.0, 3.0])) == 1.0


def test_check_plugin_runs_the_kernel_checks_of_a_class_that_declares_kernels():
    """A kernel that computes another thing than its numpy method fails check_plugin itself,
    not only check_plugin_kernels (issue 27)."""
    with pytest.raises(AssertionError, match="accelerate"):
        kit.check_plugin(FlatMatch, dims=(3,))
    report = kit.check_plugin(LeaderVelocityMatch)
    assert report.kernels is not None and report.kernels.checks
    assert report.checks[-1].startswith("kernels: ")
