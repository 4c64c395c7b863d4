"""The conformance kit: every registered plug-in passes it, and broken plug-ins fail it clearly."""

from __future__ import annotations

import numpy as np
import pytest

import formation.testing as kit
from formation.interfaces import (ControllerTerm, Dynamics, FailureCheck, Leader,
                                  Limits, Metric, Obstacle, SettlingMetric)
from formation.params import REQUIRED, Param
from formation.plugins.dynamics import DoubleIntegrator
from formation.plugins.metrics import MinAgentDistance, PaperSettling
from formation.plugins.obstacles import Circle
from formation.plugins.schedules import LatchedDistanceSwitch
from formation.plugins.terms import VelocityConsensus
from formation.registry import Entry, Registry

PLUGINS = kit.registered_plugins(exclude=())


KNOWN_BUGS: dict = {}
"""(group, name) -> (reason, strict), for a registered plug-in known to break the contract.

``strict=False`` where the failure is random (it may pass by chance)."""


def _param(group, name):
    marks = []
    if (group, name) in KNOWN_BUGS:
        reason, strict = KNOWN_BUGS[(group, name)]
        marks.append(pytest.mark.xfail(strict=strict, reason=reason))
    return pytest.param(group, name, id=f"{group}:{name}", marks=marks)


@pytest.mark.parametrize("group, name", [_param(g, n) for g, n in PLUGINS if g != kit.FILTERS])
def test_registered_plugin_conforms(group, name):
    # the kernel comparisons of each built-in are tests/test_kernel_conformance.py's
    reports = kit.check_registered(group, name, kernels=False)
    report = reports[(group, name)]
    assert report.checks and report.configurations


def test_every_group_is_covered():
    groups = {g for g, _ in PLUGINS}
    assert groups == set(kit.INTERFACES) | {kit.OPTIMISERS, kit.FILTERS}
    assert len(PLUGINS) >= 32


# -- a correct third-party term, and broken variants of it ---------------------------

class GoodTerm(ControllerTerm):
    """Pull towards the leader's velocity, scaled by a tunable factor."""

    params = (Param("gain", "1/s", "weight", role="gain", lower=0.0),
              Param("factor", "-", "scale", 1.0, lower=0.0, upper=10.0, role="tunable"),
              Param("label", "-", "a name", "x", kind="str", choices=("x", "y")))

    def acceleration(self, ctx, params):
        scale = (params["gain"] * params["factor"])[:, None, None]
        return -scale * (ctx.velocities - ctx.leader_velocity[:, None, :])


def broken(base, **methods):
    return type(base.__name__.replace("Good", "Bad"), (base,), methods)


def fails(cls, *words, **kwargs):
    with pytest.raises(AssertionError) as caught:
        kit.check_plugin(cls, **kwargs)
    message = str(caught.value)
    for word in words:
        assert word in message, message
    return message


def test_a_correct_term_passes_and_reports():
    report = kit.check_plugin(GoodTerm)
    assert report.group == "terms"
    assert report.configurations == [{}]
    assert any("batch equals one-by-one" in c for c in report.checks)
    assert "GoodTerm (terms)" in str(report)


def test_wrong_shape():
    bad = broken(GoodTerm, acceleration=lambda self, ctx, params: ctx.velocities[..., 0])
    fails(bad, "BadTerm.acceleration returned shape (3, 4) but the contract is (B, A, D) = (3, 4, 2)")


def test_wrong_dtype():
    bad = broken(GoodTerm, acceleration=lambda self, ctx, params:
                 GoodTerm.acceleration(self, ctx, params).astype(np.float32))
    fails(bad, "returned dtype float32 but the contract is float64")


def test_not_an_array():
    bad = broken(GoodTerm, acceleration=lambda self, ctx, params: ctx.velocities.tolist())
    fails(bad, "returned list but the contract is a numpy array")


