"""The compiled filter kernel (``filter_kernels.cbf_apply``) against the numpy method, bit for bit,
on many random and crowded states: the untouched screen row by row, the pair rows computed once
per step for both agents of a pair, the full problem out of line."""

from __future__ import annotations

import math

import numpy as np
import pytest
from formation.plugins import filter_kernels as fk
from formation.plugins.filters import CBF

from formation.interfaces import StepContext
from formation.kernels import FilterKernels, Layout, resolve
from formation.kernels.npmath import nan_min

pytest.importorskip("numba")

DT = 0.1


def random_step(rng, batch, agents, obstacles, dim):
    """A crowded step: agents 1-4 m apart closing at up to 3 m/s, obstacle surfaces 0-10 m away,
    nominal commands from small to far beyond the bound (and some on a row's bound)."""
    positions = rng.normal(0.0, 1.0 + 0.4 * agents, (batch, agents, dim))
    velocities = rng.normal(0.0, 1.5, (batch, agents, dim))
    direction = rng.normal(size=(batch, obstacles, agents, dim))
    direction /= np.linalg.norm(direction, axis=-1)[..., None]
    radii = rng.uniform(1.0, 20.0, obstacles)
    distance = radii[None, :, None] + rng.uniform(0.0, 10.0, (batch, obstacles, agents))
    scale = rng.choice([0.1, 1.0, 3.0, 30.0], (batch, agents, 1))
    nominal = rng.normal(0.0, 1.0, (batch, agents, dim)) * scale
    ctx = StepContext(7, 0.7, positions, velocities, np.zeros((batch, dim)), np.zeros((batch, dim)),
                      distance, direction, radii, np.full(batch, 50.0), np.zeros(batch, dtype=bool))
    return ctx, nominal


def kernel_results(cbf, ctx, nominal, tune, scratch=None):
    """cbf_apply for every candidate and agent, agents in turn, as the step loop calls it."""
    batch, agents, dim = nominal.shape
    obstacles = ctx.obstacle_distance.shape[1]
    _, packed = resolve(cbf, FilterKernels, Layout(agents=agents, dim=dim, obstacles=obstacles,
                                                     dt=DT))
    out = np.empty_like(nominal)
    infeasibility = np.empty((batch, agents))
    barrier = np.empty(batch)
    names = [p.name for p in cbf.tunable_params()]
    for b in range(batch):
        work = np.full(packed.scratch, np.nan) if scratch is None else scratch
        tunes = np.array([tune[n][b] for n in names])
        radii = np.ascontiguousarray(np.broadcast_to(ctx.obstacle_radius, (batch, obstacles))[b])
        lowest = math.nan
        for i in range(agents):
            u = nominal[b, i]
            fx, fy, fz, infeasible, low = fk.cbf_apply(
                i, packed.data, tunes, DT, np.ascontiguousarray(ctx.positions[b]),
                np.ascontiguousarray(ctx.velocities[b]),
                np.ascontiguousarray(ctx.obstacle_distance[b]),
                np.ascontiguousarray(ctx.obstacle_direction[b]), radii, work, float(u[0]),
                float(u[1]), float(u[2]) if dim == 3 else 0.0)
            out[b, i] = [fx, fy, fz][:dim]
            infeasibility[b, i] = infeasible
            lowest = low if i == 0 else nan_min(lowest, low)
        barrier[b] = lowest
    return out, infeasibility, barrier


@pytest.mark.parametrize("dim", [2, 3])
def test_the_kernel_is_the_numpy_method_bit_for_bit(dim):
    rng = np.random.default_rng(dim)
    cbf = CBF(max_acceleration=2.0)
    changed = untouched = 0
    kept = {}           # one scratch per layout, kept from trial to trial as the loop keeps it
    for trial in range(40):
        agents, obstacles = 1 + trial % 6, trial % 4
        ctx, nominal = random_step(rng, 6, agents, obstacles, dim)
        tune = {"gamma": rng.uniform(0.05, 1.0, 6), "obstacle_margin": rng.uniform(0.0, 2.0, 6),
                "agent_margin": rng.uniform(0.5, 2.5, 6), "braking": rng.uniform(0.2, 1.0, 6)}
        want = cbf.filter(ctx, nominal, tune, {}, DT)
        got = kernel_results(cbf, ctx, nominal, tune)
        for name, a, b in zip(("command", "infeasibility", "barrier"), got, want):
            assert np.array_equal(a, b), (name, trial)
        # the loop keeps one scratch per candidate from step to step: the table of an earlier
        # step (or candidate) is never read
        size = fk.scratch_size(agents, dim, obstacles, len(cbf.polytope(dim)[0]))
        shared = kept.setdefault(size, np.full(size, 7.0))
        again = kernel_results(cbf, ctx, nominal, tune, scratch=shared)
        for a, b in zip(again, want):
            assert np.array_equal(a, b)
        moved = np.any(want[0] != nominal, axis=-1)
        changed += int(moved.sum())
        untouched += int((~moved).sum())
    assert changed > 20 and untouched > 20           # both paths of the kernel were taken


