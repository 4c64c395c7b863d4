"""What a kernel check gives a kernel, as the compiled step loop gives it.

A kernel reads (:data:`formation.kernels.READS`) the candidate's rows of the
step context, the derived scalars :func:`closest_pair_distance` and
:func:`min_clearance` (computed from those rows as the loop computes them),
its own ``state`` (zero at the start) and ``scratch`` (``nan`` at the start:
working memory has no meaning kept), and the loop's power and summation
workspaces; :func:`_reads` gives them in the order a description lists them.
:func:`add_filter_record` draws the safety filter's record (``filter_*``,
``barrier``) on a context, and :func:`_sequences` builds (once per process)
the step sequences the stateful checks run over.

Used by :mod:`formation.testing.kernels` and :mod:`formation.testing.filters`.
"""

from __future__ import annotations

import math

import numpy as np

from formation.interfaces import StepContext
from formation.kernels import Layout, Packed
from formation.testing.config import RUN_STEPS
from formation.testing.contexts import make_context, make_crowded_context, make_run

#: random steps of a sequence of independent contexts (schedules, metrics)
RANDOM_STEPS = 20
#: what a safety filter records on a context (drawn when a kernel reads it)
_FILTER = ("filter_active", "filter_change", "filter_infeasibility", "barrier")


# -- what a kernel reads ----------------------------------------------------------------

def closest_pair_distance(positions: np.ndarray) -> float:
    """The closest pair's distance of one candidate's (A, D) positions, as the loop computes it:
    ``sqrt`` of the least ``0.0 + x_0^2 + x_1^2 (+ x_2^2)`` over pairs, ``nan`` if any is."""
    positions = np.asarray(positions, dtype=np.float64)
    upper_i, upper_j = np.triu_indices(positions.shape[0], k=1)
    difference = positions[upper_i] - positions[upper_j]
    squares = np.zeros(len(upper_i))
    for d in range(positions.shape[1]):            # in axis order, as the loop adds them
        squares = squares + difference[:, d] * difference[:, d]
    return float(np.sqrt(_nan_min(squares)))


def min_clearance(distance: np.ndarray, radius: np.ndarray) -> float:
    """The least ``distance - radius`` of one candidate's (O, A) distances, as the loop computes
    it (``inf`` without obstacles, ``nan`` if any is)."""
    distance = np.asarray(distance, dtype=np.float64)
    return _nan_min((distance - np.asarray(radius, dtype=np.float64)[:, None]).reshape(-1))


def _nan_min(values: np.ndarray) -> float:
    """``inf`` folded with ``nan_min`` over ``values``: nan if any is nan."""
    if values.size == 0:
        return math.inf
    if np.isnan(values).any():
        return math.nan
    return float(min(math.inf, values.min()))


class _Own:
    """A candidate's own memory: ``state`` (zero at the start) and ``scratch`` (``nan``)."""

    def __init__(self, packed: Packed):
        self.state = np.zeros(packed.state)
        self.scratch = np.full(packed.scratch, np.nan)
        self.arrays = (self.state, self.scratch)


class _Workspaces:
    """The loop's power and summation workspaces for a layout."""

    def __init__(self, layout: Layout):
        from formation.engine.fast.atomics import power_workspace
        from formation.kernels.npmath import power_loop

        self.power = power_workspace(power_loop(), layout.agents * max(layout.obstacles,
                                                                       layout.agents))
        self.sum = (np.zeros((3, 64), dtype=np.int64), np.zeros(64))


def _row(array, b, dtype=np.float64):
    """A writable, contiguous copy of candidate ``b``'s row (the kernel's own buffer)."""
    return np.array(np.asarray(array)[b], dtype=dtype, order="C", copy=True)


def _reads(names, ctx: StepContext, b: int, own: _Own, work: _Workspaces, dt: float) -> list:
    """The values of ``names`` for candidate ``b`` of ``ctx``, as the loop passes them."""
    values = []
    for name in names:
        if name == "t":
            value = float(ctx.t)
        elif name == "dt":
            value = float(dt)
        elif name in ("positions", "velocities", "leader_position", "leader_velocity",
                      "obstacle_distance", "obstacle_direction", "acceleration"):
            value = _row(getattr(ctx, name), b)
        elif name == "obstacle_radius":
            value = _row(ctx.obstacle_radius, b)
        elif name == "leader_obstacle_distance":
            value = float(ctx.leader_obstacle_distance[b])
        elif name == "leader_passed":
            value = bool(ctx.leader_passed[b])
        elif name == "mode":
            value = int(ctx.mode[b])
        elif name == "saturated":
            value = _row(ctx.saturated, b, np.bool_)
        elif name == "closest_pair_distance":
            value = closest_pair_distance(np.asarray(ctx.positions[b]))
        elif name == "min_clearance":
            value = min_clearance(np.asarray(ctx.obstacle_distance[b]), ctx.obstacle_radius[b])
        elif name == "state":
            value = own.state
        elif name == "scratch":
            value = own.scratch
        elif name == "power_workspace":
            value = work.power
        elif name == "sum_workspace":
            value = work.sum
        elif name == "filter_active":
            value = _row(ctx.filter_active, b).astype(np.float64)
        elif name in ("filter_change", "filter_infeasibility"):
            value = _row(getattr(ctx, name), b)
        elif name == "barrier":
            value = float(ctx.barrier[b])
        else:  # pragma: no cover - resolve() refuses unknown names first
            raise KeyError(name)
        values.append(value)
    return values


def add_filter_record(ctx: StepContext, rng: np.random.Generator) -> StepContext:
    """A random record of a safety filter on ``ctx`` (``filter_*``, ``barrier``), as the engine
    records one: active agents with a positive change, some infeasible, a barrier per candidate."""
    batch, agents = ctx.positions.shape[:2]
    active = rng.random((batch, agents)) < 0.4
    ctx.filter_active = active
    ctx.filter_change = np.where(active, rng.uniform(0.0, 2.0, (batch, agents)), 0.0)
    ctx.filter_infeasibility = np.where(rng.random((batch, agents)) < 0.2,
                                        rng.uniform(0.0, 1.0, (batch, agents)), 0.0)
    ctx.barrier = rng.uniform(-1.0, 5.0, batch)
    return ctx


# -- step sequences ---------------------------------------------------------------------

_SEQUENCES: dict = {}


def _sequences(seed, dim, obstacles, stage):
    """The step sequences of a seed and size, built once per process (their arrays read-only)."""
    key = (seed, dim, obstacles, stage)
    if key not in _SEQUENCES:
        run = make_run(np.random.default_rng([seed, dim, obstacles, 8]), dim=dim,
                       obstacles=obstacles, stage=stage, steps=RUN_STEPS)
        rng = np.random.default_rng([seed, dim, obstacles, 9])
        random = [make_context(rng, dim=dim, obstacles=obstacles, stage=stage, step=k)
                  for k in range(RANDOM_STEPS)]
        out = [("synthetic run", run), ("random steps", random)]
        if stage == "observe":
            crowded = [make_crowded_context(rng, dim=dim, obstacles=obstacles, step=k)
                       for k in range(RANDOM_STEPS)]
            out.append(("crowded random steps", crowded))
        for _, steps in out:
            for ctx in steps:
                for value in list(ctx.__dict__.values()):
                    if isinstance(value, np.ndarray):
                        value.setflags(write=False)
        _SEQUENCES[key] = out
    return _SEQUENCES[key]
