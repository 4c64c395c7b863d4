"""Step contexts as the engine builds them: one random step, or a whole synthetic run.

:func:`make_context` and :func:`make_run` are public: use them to test your
own plug-in beyond the kit (``formation.testing.make_context(0, dim=3)``).
The other helpers copy, freeze and slice contexts for the checks.
"""

from __future__ import annotations

import numpy as np

from formation.interfaces import Obstacle, StepContext
from formation.kernels.shapes import circle_measure
from formation.params import REQUIRED, Param
from formation.testing.arrays import copy
from formation.testing.config import AGENTS, BATCH, CTX_CACHED, CTX_FIELDS, CTX_LATE, DT, RUN_STEPS

STAGES = ("observe", "control", "schedule")


def make_context(rng: np.random.Generator | int | None = None, *, batch: int = BATCH,
                 agents: int = AGENTS, dim: int = 2, obstacles: int = 1, stage: str = "observe",
                 modes: int = 2, step: int = 0, dt: float = DT) -> StepContext:
    """A random, valid :class:`~formation.interfaces.StepContext` as the engine would build it.

    Agents sit on a jittered ring (at least about 2 m apart) round a leader
    whose state differs per candidate; ``obstacles`` circles (the kit's own
    :class:`TestCircle`) lie clear of every agent.

    Parameters
    ----------
    rng : numpy Generator or int, optional
        Source of the random draws (a seed gives the same context every time).
    batch, agents, dim, obstacles : int
        B, A, D and O of the context.
    stage : {"observe", "control", "schedule"}
        ``observe``: ``mode``, ``acceleration`` and ``saturated`` set (what
        checks and metrics see); ``control``: ``mode`` set, the other two
        ``None`` (what terms see); ``schedule``: all three ``None``.
    modes : int
        Number of gain modes ``mode`` is drawn from.
    step : int
        Step index; ``t = step * dt``.
    """
    if stage not in STAGES:
        raise ValueError(f"stage must be observe, control or schedule, got {stage!r}")
    rng = np.random.default_rng(rng)
    leader_r = rng.uniform(-20.0, 20.0, (batch, dim))
    leader_v = rng.uniform(-5.0, 5.0, (batch, dim))
    positions = leader_r[:, None, :] + ring(rng, batch, agents, dim)
    velocities = leader_v[:, None, :] + rng.normal(0.0, 1.0, (batch, agents, dim))
    circles = clear_circles(rng, positions, leader_r, obstacles)
    ctx = context(step, step * dt, positions, velocities, leader_r, leader_v, circles,
                  passed=rng.random(batch) < 0.5)
    if stage in ("observe", "control"):
        ctx.mode = rng.integers(0, modes, batch).astype(np.int64)
    if stage == "observe":
        ctx.acceleration = rng.normal(0.0, 1.5, (batch, agents, dim))
        ctx.saturated = rng.random((batch, agents)) < 0.3
    return ctx


def make_run(rng: np.random.Generator | int | None = None, *, batch: int = BATCH,
             agents: int = AGENTS, dim: int = 2, obstacles: int = 1, stage: str = "observe",
             steps: int = RUN_STEPS, dt: float = DT) -> list[StepContext]:
    """A synthetic run: ``steps`` consecutive contexts, ``dt`` apart.

    Each candidate's leader flies straight past the first obstacle (the
    leader's distance to it falls, then grows; it is passed part-way), mode 1
    takes over at a per-candidate time before the passage (never without
    obstacles: the leader has then passed from the start), and the agents'
    velocity error decays at a per-candidate rate, so settling metrics
    settle at different steps for different candidates.
    """
    if stage not in STAGES:
        raise ValueError(f"stage must be observe, control or schedule, got {stage!r}")
    rng = np.random.default_rng(rng)
    plan = _RunPlan(rng, batch, agents, dim, obstacles, steps * dt)
    latched = np.zeros((batch, len(plan.circles)), dtype=bool)
    return [plan.context(k, k * dt, latched, stage) for k in range(steps)]


