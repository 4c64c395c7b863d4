"""The safety filter (controller.filter, the built-in cbf): its QP, its barriers, the engine's use of it."""

from __future__ import annotations


import numpy as np
import pytest

import formation
import formation.engine.fast
from formation.interfaces import StepContext
from formation.plugins import filter_qp as fq
from formation.plugins.filters import CBF, screen

from cli_runner import run

FMINCON = [24.0777, 0.0021, 66.2946, 16.8299, 22.0434, 50.8013]


_POLYTOPES = {}


def polytope(dim):
    """The bound polytope of 2 m/s^2 (built once: the 3-D one enumerates facet triples)."""
    if dim not in _POLYTOPES:
        _POLYTOPES[dim] = fq.polytope(dim, 2.0)
    return _POLYTOPES[dim]


def work(dim):
    return (np.zeros(dim, dtype=np.int64), np.zeros(dim), np.zeros((dim, dim)),
            np.zeros((dim, dim)))


def random_qp(rng, dim, rows):
    """Random unit rows ``G u >= b`` plus the bound polytope of 2 m/s^2, and a nominal command."""
    facets, rho = polytope(dim)
    G = rng.normal(size=(rows, dim))
    G /= np.linalg.norm(G, axis=1)[:, None]
    b = rng.normal(0.0, 1.5, rows)
    return (np.vstack([G, -facets]), np.concatenate([b, np.full(len(facets), -rho)]),
            rng.normal(0.0, 3.0, dim))


# -- the QP against a general solver -------------------------------------------------------------

@pytest.mark.parametrize("dim", [2, 3])
def test_qp_matches_osqp_on_random_instances(dim):
    qpsolvers = pytest.importorskip("qpsolvers")
    rng = np.random.default_rng(dim)
    solved = infeasible = 0
    for _ in range(300):
        G, b, u0 = random_qp(rng, dim, int(rng.integers(1, 8)))
        x = np.empty(dim)
        status = fq.solve_qp(G, b, np.ones(len(b), dtype=bool), u0, x, *work(dim))
        ref = qpsolvers.solve_qp(np.eye(dim), -u0, -G, -b, solver="osqp", eps_abs=1e-10,
                                 eps_rel=1e-10, max_iter=100000, polishing=True, verbose=False)
        if status == 0:
            solved += 1
            assert ref is not None
            assert np.max(np.abs(x - ref)) < 1e-5
            assert np.min(G @ x - b) > -1e-9                 # ours is feasible to rounding
            assert np.sum((x - u0) ** 2) <= np.sum((ref - u0) ** 2) + 1e-7
        else:
            assert status == 1
            infeasible += 1
            # OSQP finds no point either (or only one violating the rows)
            assert ref is None or np.min(G @ ref - b) < -1e-6
    assert solved > 50 and infeasible > 50


def test_qp_returns_the_nominal_command_when_it_is_feasible():
    G = np.array([[1.0, 0.0], [0.0, 1.0]])
    b = np.array([-1.0, -1.0])
    x = np.empty(2)
    assert fq.solve_qp(G, b, np.ones(2, dtype=bool), np.array([0.5, 0.25]), x, *work(2)) == 0
    assert x.tolist() == [0.5, 0.25]


# -- the barrier condition for the sampled system ------------------------------------------------

def step_barrier(h, s, a, dt, brake):
    h1 = h + s * dt + a * dt * dt / 2.0
    s1 = s + a * dt
    return fq.braking_barrier(h1, s1, brake)