def test_non_finite_output():
    def acceleration(self, ctx, params):
        out = GoodTerm.acceleration(self, ctx, params)
        out[-1, 2, 0] = np.inf
        return out
    fails(broken(GoodTerm, acceleration=acceleration), "non-finite value", "on valid input")


def test_mutating_an_input():
    def acceleration(self, ctx, params):
        ctx.velocities -= ctx.leader_velocity[:, None, :]
        return -ctx.velocities * params["gain"][:, None, None]
    fails(broken(GoodTerm, acceleration=acceleration), "mutated its input ctx.velocities")


def test_mutating_a_shared_cache():
    def acceleration(self, ctx, params):
        d = ctx.distances
        d[np.isinf(d)] = 0.0
        return GoodTerm.acceleration(self, ctx, params)
    fails(broken(GoodTerm, acceleration=acceleration), "mutated the shared ctx.distances")


def test_mutating_params():
    def acceleration(self, ctx, params):
        params["gain"] *= 1.0
        return GoodTerm.acceleration(self, ctx, params)
    fails(broken(GoodTerm, acceleration=acceleration), "wrote into one of its input arrays")


def test_write_and_undo_is_caught_by_read_only_inputs():
    def acceleration(self, ctx, params):
        ctx.positions[0, 0, 0] += 1.0
        ctx.positions[0, 0, 0] -= 1.0
        return GoodTerm.acceleration(self, ctx, params)
    fails(broken(GoodTerm, acceleration=acceleration), "wrote into one of its input arrays",
          "read-only")


def test_candidates_influencing_each_other():
    def acceleration(self, ctx, params):
        out = GoodTerm.acceleration(self, ctx, params)
        return out - out.mean(axis=0)
    fails(broken(GoodTerm, acceleration=acceleration), "for candidate 0 differs when simulated alone",
          "batch of one")


def test_nondeterministic_output():
    rng = np.random.default_rng(0)
    bad = broken(GoodTerm, acceleration=lambda self, ctx, params:
                 GoodTerm.acceleration(self, ctx, params) + rng.normal())
    fails(bad, "changed between two calls on the same input")


def test_a_3d_only_failure_names_the_dimension():
    def acceleration(self, ctx, params):
        if ctx.positions.shape[-1] == 3:
            return ctx.velocities[..., :2].copy()
        return GoodTerm.acceleration(self, ctx, params)
    fails(broken(GoodTerm, acceleration=acceleration), "(3, 4, 3)", "D=3")


def test_conformance_dims_restricts_the_check():
    def acceleration(self, ctx, params):
        assert ctx.positions.shape[-1] == 2
        return GoodTerm.acceleration(self, ctx, params)
    planar = type("PlanarTerm", (GoodTerm,), {"acceleration": acceleration, "conformance_dims": (2,)})
    report = kit.check_plugin(planar)
    assert all("D=3" not in c for c in report.checks)


# -- parameters ---------------------------------------------------------------------

def test_accepting_unknown_keywords_fails():
    class Lenient(GoodTerm):
        def __init__(self, **kwargs):
            kwargs.pop("no_such_parameter_xyz", None)
            super().__init__(**kwargs)
    fails(Lenient, "no_such_parameter_xyz=1.0, an unknown keyword", "was accepted; expected PluginError")


def test_raising_the_wrong_error_fails():
    class Strict(GoodTerm):
        def __init__(self, **kwargs):
            if "no_such_parameter_xyz" in kwargs:
                raise TypeError("unexpected keyword")
            super().__init__(**kwargs)
    fails(Strict, "raised TypeError", "expected PluginError")


def test_unserialisable_parameters_fail():
    class NumpyValues(GoodTerm):
        def get_params(self):
            out = super().get_params()
            out["factor"] = np.float64(out["factor"])
            return out
    fails(NumpyValues, "is not YAML-serialisable", "use plain float")


def test_parameters_that_do_not_round_trip_fail():
    class Doubling(GoodTerm):
        def get_params(self):
            out = super().get_params()
            out["factor"] = self.factor * 2.0
            return out
    fails(Doubling, "(**p).get_params() != p")