class _RunPlan:
    """The per-candidate draws of a synthetic run, and its context at time ``t``."""

    def __init__(self, rng, batch, agents, dim, obstacles, span):
        direction = _unit(rng.normal(size=dim) * np.r_[1.0, 1.0, np.zeros(dim - 2) + 0.1][:dim])
        across = np.zeros(dim)
        across[0], across[1] = -direction[1], direction[0]
        self.across = _unit(across)
        speed = rng.uniform(6.0, 10.0, batch)
        self.closest = rng.uniform(0.3, 0.6, batch) * span
        self.lateral = rng.uniform(12.0, 18.0, batch)
        self.switch = rng.uniform(0.1, 0.3, batch) * span
        self.rate = rng.uniform(1.2, 4.0, batch)
        self.noise = rng.normal(0.0, 1.0, (batch, agents, dim))
        self.offsets = ring(rng, batch, agents, dim)
        self.leader_v = speed[:, None] * direction
        self.batch = batch
        self.circles = self._circles(obstacles, direction)

    def _circles(self, obstacles, direction):
        across = self.across
        if obstacles <= 2:
            centers = [np.zeros_like(across), -40.0 * across + 5.0 * direction]
            return [circle(centers[i], (5.0, 3.0)[i]) for i in range(obstacles)]
        return [circle(np.zeros_like(across), 5.0)] + [circle(-40.0 * (i + 1) * across, 3.0)
                                                      for i in range(obstacles - 1)]

    def context(self, k, t, latched, stage):
        leader_r = self.leader_v * (t - self.closest)[:, None] + self.lateral[:, None] * self.across
        decay = np.exp(-self.rate * t)[:, None, None]
        wobble = 1.0 + 0.05 * np.sin(t + np.arange(self.batch))[:, None, None]
        positions = leader_r[:, None, :] + self.offsets * wobble
        velocities = self.leader_v[:, None, :] + self.noise * decay
        for i, c in enumerate(self.circles):
            latched[:, i] |= c.passed(leader_r, self.leader_v, t, {})
        ctx = context(k, t, positions, velocities, leader_r, self.leader_v, self.circles,
                      passed=latched.all(axis=1))
        if stage in ("observe", "control"):
            # without obstacles there is nothing to avoid: the first mode throughout
            ctx.mode = ((t >= self.switch) & bool(self.circles)).astype(np.int64)
        if stage == "observe":
            accel = -self.rate[:, None, None] * self.noise * decay
            ctx.acceleration = accel
            ctx.saturated = np.sqrt(np.sum(accel**2, axis=-1)) > 1.5
        return ctx


# -- building blocks -------------------------------------------------------------

def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v)


def ring(rng, batch, agents, dim):
    """Offsets of agents on a jittered ring (radius >= 3 m), shape (B, A, D)."""
    radius = max(3.0, 3.0 * agents / (2.0 * np.pi))
    angle = 2.0 * np.pi * np.arange(agents) / agents + rng.uniform(-0.15, 0.15, (batch, agents))
    offsets = np.zeros((batch, agents, dim))
    offsets[..., 0] = radius * np.cos(angle)
    offsets[..., 1] = radius * np.sin(angle)
    if dim > 2:
        offsets[..., 2:] = rng.uniform(-1.0, 1.0, (batch, agents, dim - 2))
    return offsets


class TestCircle(Obstacle):
    """The kit's own circle obstacle (a vertical cylinder in 3-D), a test double.

    The conformance kit imports no built-in plug-in (docs/architecture.md,
    "Layers"): the contexts it builds measure obstacles with this double,
    whose arithmetic is the same, operation by operation, as the built-in
    ``circle`` kind's.
    """

    __test__ = False  # not a pytest test class
    name = "conformance-test-circle"
    params = (
        Param("center", "m", "centre (x, y)", REQUIRED, kind="vector"),
        Param("radius", "m", "radius of the surface", REQUIRED, lower=0.0),
    )

    def validate(self):
        self._center = np.asarray(self.center[:2], dtype=np.float64)

    def measure(self, positions, t, params):
        return circle_measure(positions, self._center)


def circle(center, radius):
    """A circle obstacle (:class:`TestCircle`)."""
    return TestCircle(center=[float(c) for c in center], radius=float(radius))


def clear_circles(rng, positions, leader_r, count):
    """``count`` random circles at least 2 m clear of every agent and of the leader."""
    circles = []
    points = np.concatenate([positions.reshape(-1, positions.shape[-1]), leader_r], axis=0)
    dim = positions.shape[-1]
    while len(circles) < count:
        center = rng.uniform(-45.0, 45.0, dim)
        radius = rng.uniform(2.0, 8.0)
        if np.min(np.linalg.norm(points[:, :2] - center[:2], axis=-1)) > radius + 2.0:
            circles.append(circle(center, radius))
    return circles