def test_the_lower_bound_is_exact_for_the_held_command():
    rng = np.random.default_rng(3)
    for _ in range(2000):
        h, s = rng.uniform(-2.0, 30.0), rng.uniform(-10.0, 10.0)
        dt, brake, gamma = rng.uniform(0.01, 0.5), rng.uniform(0.2, 2.0), rng.uniform(0.01, 1.0)
        a = fq.cbf_lower_bound(h, s, dt, brake, gamma)
        target = (1.0 - gamma) * fq.braking_barrier(h, s, brake)
        scale = 1.0 + abs(target) + s * s / brake
        assert step_barrier(h, s, a, dt, brake) == pytest.approx(target, abs=1e-9 * scale)
        assert step_barrier(h, s, a + 1e-3, dt, brake) > target - 1e-9 * scale
        assert step_barrier(h, s, a - 1e-3, dt, brake) < target + 1e-9 * scale
        if fq.braking_barrier(h, s, brake) >= 0.0:   # braking at the budget is always enough
            assert a <= brake + 1e-9 * (1.0 + abs(s) / dt)


def test_one_agent_driven_at_an_obstacle_never_enters_the_margin():
    """A nominal command straight at the obstacle; the sampled states keep the clearance."""
    scenario = formation.load_scenario("paper-safe")
    cbf = scenario.model.filter
    obstacle = scenario.model.obstacles[0]
    dt = 0.1
    r = np.array([[[-60.0, 0.5]]])
    v = np.array([[[9.0, 0.0]]])
    lowest = np.inf
    for step in range(400):
        distance, direction = obstacle.measure(r, 0.0, {})
        ctx = StepContext(step, step * dt, r, v, r[:, 0], v[:, 0], distance[:, None],
                          direction[:, None], np.array([obstacle.radius]), distance[:, 0],
                          np.zeros(1, dtype=bool))
        u, _, _ = cbf.filter(ctx, np.array([[[2.0, 0.0]]]), {}, {}, dt)
        u, _ = scenario.model.limits.limit(u, v)
        r, v = r + v * dt + u * dt * dt / 2.0, v + u * dt
        lowest = min(lowest, float(obstacle.measure(r, 0.0, {})[0][0, 0]) - obstacle.radius)
    assert lowest >= cbf.obstacle_margin - 1e-9
    assert lowest < cbf.obstacle_margin + 0.5    # it did get close: the filter was needed


def test_two_agents_head_on_keep_their_distance():
    scenario = formation.load_scenario("paper-safe")
    cbf = scenario.model.filter
    dt = 0.1
    r = np.array([[[-20.0, 0.1], [20.0, -0.1]]])
    v = np.array([[[6.0, 0.0], [-6.0, 0.0]]])
    closest = np.inf
    for step in range(200):
        ctx = StepContext(step, step * dt, r, v, r[:, 0], v[:, 0], np.zeros((1, 0, 2)),
                          np.zeros((1, 0, 2, 2)), np.zeros(0), np.full(1, np.inf),
                          np.zeros(1, dtype=bool))
        nominal = np.array([[[1.0, 0.0], [-1.0, 0.0]]])           # pushed into each other
        u, infeasibility, _ = cbf.filter(ctx, nominal, {}, {}, dt)
        assert np.all(infeasibility == 0.0)
        r, v = r + v * dt + u * dt * dt / 2.0, v + u * dt
        closest = min(closest, float(np.linalg.norm(r[0, 0] - r[0, 1])))
    assert cbf.agent_margin - 1e-9 <= closest < cbf.agent_margin + 1.0


# -- priorities when the constraints cannot all hold ----------------------------------------------

def test_pairs_give_way_before_obstacles_and_the_violation_is_reported():
    facets, rho = polytope(2)
    # obstacle row: at least 1.5 m/s^2 along +x; pair row: at least 1.5 m/s^2 along -x
    G = np.vstack([[[1.0, 0.0], [-1.0, 0.0]], -facets])
    b = np.concatenate([[1.5, 1.5], np.full(len(facets), -rho)])
    out = np.empty(2)
    status, infeasibility = fq.filter_agent(np.zeros(2), G, b, 1, 1, 2.0, out)
    assert status == 2
    assert out[0] >= 1.5 - 1e-9                         # the obstacle row holds
    assert infeasibility == pytest.approx(1.5 + out[0], abs=1e-9)
    # an obstacle row beyond the bound: relaxed, as little as the bound allows
    b2 = np.concatenate([[3.0], np.full(len(facets), -rho)])
    G2 = np.vstack([[[1.0, 0.0]], -facets])
    status, infeasibility = fq.filter_agent(np.zeros(2), G2, b2, 1, 0, 2.0, out)
    assert status == 2 and out[0] == pytest.approx(rho, abs=1e-9)
    assert infeasibility == pytest.approx(3.0 - rho, abs=1e-9)