def test_get_params_missing_a_parameter_fails():
    class Forgetful(GoodTerm):
        def get_params(self):
            out = super().get_params()
            out.pop("label")
            return out
    fails(Forgetful, "get_params returned keys", "label")


def test_required_parameter_needs_a_sample():
    class NeedsRadius(GoodTerm):
        params = GoodTerm.params + (Param("radius", "m", "r", REQUIRED, lower=0.0),)
    fails(NeedsRadius, "required parameter(s) radius", "conformance_params")
    assert kit.check_plugin(NeedsRadius, params={"radius": 2.0}).configurations == [{"radius": 2.0}]
    sampled = type("Sampled", (NeedsRadius,), {"conformance_params": {"radius": 1.0}})
    assert kit.check_plugin(sampled).configurations == [{"radius": 1.0}]
    listed = type("Listed", (NeedsRadius,), {"conformance_params": classmethod(
        lambda cls: [{"radius": 1.0}, {"radius": 3.0, "label": "y"}])})
    assert len(kit.check_plugin(listed).configurations) == 2


def test_sample_parameters_that_do_not_build_fail():
    fails(GoodTerm, "must build an instance", params={"factor": 50.0})


def test_interval_not_enforced_fails():
    class Unchecked(GoodTerm):
        def __init__(self, **kwargs):
            factor = kwargs.pop("factor", 1.0)
            super().__init__(**kwargs)
            self.factor = factor
    fails(Unchecked, "factor=", "outside", "expected PluginError")


def test_gains_only_on_terms():
    class GainedCheck(FailureCheck):
        reason = "x"
        params = (Param("gain", "-", "w", role="gain"),)

        def failed(self, ctx):
            return np.zeros(ctx.batch, dtype=bool)
    fails(GainedCheck, "only controller terms get gains")


def test_group_mismatch_and_unknown_class():
    fails(VelocityConsensus, "does not subclass Metric", group="metrics")
    with pytest.raises(AssertionError, match="subclasses none of the interfaces"):
        kit.check_plugin(type("Plain", (), {}))
    with pytest.raises(AssertionError, match="is abstract"):
        kit.check_plugin(ControllerTerm)
    with pytest.raises(TypeError):
        kit.check_plugin(VelocityConsensus())


# -- other groups --------------------------------------------------------------------

def test_schedule_mode_out_of_range():
    class Wild(LatchedDistanceSwitch):
        def select(self, ctx, params, state):
            return super().select(ctx, params, state) * 2
    fails(Wild, "select returned mode", "outside range(len(modes)) = range(2)")


def test_schedule_float_modes():
    class Floaty(LatchedDistanceSwitch):
        def select(self, ctx, params, state):
            return super().select(ctx, params, state).astype(float)
    fails(Floaty, "dtype float64 but the contract is an integer dtype")


def test_schedule_reading_the_mode_it_chooses():
    class Circular(LatchedDistanceSwitch):
        def select(self, ctx, params, state):
            return ctx.mode.copy()
    with pytest.raises((AssertionError, AttributeError)):
        kit.check_plugin(Circular)


def test_schedule_bad_modes():
    fails(type("NoModes", (LatchedDistanceSwitch,), {"modes": ()}), "non-empty tuple of unique mode names")


def test_state_not_per_candidate():
    class Scalar(MinAgentDistance):
        def init_state(self, batch):
            return {"value": np.full(batch, np.inf), "count": np.zeros(1)}
    fails(Scalar, "init_state(3)['count'] has shape (1,)", "lead with the batch")


def test_metric_coupling_candidates():
    class Coupled(MinAgentDistance):
        def update(self, ctx, params, state, dt):
            super().update(ctx, params, state, dt)
            state["value"][:] = state["value"].min()
    fails(Coupled, "differs when simulated alone", "synthetic run")