def context(step, t, positions, velocities, leader_r, leader_v, circles, passed):
    """A StepContext with the obstacles measured as the engine measures them."""
    batch, agents, dim = positions.shape
    if circles:
        measured = [c.measure(positions, t, {}) for c in circles]
        distance = np.stack([m[0] for m in measured], axis=1)
        direction = np.stack([m[1] for m in measured], axis=1)
        leader_distance = np.min([c.measure(leader_r[:, None, :], t, {})[0][:, 0] for c in circles],
                                 axis=0)
        radii = np.stack([c.radius_of({}, batch) for c in circles], axis=1)
    else:
        distance = np.zeros((batch, 0, agents))
        direction = np.zeros((batch, 0, agents, dim))
        leader_distance = np.full(batch, np.inf)
        radii = np.zeros((batch, 0))
        passed = np.ones(batch, dtype=bool)
    return StepContext(step, float(t), positions, velocities, leader_r, leader_v, distance,
                       direction, radii, leader_distance, np.asarray(passed, dtype=bool))


# -- copies for the checks ------------------------------------------------------------

def snapshot_ctx(ctx: StepContext) -> dict:
    """Copies of the constructor fields and late fields of a context."""
    out = {}
    for key in (*CTX_FIELDS, *CTX_LATE):
        value = ctx.__dict__.get(key)
        out[key] = value.copy() if isinstance(value, np.ndarray) else value
    return out


def clone_ctx(snapshot: dict, warm: bool = False) -> StepContext:
    """A fresh context from a snapshot; ``warm``: caches computed and everything read-only."""
    ctx = StepContext(*[copy(snapshot[k]) for k in CTX_FIELDS])
    for key in CTX_LATE:
        setattr(ctx, key, copy(snapshot[key]))
    if warm:
        for key in CTX_CACHED:
            getattr(ctx, key)
        for value in ctx.__dict__.values():
            if isinstance(value, np.ndarray):
                value.setflags(write=False)
    return ctx


def slice_ctx(snapshot: dict, b: int) -> StepContext:
    """Candidate ``b`` of a snapshot as a context of batch one."""
    sliced = {}
    for key, value in snapshot.items():
        if isinstance(value, np.ndarray) and key not in StepContext.shared:
            value = value[b:b + 1].copy()
        sliced[key] = value
    return clone_ctx(sliced)


# -- contexts that cross thresholds (the kernel checks) ---------------------------------

def make_crowded_context(rng: np.random.Generator | int | None = None, *, batch: int = BATCH,
                         agents: int = AGENTS, dim: int = 2, obstacles: int = 1,
                         stage: str = "observe", modes: int = 2, step: int = 0, dt: float = DT,
                         nonfinite: bool = False) -> StepContext:
    """A random context in which checks' thresholds are crossed, as :func:`make_context` otherwise.

    Each candidate's ring is shrunk by its own factor (0.2 to 1.2: some agent
    pairs nearer than 2 m), and each circle is placed beside a random agent,
    its surface -1 to 3 m from it (through it, touching, or just clear), so
    that clearances straddle the usual thresholds. With ``nonfinite`` the
    last candidate's first agent has a ``nan`` position and its second an
    ``inf`` velocity (a diverged run, measured as the engine measures it).
    """
    if stage not in STAGES:
        raise ValueError(f"stage must be observe, control or schedule, got {stage!r}")
    rng = np.random.default_rng(rng)
    leader_r = rng.uniform(-20.0, 20.0, (batch, dim))
    leader_v = rng.uniform(-5.0, 5.0, (batch, dim))
    shrink = rng.uniform(0.2, 1.2, batch)[:, None, None]
    positions = leader_r[:, None, :] + ring(rng, batch, agents, dim) * shrink
    velocities = leader_v[:, None, :] + rng.normal(0.0, 1.0, (batch, agents, dim))
    circles = []
    for _ in range(obstacles):
        b, i = rng.integers(batch), rng.integers(agents)
        radius, gap = rng.uniform(2.0, 8.0), rng.uniform(-1.0, 3.0)
        angle = rng.uniform(0.0, 2.0 * np.pi)
        center = positions[b, i, :2] - (radius + gap) * np.array([np.cos(angle), np.sin(angle)])
        circles.append(circle(center, radius))
    if nonfinite:
        positions[-1, 0, 0] = np.nan
        velocities[-1, min(1, agents - 1), -1] = np.inf
    with np.errstate(invalid="ignore"):
        ctx = context(step, step * dt, positions, velocities, leader_r, leader_v, circles,
                      passed=rng.random(batch) < 0.5)
    if stage in ("observe", "control"):
        ctx.mode = rng.integers(0, modes, batch).astype(np.int64)
    if stage == "observe":
        ctx.acceleration = rng.normal(0.0, 1.5, (batch, agents, dim))
        ctx.saturated = rng.random((batch, agents)) < 0.3
    return ctx
