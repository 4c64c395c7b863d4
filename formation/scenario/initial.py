"""Initial conditions of the agents: written out, or from a seeded generator."""

from __future__ import annotations

import numpy as np

from formation.params import REQUIRED, Param
from formation.scenario.validation import Where

FRAME = Param("frame", "-", "positions and velocities are offsets from the leader's state at "
              "t = 0 (leader) or absolute (world)", "leader", kind="str", choices=("leader", "world"))
POSITIONS = Param("positions", "m", "one position per agent", REQUIRED, kind="vectors")
VELOCITIES = Param("velocities", "m/s", "one velocity per agent (default: zero offset)", None,
                   kind="vectors", optional=True)
NOISE_SCALE = Param("scale", "m/s", "the noise is scale * values", REQUIRED, lower=0.0)
NOISE_VALUES = Param("values", "-", "noise samples in the order a1x, a1y, a2x, ...", REQUIRED,
                     kind="vector")
GENERATOR = (
    Param("shape", "-", "ring: evenly on a circle round the leader; random-disc: uniform in a disc",
          "ring", kind="str", choices=("ring", "random-disc")),
    Param("radius", "m", "ring or disc radius", REQUIRED, lower=0.0, lower_open=True),
    Param("position_noise", "m", "standard deviation of added position noise", 0.0, lower=0.0),
    Param("velocity_noise", "m/s", "standard deviation of added velocity noise", 0.0, lower=0.0),
    Param("min_separation", "m", "random-disc: redraw until agents are this far apart", 0.0, lower=0.0),
    Param("seed", "-", "seed of numpy's default_rng", REQUIRED, kind="int", lower=0),
)


def build_initial(where: Where, agents_node, count: int, dim: int, leader) -> tuple[np.ndarray, np.ndarray]:
    """Initial positions and velocities, each shape (A, D), from ``agents.initial``."""
    node = where.mapping(agents_node, "initial", "agents.initial")
    leader_r, leader_v = (np.asarray(a[0]) for a in leader.state(0.0, 1))
    if "generator" in node:
        where.keys(node, "agents.initial", ["generator"])
        return _generate(where, node, count, dim, leader_r, leader_v)
    where.keys(node, "agents.initial", ["frame", "positions", "velocities", "velocity_noise"])
    frame = where.field(node, FRAME, "agents.initial")
    positions = _sized(where, node, POSITIONS, count, dim)
    velocities = _sized(where, node, VELOCITIES, count, dim)
    if velocities is None:
        velocities = np.zeros((count, dim))
    if frame == "leader":
        positions = leader_r + positions
        velocities = leader_v + velocities
    noise = where.mapping(node, "velocity_noise", "agents.initial.velocity_noise", required=False)
    if noise is not None:
        path = "agents.initial.velocity_noise"
        where.keys(noise, path, ["scale", "values"])
        scale = where.field(noise, NOISE_SCALE, path)
        values = where.field(noise, NOISE_VALUES, path)
        if len(values) != count * dim:
            raise where.error(noise, "values", f"{path}.values",
                              f"expected {count * dim} numbers ({count} agents x {dim}), got {len(values)}")
        velocities = velocities + scale * np.asarray(values).reshape(count, dim)
    return positions, velocities


def _sized(where: Where, node, param: Param, count: int, dim: int):
    value = where.field(node, param, "agents.initial")
    if value is None:
        return None
    path = f"agents.initial.{param.name}"
    if len(value) != count:
        raise where.error(node, param.name, path,
                          f"expected {count} entries (agents.count), got {len(value)}")
    for i, item in enumerate(value):
        if len(item) != dim:
            raise where.error(node[param.name], i, f"{path}[{i}]",
                              f"expected {dim} components (agents.dim), got {len(item)}")
    return np.asarray(value, dtype=np.float64)


def _generate(where: Where, node, count, dim, leader_r, leader_v):
    path = "agents.initial.generator"
    gen = where.mapping(node, "generator", path)
    where.keys(gen, path, [p.name for p in GENERATOR])
    opts = {p.name: where.field(gen, p, path) for p in GENERATOR}
    rng = np.random.default_rng(opts["seed"])
    if opts["shape"] == "ring":
        angle = 2.0 * np.pi * np.arange(count) / count
        offsets = np.zeros((count, dim))
        offsets[:, 0], offsets[:, 1] = np.cos(angle), np.sin(angle)
        offsets *= opts["radius"]
    else:
        offsets = _random_disc(where, gen, path, rng, count, dim, opts["radius"], opts["min_separation"])
    offsets = offsets + opts["position_noise"] * rng.standard_normal((count, dim))
    velocities = leader_v + opts["velocity_noise"] * rng.standard_normal((count, dim))
    return leader_r + offsets, velocities


DRAW_WORK = 4_000_000
"""Pairwise distances computed at most while drawing a random disc (well under a second)."""


def _random_disc(where, gen, path, rng, count, dim, radius, separation, tries=10_000):
    tries = max(1, min(tries, DRAW_WORK // (count * count)))
    # circles of diameter `separation` round each agent must fit in the disc grown by half of it
    if count > 1 and count * (separation / 2) ** 2 > (radius + separation / 2) ** 2:
        raise where.error(gen, "min_separation", f"{path}.min_separation",
                          f"{count} agents {separation:g} m apart cannot fit in a disc of radius "
                          f"{radius:g} m; expected a smaller separation or a larger radius")
    for _ in range(tries):
        angle = rng.uniform(0.0, 2.0 * np.pi, count)
        rho = radius * np.sqrt(rng.uniform(0.0, 1.0, count))
        offsets = np.zeros((count, dim))
        offsets[:, 0], offsets[:, 1] = rho * np.cos(angle), rho * np.sin(angle)
        gaps = np.linalg.norm(offsets[:, None] - offsets[None], axis=-1)
        np.fill_diagonal(gaps, np.inf)
        if gaps.min() >= separation:
            return offsets
    raise where.error(gen, "min_separation", f"{path}.min_separation",
                      f"no placement of {count} agents {separation:g} m apart found in a disc of "
                      f"radius {radius:g} m after {tries} draws; expected a smaller separation")