def test_metric_state_compaction():
    class Positional(MinAgentDistance):
        """Keeps a running count in a per-candidate array, but indexes by absolute position."""

        def init_state(self, batch):
            return {"value": np.full(batch, np.inf), "slot": np.arange(batch, dtype=float)}

        def update(self, ctx, params, state, dt):
            super().update(ctx, params, state, dt)
            state["value"] = state["value"] + 0.0 * state["slot"] + (len(state["slot"]) == 2) * 1.0
    fails(Positional, "compacted")


def test_settling_metric_must_use_settling_time():
    fails(type("Renamed", (PaperSettling,), {"result_name": "time_to_settle"}),
          "result_name must be 'settling_time'")
    fails(type("Thief", (MinAgentDistance,), {"result_name": "settling_time"}), "reserved")


def test_partial_must_not_decrease():
    class Shrinking(PaperSettling):
        def partial(self, state):
            return -state["value"]
    fails(Shrinking, "partial decreased during a run")


def test_update_returning_a_value():
    class Returns(MinAgentDistance):
        def update(self, ctx, params, state, dt):
            super().update(ctx, params, state, dt)
            return state
    fails(Returns, "update returned")


def test_dynamics_in_place():
    class InPlace(DoubleIntegrator):
        def step(self, positions, velocities, acceleration, dt, params):
            positions += velocities * dt
            return positions, velocities + acceleration * dt
    fails(InPlace, "step mutated its input positions")


def test_dynamics_returning_its_input():
    class Lazy(DoubleIntegrator):
        def step(self, positions, velocities, acceleration, dt, params):
            return positions + velocities * dt, velocities
    fails(Lazy, "returned velocities sharing memory with its input velocities")


def test_dynamics_losing_velocity():
    class Sticky(DoubleIntegrator):
        def step(self, positions, velocities, acceleration, dt, params):
            return positions + velocities * dt, velocities * 0.9 + acceleration * dt
    fails(Sticky, "zero input must keep velocity", params={})


def test_leader_rows_differ():
    class Spread(Leader):
        def state(self, t, batch):
            return np.arange(2.0 * batch).reshape(batch, 2) + t, np.ones((batch, 2))
    fails(Spread, "rows differ")


def test_leader_velocity_is_not_the_derivative():
    class Jumpy(Leader):
        def state(self, t, batch):
            return np.full((batch, 2), 2.0 * t), np.ones((batch, 2))
    fails(Jumpy, "is not the derivative of its position")


def test_leader_reusing_its_buffer():
    class Buffered(Leader):
        def __init__(self, **kwargs):
            super().__init__(**kwargs)
            self.buffer = np.zeros((8, 2))

        def state(self, t, batch):
            self.buffer[:batch] = t
            return self.buffer[:batch], np.ones((batch, 2))
    fails(Buffered, "later calls modified")


def test_obstacle_direction_not_unit():
    class Loose(Circle):
        def measure(self, positions, t, params):
            distance, direction = super().measure(positions, t, params)
            return distance, direction * 2.0
    fails(Loose, "must be unit vectors")


def test_obstacle_direction_inwards():
    class Inward(Circle):
        def measure(self, positions, t, params):
            distance, direction = super().measure(positions, t, params)
            return distance, -direction
    fails(Inward, "points towards the core")


def test_obstacle_without_radius():
    class NoRadius(Obstacle):
        def measure(self, positions, t, params):
            return np.ones(positions.shape[:2]), np.zeros_like(positions)
    fails(NoRadius, "radius must be a finite number")


def test_limits_that_amplify():
    class Booster(Limits):
        def limit(self, acceleration, velocities):
            return acceleration * 2.0, np.ones(acceleration.shape[:2], dtype=bool)
    fails(Booster, "increased a command norm")


def test_limits_that_change_unsaturated_commands():
    class Sneaky(Limits):
        def limit(self, acceleration, velocities):
            return acceleration * 0.5, np.zeros(acceleration.shape[:2], dtype=bool)
    fails(Sneaky, "reports as not saturated")