# -- compiled with numba, the same functions agree with the Python ones ---------------------------

def random_agent_problem(rng, dim, agents=4, obstacles=2):
    positions = rng.normal(0.0, 3.0, (agents, dim))
    velocities = rng.normal(0.0, 3.0, (agents, dim))
    direction = rng.normal(size=(obstacles, dim))
    direction /= np.linalg.norm(direction, axis=1)[:, None]
    clearance = rng.uniform(-0.5, 8.0, obstacles)
    return positions, velocities, clearance, direction


def test_numba_compiles_the_problem_and_agrees_bit_for_bit():
    pytest.importorskip("numba")
    # the kernel module's compiled copies of filter_qp's functions, calling each other compiled
    from formation.plugins import filter_kernels as fk

    rng = np.random.default_rng(11)
    statuses = set()
    for trial in range(300):
        dim = 2 + trial % 2
        facets, rho = polytope(dim)
        positions, velocities, clearance, direction = random_agent_problem(rng, dim)
        args = (int(rng.integers(4)), positions, velocities, clearance, direction, 0.1,
                float(rng.uniform(0.05, 1.0)), 1.6, 2.05, float(rng.uniform(0.3, 1.0)))
        rows = len(clearance) + len(positions) - 1 + len(facets)
        G, b, G2, b2 = np.empty((rows, dim)), np.empty(rows), np.empty((rows, dim)), np.empty(rows)
        python = fq.build_rows(*args, facets, rho, G, b)
        compiled = fk.barrier_rows(*args, G2, b2)
        fk.facet_rows(facets, rho, G2, b2, compiled[0] + compiled[1])
        assert python == compiled
        assert np.array_equal(G, G2) and np.array_equal(b, b2)
        u0 = rng.normal(0.0, 3.0, dim)
        out, out2 = np.empty(dim), np.empty(dim)
        python = fq.filter_agent(u0, G, b, len(clearance), len(positions) - 1, 2.0, out)
        work = [np.full(n, np.nan) for n in (rows, rows, dim, dim)]
        work += [np.full((dim, dim), np.nan) for _ in range(2)]
        work += [np.full(dim, np.nan) for _ in range(3)]
        numba_result = fk.filter_agent_work(u0, G, b, len(clearance), len(positions) - 1, 2.0,
                                            out2, *work)
        assert python == numba_result
        assert np.array_equal(out, out2)
        statuses.add(python[0])
    assert statuses >= {0, 1, 2}


def test_the_compiled_loop_is_keyed_on_filter_qp_too():
    """filter_kernels compiles filter_qp's functions: an edit of filter_qp must change the
    generated loop's digest (every file beside a kernel module is part of it)."""
    from pathlib import Path

    from formation.engine.fast.loopfile import _sources

    files = _sources(["formation.plugins.filter_kernels"])
    assert Path(fq.__file__).resolve() in {f.resolve() for f in files}


