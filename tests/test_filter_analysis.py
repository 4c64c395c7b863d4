"""The linearised analysis of a settled formation is unchanged by the safety filter when no barrier
is active (issue 14): the filtered closed loop, differentiated numerically through the filter
itself, has the Jacobian the analysis reports, which models no filter."""

from __future__ import annotations

import numpy as np

import formation
from formation.analysis.closedloop import ClosedLoop
from formation.analysis.report import analyse

FMINCON = [24.0777, 0.0021, 66.2946, 16.8299, 22.0434, 50.8013]
STEP = 1e-6


def command_jacobian(scenario, loop, x0, params=None, filtered=True):
    """Central differences of the command the agents get (the terms' sum, then the filter when
    ``filtered``, then the limits) in the state ``x = (rho, w)`` at ``x0``; and whether the
    filter changed any command of the stencil."""
    agents, dim = loop.agents, loop.dim
    n = agents * dim
    stencil = np.concatenate([x0 + STEP * np.eye(2 * n), x0 - STEP * np.eye(2 * n)])
    ctx = loop.context(stencil[:, :n].reshape(-1, agents, dim), stencil[:, n:].reshape(-1, agents, dim))
    nominal = sum(loop.term_accelerations(ctx).values())
    command, changed = nominal, False
    if filtered:
        rows = len(stencil)
        tunables = {k: np.full(rows, float(v)) for k, v in (params or {}).items()}
        command, _, _ = scenario.model.filter.filter(ctx, nominal, tunables, {}, scenario.model.dt)
        changed = bool(np.any(command != nominal))
    limited, _ = scenario.model.limits.limit(command, ctx.velocities)
    flat = limited.reshape(len(stencil), n)
    return ((flat[:2 * n] - flat[2 * n:]) / (2.0 * STEP)).T, changed


def settled_paper_safe():
    """paper-safe, fmincon's cruise analysis, its closed loop and the settled state (2 A D,)."""
    safe = formation.load_scenario("paper-safe")
    analysis = analyse(safe, FMINCON, mode="cruise", settling=False, margins=False, check=False)
    loop = ClosedLoop(safe, FMINCON, analysis.point)
    n = loop.agents * loop.dim
    x0 = np.concatenate([np.asarray(analysis.equilibrium.offsets, dtype=float).reshape(n),
                         np.zeros(n)])
    return safe, analysis, loop, x0


def test_the_filtered_loop_has_the_jacobian_of_the_analysis_where_no_barrier_is_active():
    safe, analysis, loop, x0 = settled_paper_safe()
    n = loop.agents * loop.dim
    with_filter, changed = command_jacobian(safe, loop, x0)
    without, _ = command_jacobian(safe, loop, x0, filtered=False)
    assert not changed                                     # no barrier is active round the point
    assert np.array_equal(with_filter, without)            # the filter is the identity there
    reported = analysis.linearisation.command              # L [d_r, d_v]: terms and limits only
    assert reported.shape == with_filter.shape
    assert np.allclose(with_filter, reported, rtol=1e-6, atol=1e-6)
    # and the analysis on paper-safe is the analysis on paper
    plain = analyse(formation.load_scenario("paper"), FMINCON, mode="cruise", settling=False,
                    margins=False, check=False)
    assert np.array_equal(plain.linearisation.command, reported)
    assert np.array_equal(plain.linearisation.poles, analysis.linearisation.poles)


def test_an_active_barrier_does_change_the_jacobian():
    """The check above can fail: with margins the settled formation does not keep (its agents
    are 3.09 m apart), the filter acts at the same point and the filtered loop's Jacobian is
    no longer the analysis's."""
    safe, analysis, loop, x0 = settled_paper_safe()
    n = loop.agents * loop.dim
    spacing = np.min([np.linalg.norm(a - b) for k, a in enumerate(x0[:n].reshape(-1, 2))
                      for b in x0[:n].reshape(-1, 2)[k + 1:]])
    assert 3.0 < spacing < 3.2
    acting, changed = command_jacobian(safe, loop, x0, params={"agent_margin": spacing + 0.5})
    assert changed
    assert not np.allclose(acting, analysis.linearisation.command, rtol=1e-6, atol=1e-6)