def test_commands_on_a_row_s_bound_are_screened_as_numpy_screens_them():
    """Commands placed on a pair row's bound (to the last bits) take the same path on both."""
    rng = np.random.default_rng(3)
    cbf = CBF(max_acceleration=2.0)
    for _ in range(30):
        ctx, nominal = random_step(rng, 4, 3, 1, 2)
        tune = {"gamma": np.full(4, 0.2), "obstacle_margin": np.full(4, 1.6),
                "agent_margin": np.full(4, 2.05), "braking": np.full(4, 0.5)}
        # agent 0's command exactly at its bound for agent 1, plus a few ulps either way
        r, v = ctx.positions, ctx.velocities
        offset = r[:, 0] - r[:, 1]
        distance = np.sqrt(offset[:, 0] * offset[:, 0] + offset[:, 1] * offset[:, 1])
        normal = offset / distance[:, None]
        rate = normal[:, 0] * (v[:, 0, 0] - v[:, 1, 0]) + normal[:, 1] * (v[:, 0, 1] - v[:, 1, 1])
        rho = cbf.polytope(2)[1]
        need = np.array([0.5 * fk.cbf_lower_bound(d - 2.05, s, DT, 2.0 * 0.5 * rho, 0.2)
                         for d, s in zip(distance, rate)])
        nominal[:, 0] = normal * need[:, None]
        nominal[:, 0] = np.nextafter(nominal[:, 0], nominal[:, 0] + rng.choice([-1, 1], (4, 1)))
        want = cbf.filter(ctx, nominal, tune, {}, DT)
        got = kernel_results(cbf, ctx, nominal, tune)
        for a, b in zip(got, want):
            assert np.array_equal(a, b)


def test_the_pair_table_holds_barrier_rows_numbers():
    """Agent j's row for agent i is agent i's row for j negated, with the same bound: the table's
    slot read either way is barrier_rows' row bit for bit."""
    rng = np.random.default_rng(9)
    for dim in (2, 3):
        agents = 5
        positions = rng.normal(0.0, 2.0, (agents, dim))
        positions[3] = positions[1]                   # coincident agents: a zero normal
        velocities = rng.normal(0.0, 2.0, (agents, dim))
        table = np.full(fk.PAIR_WIDTH * agents * agents, np.nan)
        fk.pair_table(positions, velocities, DT, 0.3, 2.05, 1.2, table)
        for i in range(agents):
            G, b = np.empty((agents - 1, dim)), np.empty(agents - 1)
            fk.barrier_rows(i, positions, velocities, np.zeros(0), np.zeros((0, dim)), DT, 0.3,
                            1.6, 2.05, 0.6, G, b)
            for row, j in enumerate(j for j in range(agents) if j != i):
                k = fk.PAIR_WIDTH * (min(i, j) * agents + max(i, j))
                sign = 1.0 if i < j else -1.0
                assert np.array_equal(G[row], sign * table[k:k + dim])
                assert b[row] == fk.pair_bound(table, k, DT, 0.3, 1.2)


def test_slack_is_proven_only_where_the_bound_clears_the_command():
    """slack_proven against cbf_lower_bound itself: never wrong, and it clears most far rows."""
    rng = np.random.default_rng(11)
    proven = 0
    for _ in range(20000):
        # inside a margin too (h < 0), and rows exactly at rest or on the margin
        h = rng.choice([1e-9, 0.01, 1.0, 30.0]) * rng.uniform(-0.2, 1.0) * (rng.random() > 0.05)
        s = rng.normal(0.0, rng.choice([1e-6, 0.1, 3.0])) * (rng.random() > 0.05)
        brake, gamma, times = rng.uniform(0.1, 2.0), rng.uniform(0.01, 1.0), rng.choice([1.0, 2.0])
        reach = rng.choice([0.0, 1e-3, 1.0, 10.0]) * rng.uniform(0.0, 1.0)
        c = fk.bound_margin(h, s, DT, gamma, fk.braking_barrier(h, s, brake))
        bound = fk.cbf_lower_bound(h, s, DT, brake, gamma)
        if fk.slack_proven(c, s, DT, brake, times, reach):
            proven += 1
            assert bound / times <= -reach, (h, s, brake, gamma, times, reach)
    assert proven > 5000
    assert not fk.slack_proven(math.nan, 0.0, DT, 1.0, 1.0, 0.0)