def test_the_vectorised_screen_is_the_per_agent_step_bit_for_bit():
    rng = np.random.default_rng(5)
    for dim in (2, 3):
        batch, agents, obstacles = 20, 4, 2
        facets, rho = polytope(dim)
        positions = rng.normal(0.0, 2.0, (batch, agents, dim))
        velocities = rng.normal(0.0, 2.0, (batch, agents, dim))
        direction = rng.normal(size=(batch, obstacles, agents, dim))
        direction /= np.linalg.norm(direction, axis=-1)[..., None]
        clearance = rng.uniform(0.0, 10.0, (batch, obstacles, agents))
        accel = rng.normal(0.0, 1.5, (batch, agents, dim))
        gamma, om, am = rng.uniform(0.1, 1, batch), np.full(batch, 1.6), np.full(batch, 2.05)
        brake = rng.uniform(0.3, 1.0, batch)
        untouched, barrier = screen(positions, velocities, clearance, direction, accel, 0.1,
                                    gamma, om, am, brake, 2.0)
        rows = obstacles + agents - 1 + len(facets)
        G, b, out = np.empty((rows, dim)), np.empty(rows), np.empty(dim)
        for c in range(batch):
            lowest = np.inf
            for i in range(agents):
                n_obs, n_pairs, low = fq.build_rows(i, positions[c], velocities[c],
                                                    clearance[c, :, i], direction[c, :, i, :], 0.1,
                                                    gamma[c], 1.6, 2.05, brake[c], facets, rho, G, b)
                lowest = min(lowest, low)
                status, _ = fq.filter_agent(accel[c, i], G, b, n_obs, n_pairs, 2.0, out)
                assert untouched[c, i] == (status == 0)
            assert barrier[c] == lowest
        assert 0 < untouched.sum() < untouched.size


# -- untouched when no barrier is active ---------------------------------------------------------

def far_context(batch=5, seed=0):
    """Agents on a 5 m ring round a leader 200 m past the obstacle, moving with it."""
    rng = np.random.default_rng(seed)
    scenario = formation.load_scenario("paper-safe")
    leader = np.array([150.0, 150.0])
    ring = np.array([[5.0, 0.0], [-5.0, 0.0], [0.0, 5.0], [0.0, -5.0]])
    r = leader + ring + rng.normal(0.0, 0.01, (batch, 4, 2))
    v = np.array([5.0, 5.0]) + rng.normal(0.0, 0.01, (batch, 4, 2))
    obstacle = scenario.model.obstacles[0]
    distance, direction = obstacle.measure(r, 0.0, {})
    ctx = StepContext(100, 10.0, r, v, np.tile(leader, (batch, 1)), np.tile([5.0, 5.0], (batch, 1)),
                      distance[:, None], direction[:, None], np.array([obstacle.radius]),
                      np.full(batch, 200.0), np.ones(batch, dtype=bool))
    return scenario, ctx


def test_a_command_is_untouched_when_no_barrier_is_active():
    scenario, ctx = far_context()
    rng = np.random.default_rng(1)
    nominal = rng.normal(0.0, 1.0, (5, 4, 2))
    nominal[0, 0] = [30.0, -40.0]                     # beyond the bound: still the limits' job
    u, infeasibility, barrier = scenario.model.filter.filter(ctx, nominal, {}, {}, 0.1)
    assert u is not nominal and np.array_equal(u, nominal)
    assert np.all(infeasibility == 0.0) and np.all(barrier > 0.0)


def test_the_engine_records_what_the_filter_did():
    scenario = formation.load_scenario("paper-safe", overrides={"time.horizon": 30.0})
    result = formation.simulate(scenario, FMINCON, backend="numpy")
    m = result.metrics
    assert m["filter_active_steps"][0] > 0 and m["filter_infeasible_steps"][0] == 0
    assert m["filter_peak_change"][0] >= m["filter_mean_change"][0] > 0.0
    assert 0.0 <= m["min_barrier"][0] < 1.0 and m["filter_peak_infeasibility"][0] == 0.0
    # no filter: nothing recorded, and the metrics say so
    paper = formation.load_scenario("paper", overrides={"time.horizon": 30.0})
    ctx = StepContext(0, 0.0, *([np.zeros((1, 4, 2))] * 2), *([np.zeros((1, 2))] * 2),
                      np.zeros((1, 0, 4)), np.zeros((1, 0, 4, 2)), np.zeros(0), np.full(1, np.inf),
                      np.zeros(1, dtype=bool))
    assert ctx.filter_active is None and ctx.barrier is None and paper.model.filter is None