def test_check_without_reason():
    class Silent(FailureCheck):
        reason = ""

        def failed(self, ctx):
            return np.zeros(ctx.batch, dtype=bool)
    fails(Silent, "reason must be a non-empty string")


def test_check_returning_ints():
    class Counting(FailureCheck):
        reason = "too close"

        def failed(self, ctx):
            return (np.min(ctx.distances, axis=(1, 2)) < 2.0).astype(int)
    fails(Counting, "failed returned dtype int64 but the contract is bool")


def test_third_party_dynamics_and_metric_pass():
    class Euler(Dynamics):
        def step(self, positions, velocities, acceleration, dt, params):
            return positions + velocities * dt, velocities + acceleration * dt

    class Spread(Metric):
        result_name = "max_spread"
        unit = "m"

        def init_state(self, batch):
            return {"value": np.zeros(batch)}

        def update(self, ctx, params, state, dt):
            np.maximum(state["value"], np.max(ctx.leader_distance, axis=1), out=state["value"])

    class Settle(SettlingMetric):
        result_name = "settling_time"

        def init_state(self, batch):
            return {"value": np.zeros(batch), "done": np.zeros(batch, dtype=bool)}

        def error(self, positions, velocities, leader_position, leader_velocity):
            return np.sqrt(np.sum((velocities - leader_velocity[..., None, :]) ** 2, axis=(-2, -1)))

        def update(self, ctx, params, state, dt):
            e = self.error(ctx.positions, ctx.velocities, ctx.leader_position, ctx.leader_velocity)
            state["done"] |= ctx.leader_passed & (e < 0.1)
            state["value"][~state["done"]] += dt

        def done(self, state):
            return state["done"]

    for cls in (Euler, Spread, Settle):
        kit.check_plugin(cls)


# -- check_registered and the helpers --------------------------------------------------

class FakeEntryPoint:
    def __init__(self, obj=None, error=None):
        self.obj, self.error = obj, error

    def load(self):
        if self.error:
            raise self.error
        return self.obj


def test_check_registered_reports_every_failure_with_its_distribution():
    bad = broken(GoodTerm, acceleration=lambda self, ctx, params: ctx.velocities[..., 0])
    reg = Registry(entries=[
        Entry("terms", "good", "good:GoodTerm", "good-dist", FakeEntryPoint(GoodTerm)),
        Entry("terms", "bad", "bad:BadTerm", "bad-dist", FakeEntryPoint(bad)),
        Entry("terms", "gone", "gone:Term", "gone-dist", FakeEntryPoint(error=ImportError("no"))),
        Entry("metrics", "m", "m:M", "good-dist", FakeEntryPoint(MinAgentDistance)),
    ])
    with pytest.raises(AssertionError) as caught:
        kit.check_registered(registry=reg)
    message = str(caught.value)
    assert "2 of 4 plug-in(s) fail" in message
    assert "terms:bad (distribution 'bad-dist', bad:BadTerm)" in message
    assert "terms:gone (distribution 'gone-dist'" in message and "failed to load" in message
    assert "terms:good" not in message
    assert set(kit.check_registered("metrics", registry=reg)) == {("metrics", "m")}
    with pytest.raises(AssertionError, match="no plug-in named 'nope'"):
        kit.check_registered("terms", "nope", registry=reg)


def test_registered_plugins_leave_out_optimisers_unless_asked():
    reg = Registry(entries=[Entry("optimisers", "o", "o:O", "d", FakeEntryPoint(object)),
                            Entry("terms", "t", "t:T", "d", FakeEntryPoint(GoodTerm))])
    assert kit.registered_plugins(registry=reg) == [("terms", "t")]
    assert kit.registered_plugins(registry=reg, exclude=()) == [("terms", "t"), ("optimisers", "o")]
    assert kit.registered_plugins("optimisers", registry=reg) == [("optimisers", "o")]