def test_batch_equals_one_by_one_and_the_filter_s_params_are_per_candidate():
    scenario = formation.load_scenario("paper-safe", overrides={"time.horizon": 25.0})
    designs = np.array([FMINCON, [91.9202, 1.5019, 82.4238, 14.4036, 34.2422, 409.6430]])
    params = scenario.candidate_params(designs)
    assert set(params.components["filter"]) == {"gamma", "obstacle_margin", "agent_margin",
                                                "braking"}
    params.components["filter"]["gamma"][1] = 0.5
    batch = formation.engine.numpy_engine.run(scenario.model, params)
    for k in range(2):
        single = formation.engine.numpy_engine.run(scenario.model, params.subset(np.array([k])))
        for name, values in batch.metrics.items():
            assert np.array_equal(values[k:k + 1], single.metrics[name], equal_nan=True), name


# -- the analysis of a settled formation ---------------------------------------------------------

def test_the_analysis_of_a_settled_formation_is_unchanged():
    from formation.analysis.report import analyse

    paper, safe = formation.load_scenario("paper"), formation.load_scenario("paper-safe")
    a = analyse(paper, FMINCON, mode="cruise", settling=False, margins=False, check=False)
    b = analyse(safe, FMINCON, mode="cruise", settling=False, margins=False, check=False)
    assert np.array_equal(a.linearisation.poles, b.linearisation.poles)
    assert np.array_equal(a.equilibrium.offsets, b.equilibrium.offsets)
    # and the filter is the identity round that equilibrium, so it adds nothing to the Jacobian
    offsets = np.asarray(a.equilibrium.offsets).reshape(4, 2)
    rng = np.random.default_rng(2)
    leader = np.array([150.0, 150.0])
    r = leader + offsets + rng.normal(0.0, 0.01, (20, 4, 2))
    v = np.array([5.0, 5.0]) + rng.normal(0.0, 0.01, (20, 4, 2))
    obstacle = safe.model.obstacles[0]
    distance, direction = obstacle.measure(r, 0.0, {})
    ctx = StepContext(300, 30.0, r, v, np.tile(leader, (20, 1)), np.tile([5.0, 5.0], (20, 1)),
                      distance[:, None], direction[:, None], np.array([obstacle.radius]),
                      np.full(20, 200.0), np.ones(20, dtype=bool))
    nominal = rng.normal(0.0, 0.05, (20, 4, 2))
    u, _, _ = safe.model.filter.filter(ctx, nominal, {}, {}, 0.1)
    assert np.array_equal(u, nominal)


# -- the YAML place ------------------------------------------------------------------------------

@pytest.mark.parametrize("override, field", [
    ("controller.filter.gamma=2", "controller.filter.gamma"),
    ("controller.filter.gamma=0", "controller.filter.gamma"),
    ("controller.filter.agent_margin=-1", "controller.filter.agent_margin"),
    ("controller.filter.wobble=1", "controller.filter.wobble"),
    ("controller.filter.kind=cfb", "controller.filter.kind"),
    ("controller.filter=3", "controller.filter"),
])
def test_an_invalid_filter_is_one_line_naming_the_field(override, field):
    code, _, err = run("validate", "paper-safe", "--set", override)
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and lines[0].startswith("formation: error: "), err
    assert field in lines[0], err


def test_the_filter_needs_a_bound():
    code, _, err = run("validate", "paper-safe", "--set", "limits.max_acceleration=null")
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and "controller.filter.max_acceleration" in lines[0], err
    scenario = formation.load_scenario("paper-safe", overrides={
        "limits.max_acceleration": None, "controller.filter.max_acceleration": 1.5})
    assert scenario.model.filter.bound == 1.5


def test_the_filter_refuses_dynamics_it_does_not_model():
    code, _, err = run("validate", "paper-safe", "--set", "dynamics.drag=0.5")
    lines = err.strip().splitlines()
    assert code == 2 and len(lines) == 1 and "controller.filter" in lines[0], err


def test_no_filter_and_a_null_filter_are_the_same():
    assert formation.load_scenario("paper").model.filter is None
    off = formation.load_scenario("paper-safe", overrides={"controller.filter": None})
    assert off.model.filter is None


def test_paper_safe_is_paper_with_the_filter():
    paper, safe = formation.load_scenario("paper").tree, formation.load_scenario("paper-safe").tree
    assert safe["controller"].pop("filter")["kind"] == "cbf"
    for key in ("name", "description"):
        paper.pop(key), safe.pop(key)
    assert paper == safe


def test_the_compiled_backend_runs_a_filtered_model():
    from formation.engine.backends import CompiledBackend, choose

    pytest.importorskip("numba")
    model = formation.load_scenario("paper-safe").model
    assert formation.engine.fast.supports(model), formation.engine.fast.unsupported(model)
    assert isinstance(choose(model), CompiledBackend)


def test_a_filter_without_kernels_leaves_the_model_to_numpy():
    """A test double: a CBF subclass with its own numpy method and no kernels of its own."""
    from formation.engine.backends import NumpyBackend, choose

    class PlainCBF(CBF):
        def filter(self, ctx, acceleration, params, state, dt):
            return super().filter(ctx, acceleration, params, state, dt)

    scenario = formation.load_scenario("paper-safe", overrides={"time.horizon": 20.0})
    model = scenario.model
    double = PlainCBF.__new__(PlainCBF)
    double.__dict__.update(model.filter.__dict__)
    model.filter = double
    problems = formation.engine.fast.unsupported(model)
    assert any(p.startswith("controller.filter") for p in problems), problems
    assert isinstance(choose(model), NumpyBackend)
    result = NumpyBackend().run(model, scenario.candidate_params(np.array([FMINCON])))
    assert result.metrics["filter_active_steps"][0] > 0


def _with_states(model, positions, velocities):
    import dataclasses

    return dataclasses.replace(model, initial_positions=positions, initial_velocities=velocities)


def test_the_compiled_filter_is_the_numpy_engine_bit_for_bit():
    """paper-safe: the reference designs, random designs, and draws of the noise."""
    from formation.engine.backends import CompiledBackend, NumpyBackend
    from formation.robust.draws import DrawSet

    pytest.importorskip("numba")
    scenario = formation.load_scenario("paper-safe")
    design = scenario.design
    rng = np.random.default_rng(14)
    references = [FMINCON, [20, 30, 50, 20, 30, 50],
                  [91.9202, 1.5019, 82.4238, 14.4036, 34.2422, 409.6430],
                  [98.01440447875092, 1.6135630772798841, 97.93946217133877, 13.938112087325583,
                   8.362262266475849, 66.80458830698645],
                  [99.9750239772025, 1.03705916441212, 95.7199870313985, 15.42469181579336,
                   7.7181017835304715, 426.96649560932354]]
    randoms = design.lower + rng.uniform(size=(6, len(design.lower))) * (design.upper - design.lower)
    designs = np.vstack([references, randoms])
    # the nominal draw, every design
    params = scenario.candidate_params(designs)
    runs = [(scenario.model, params)]
    # draws of the noise: two references and two random designs on 4 draws each
    draws = DrawSet(scenario, scenario.uncertainty.sample(4, 7))
    picked = designs[[0, 3, 5, 8]]
    velocities = np.concatenate([np.stack(draws.velocities)] * len(picked))
    positions = np.concatenate([np.stack([np.asarray(p, dtype=float) for p in draws.positions])]
                               * len(picked))
    runs.append((_with_states(scenario.model, positions, velocities),
                 scenario.candidate_params(np.repeat(picked, len(draws), axis=0))))
    active = 0
    for model, p in runs:
        compiled = CompiledBackend(threads=1).run(model, p)
        numpy = NumpyBackend().run(model, p)
        for name in numpy.metrics:
            assert np.array_equal(compiled.metrics[name], numpy.metrics[name], equal_nan=True), name
        assert np.array_equal(compiled.settled, numpy.settled)
        assert np.array_equal(compiled.steps, numpy.steps)
        assert list(compiled.failure) == list(numpy.failure)
        assert np.array_equal(compiled.partial, numpy.partial, equal_nan=True)
        active += int(np.sum(numpy.metrics["filter_active_steps"] > 0))
    assert active >= len(designs)            # the filter did something in most runs