@pytest.mark.parametrize("dim, obstacles", [(2, 0), (2, 2), (3, 1)])
def test_make_context_is_valid(dim, obstacles):
    ctx = kit.make_context(1, dim=dim, obstacles=obstacles)
    assert ctx.positions.shape == ctx.velocities.shape == ctx.acceleration.shape == (3, 4, dim)
    assert ctx.obstacle_distance.shape == (3, obstacles, 4)
    assert ctx.obstacle_direction.shape == (3, obstacles, 4, dim)
    assert ctx.mode.dtype == np.int64 and ctx.saturated.dtype == bool
    assert np.min(ctx.distances) > 2.0                       # agents apart
    if obstacles:
        assert np.min(ctx.clearance) > 0.0                   # outside every obstacle
    else:
        assert np.all(np.isinf(ctx.leader_obstacle_distance)) and ctx.leader_passed.all()
    term = kit.make_context(1, stage="control")
    assert term.mode is not None and term.acceleration is None
    schedule = kit.make_context(1, stage="schedule")
    assert schedule.mode is None


def test_make_run_passes_the_obstacle():
    run = kit.make_run(2, obstacles=1)
    assert len(run) == kit.RUN_STEPS
    passed = np.array([ctx.leader_passed for ctx in run])
    assert not passed[0].any() and passed[-1].all()
    assert np.all(np.diff(passed.astype(int), axis=0) >= 0)
    modes = np.array([ctx.mode for ctx in run])
    assert modes[0].tolist() == [0, 0, 0] and modes[-1].tolist() == [1, 1, 1]
    assert min(np.min(ctx.clearance) for ctx in run) > 0.0


def test_sample_parameters_sized_for_other_agents_fail():
    class PerAgent(GoodTerm):
        params = GoodTerm.params + (Param("weights", "-", "one per agent", [1.0, 1.0],
                                          kind="vector"),)

        def check_dimensions(self, agents, dim):
            if len(self.weights) != agents:
                raise ValueError(f"weights: expected {agents} values, got {len(self.weights)}")
    fails(PerAgent, "check_dimensions(4, 2) refused the sample parameters", "weights: expected 4")
    kit.check_plugin(PerAgent, params={"weights": [1.0, 2.0, 3.0, 4.0]})


# -- optimisers ------------------------------------------------------------------------

from formation.optimiser import Optimiser  # noqa: E402
from formation.studies.problem import BudgetExhausted  # noqa: E402


class GoodOptimiser(Optimiser):
    """Seeded uniform batches within the bounds."""

    params = (Param("batch", "-", "points per evaluation", 5, kind="int", lower=1),)

    def search(self, problem, x0, budget, rng):
        problem.evaluate(x0)
        while problem.remaining > 0:
            problem.evaluate(rng.uniform(problem.lower, problem.upper, (self.batch, problem.n_var)))
        return None


def test_a_correct_optimiser_passes():
    report = kit.check_plugin(GoodOptimiser)
    assert report.group == "optimisers"
    assert any("penalty problem" in c for c in report.checks)
    assert any("constraint problem" in c for c in report.checks)
    assert any("same seed" in c for c in report.checks)
    kit.check_optimiser(GoodOptimiser, {"batch": 1}, budget=7)


def test_optimiser_on_a_real_scenario(base_path):
    import formation

    scenario = formation.load_scenario(base_path, {"time.horizon": 3.0})
    report = kit.check_optimiser(GoodOptimiser, scenario=scenario, budget=6)
    assert any("scenario problem" in c for c in report.checks)


def test_optimiser_leaving_the_bounds():
    class Wild(GoodOptimiser):
        def search(self, problem, x0, budget, rng):
            problem.evaluate(problem.upper + 1.0)
    fails(Wild, "evaluate was called with a = 11.0 outside its bounds [0, 10]")


def test_optimiser_with_a_wrong_batch_shape():
    class Transposed(GoodOptimiser):
        def search(self, problem, x0, budget, rng):
            problem.evaluate(rng.uniform(problem.lower, problem.upper, (4, problem.n_var)).T)
    fails(Transposed, "shape (3, 4)", "(B, n) = (B, 3)")


def test_optimiser_ignoring_the_budget():
    class Stubborn(GoodOptimiser):
        def search(self, problem, x0, budget, rng):
            while True:
                try:
                    problem.evaluate(x0)
                except BudgetExhausted:
                    pass
    fails(Stubborn, "kept calling problem.evaluate after it raised BudgetExhausted")


def test_optimiser_using_global_randomness():
    class Unseeded(GoodOptimiser):
        def search(self, problem, x0, budget, rng):
            while problem.remaining > 0:
                problem.evaluate(np.random.default_rng().uniform(problem.lower, problem.upper))
    fails(Unseeded, "is not deterministic for a seed", "draw every random number from the rng")


def test_optimiser_that_evaluates_nothing():
    class Idle(GoodOptimiser):
        def search(self, problem, x0, budget, rng):
            return x0
    fails(Idle, "stopped after 0 of 24 evaluations")


def test_optimiser_returning_a_bad_point():
    class Scalar(GoodOptimiser):
        def search(self, problem, x0, budget, rng):
            problem.evaluate(x0)
            return 1.0
    fails(Scalar, "search returned", "None or a finite array of shape (n,) = (3,)")


def test_optimiser_options_are_checked():
    class Lenient(GoodOptimiser):
        def __init__(self, **kwargs):
            kwargs.pop("batch", None)
            super().__init__(**kwargs)
    fails(Lenient, "batch=0", "was accepted; expected PluginError")


# -- safety filters (formation.testing.filters) -----------------------------------------------

@pytest.mark.parametrize("name", [n for g, n in PLUGINS if g == kit.FILTERS])
def test_registered_filter_conforms(name):
    report = kit.check_filters(name)[name]
    assert report.configurations and any(c.startswith("kernel equals") for c in report.checks)


def _broken_filters():
    from formation.plugins.filters import CBF

    class ReturnsInput(CBF):
        def filter(self, ctx, acceleration, params, state, dt):
            _, infeasibility, barrier = super().filter(ctx, acceleration, params, state, dt)
            return acceleration, infeasibility, barrier

    class Mutates(CBF):
        def filter(self, ctx, acceleration, params, state, dt):
            out = super().filter(ctx, acceleration, params, state, dt)
            acceleration[...] = out[0]
            return out

    class WrongShape(CBF):
        def filter(self, ctx, acceleration, params, state, dt):
            out, infeasibility, barrier = super().filter(ctx, acceleration, params, state, dt)
            return out, infeasibility[:, 0], barrier

    class KernelDisagrees(CBF):
        """Declares the built-in kernels but keeps less margin in its numpy method."""

        kernels = CBF.kernels

        def filter(self, ctx, acceleration, params, state, dt):
            params = {**params, "obstacle_margin": np.full(ctx.batch, 0.5)}
            return super().filter(ctx, acceleration, params, state, dt)

    return [(ReturnsInput, "new array"), (Mutates, "mutated"), (WrongShape, "shape (B, A)"),
            (KernelDisagrees, "kernel formation.plugins.filter_kernels:cbf_apply")]


@pytest.mark.parametrize("case", range(4))
def test_broken_filters_fail_clearly(case):
    cls, fragment = _broken_filters()[case]
    if fragment.startswith("kernel"):
        pytest.importorskip("numba")
    with pytest.raises(AssertionError) as info:
        kit.check_filter(cls, params={"max_acceleration": 2.0}, dims=(2,))
    message = str(info.value).replace("(3, 4)", "(B, A)")
    assert cls.__name__ in message and fragment in message, message


def test_a_filter_without_kernels_is_checked_on_numpy_alone():
    from formation.plugins.filters import CBF

    class Plain(CBF):
        def filter(self, ctx, acceleration, params, state, dt):
            return super().filter(ctx, acceleration, params, state, dt)

    Plain.kernels = None
    report = kit.check_filter(Plain, params={"max_acceleration": 2.0}, dims=(2,))
    assert report.checks and not any(c.startswith("kernel") for c in report.checks)