def test_filter_metrics_without_a_filter_report_nothing_on_both_backends():
    from formation.engine.backends import CompiledBackend, NumpyBackend

    pytest.importorskip("numba")
    kinds = ["filter-min-barrier", "filter-active-steps", "filter-infeasible-steps",
             "filter-peak-infeasibility", "filter-mean-change", "filter-peak-change"]
    scenario = formation.load_scenario("paper", overrides={
        "time.horizon": 30.0, "metrics": [{"kind": k} for k in ["min-agent-distance", *kinds]]})
    model = scenario.model
    assert model.filter is None and any(m.result_name == "min_barrier" for m in model.metrics)
    assert formation.engine.fast.supports(model)
    params = scenario.candidate_params(np.array([FMINCON]))
    compiled, numpy = CompiledBackend(threads=1).run(model, params), NumpyBackend().run(model, params)
    for name in numpy.metrics:
        assert np.array_equal(compiled.metrics[name], numpy.metrics[name], equal_nan=True), name
    assert np.isnan(numpy.metrics["min_barrier"][0]) and numpy.metrics["filter_active_steps"][0] == 0


def test_three_dimensional_runs_keep_clear():
    """paper-safe in 3-D (the square and leader in z = 0, the obstacle a vertical cylinder)."""
    base = formation.load_scenario("paper-safe")
    tree = base.tree
    noise = np.asarray(tree["agents"]["initial"]["velocity_noise"]["values"]).reshape(-1, 2)
    vertical = np.random.default_rng(3).standard_normal((len(noise), 1))
    scenario = formation.load_scenario("paper-safe", overrides={
        "agents.dim": 3,
        "agents.initial.positions": [[*p, 0.0] for p in tree["agents"]["initial"]["positions"]],
        "agents.initial.velocity_noise.values": np.hstack([noise, vertical]).ravel().tolist(),
        "leader.start": [*tree["leader"]["start"], 0.0],
        "leader.velocity": [*tree["leader"]["velocity"], 0.0],
        "obstacles[0].center": [*tree["obstacles"][0]["center"], 0.0],
        "time.horizon": 40.0})
    # the DE record of README, which hits the obstacle on 17 % of draws without the filter
    de = [98.01440447875092, 1.6135630772798841, 97.93946217133877, 13.938112087325583,
          8.362262266475849, 66.80458830698645]
    result = formation.simulate(scenario, de, backend="numpy")
    assert result.failure == [None]
    assert result.metrics["filter_active_steps"][0] > 0
    assert result.min_obstacle_distance[0] >= 1.5


def test_filter_tunables_can_be_design_variables():
    base = formation.load_scenario("paper-safe").tree["design"]
    gamma = {"name": "g", "sets": "controller.filter.gamma", "lower": 0.05, "upper": 1.0,
             "initial": 0.3}
    scenario = formation.load_scenario("paper-safe", overrides={
        "controller.filter": {"kind": "cbf"}, "design": [*base, gamma], "references": [],
        "time.horizon": 20.0})
    assert scenario.model.filter.gamma == 0.3
    params = scenario.candidate_params(np.array([FMINCON + [0.3], FMINCON + [0.9]]))
    assert params.components["filter"]["gamma"].tolist() == [0.3, 0.9]
    # a parameter that is not tunable, and a scenario without a filter: one line each
    for scenario_name, sets, fragment in [("paper-safe", "controller.filter.sides", "not a tunable"),
                                          ("paper", "controller.filter.gamma", "no controller.filter")]:
        code, _, err = run("validate", scenario_name, "--set",
                           f"design=[{{name: g, sets: {sets}, lower: 0.1, upper: 1, initial: 0.5}}]",
                           "--set", "references=[]")
        assert code == 2 and fragment in err, err


def test_the_plugins_command_shows_where_a_filter_goes():
    code, out, err = run("plugins", "cbf")
    assert code == 0, err
    assert "controller.filter: {kind: cbf}" in out
    assert "design sets: controller.filter.gamma" in out
