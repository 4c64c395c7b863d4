"""A uniform-grid cell list for kernels of range-limited terms (public).

A term whose pairs farther apart than a range contribute exactly zero need not visit
every agent: within range of agent ``i`` lie only agents of the ``3^D`` grid cells round
``i``'s, for cells at least as wide as the range. :func:`build_cells` sorts the agents
into a hashed grid once a step (a term's ``prepare`` kernel), :func:`gather_cells` lists
agent ``i``'s candidates **in ascending index order**, so a kernel that sums over them,
skipping those beyond range, adds the same values in the same order as a numpy method
that sums over every ``j`` with the far pairs set to exactly zero: bit for bit the same
result, at O(k) a agent instead of O(A). The built-in inter-agent terms use it
(``plugins/terms_kernels.py``); a third party's term does the same:

1. ``kernel_pack`` reserves ``cell_list_size(layout.agents, layout.dim)`` floats of
   ``scratch`` (at ``offset``, usually 0) and packs the range;
2. its ``prepare`` kernel (``prepare_reads=("positions", "scratch")``) calls
   ``build_cells(positions, cell_width(reach), scratch, offset, CELL_LIST_MIN_AGENTS)``;
3. its ``accelerate`` kernel, when ``scratch[offset] != 0.0`` (built), loops over
   ``n in range(gather_cells(i, positions, scratch, offset))`` reading
   ``j = int(scratch[candidates_at(scratch, offset, A, D) + n])``, else over every ``j``.

The grid is not built (every agent visited, the same sums) below
:data:`CELL_LIST_MIN_AGENTS` agents, without a range, or when a position is not
finite (numpy's comparison keeps a ``nan`` pair, the grid could not place it).

Scratch layout from ``offset`` (float64; indices and cell coordinates are exact in it):
``[built, M, head (M), next (A), cell coordinates (A * D), candidates (A)]`` with the
bucket count ``M`` the power of two at least ``2 A``.
"""

from __future__ import annotations

import math

import numpy as np

from formation.kernels import kernel
from formation.kernels.jit import STEP, compiled

CELL_LIST_MIN_AGENTS = 256
"""Below this many agents a kernel visits every agent, and the loop every pair for the
closest one: the grid costs more than it saves (``benchmarks/neighbours.py``: with about 8
neighbours in range the two cost the same near 256 agents, the grid 2x less at 512)."""

_WIDEN = 1.0 + 1e-9
"""Cells a hair wider than the range, so no rounding of ``x / width`` puts a pair within
range two cells apart."""


def _buckets(agents: int) -> int:
    return 1 << max(1, int(2 * agents - 1).bit_length())


def cell_list_size(agents: int, dim: int) -> int:
    """float64 values of scratch a cell list of ``agents`` in ``dim`` dimensions needs."""
    return 2 + _buckets(agents) + agents + agents * dim + agents


def cell_width(reach: float) -> float:
    """The grid's cell width for a range ``reach`` (``inf`` without one)."""
    return reach * _WIDEN


@kernel
def _bucket(cx, cy, cz, buckets):
    key = (int(cx) * 73856093) ^ (int(cy) * 19349663) ^ (int(cz) * 83492791)
    return key & (buckets - 1)


@compiled(STEP)         # called, not inlined: one compiled copy for every caller
def build_cells(positions, width, scratch, offset, min_agents):
    """Sort the agents (A, D) into the hashed grid of cells ``width`` wide, in ``scratch``.

    Leaves ``scratch[offset]`` 1.0 when built, 0.0 when the kernel should visit every agent.
    """
    agents, dim = positions.shape[0], positions.shape[1]
    scratch[offset] = 0.0
    if agents < min_agents or not width < np.inf:
        return
    for i in range(agents):
        for d in range(dim):
            if not abs(positions[i, d]) < 1e15 * width:   # nan, inf, or beyond exact cells
                return
    buckets = 2                       # as _buckets(agents): the power of two >= 2 A
    while buckets < 2 * agents:
        buckets *= 2
    scratch[offset + 1] = buckets
    head, chain = offset + 2, offset + 2 + buckets
    cells = chain + agents
    for m in range(buckets):
        scratch[head + m] = -1.0
    for i in range(agents):
        cx = math.floor(positions[i, 0] / width)
        cy = math.floor(positions[i, 1] / width)
        cz = math.floor(positions[i, 2] / width) if dim == 3 else 0.0
        scratch[cells + dim * i] = cx
        scratch[cells + dim * i + 1] = cy
        if dim == 3:
            scratch[cells + dim * i + 2] = cz
        m = _bucket(cx, cy, cz, buckets)
        scratch[chain + i] = scratch[head + m]
        scratch[head + m] = i
    scratch[offset] = 1.0


@kernel
def candidates_at(scratch, offset, agents, dim):
    """Where :func:`gather_cells` leaves its list in ``scratch``."""
    return offset + 2 + int(scratch[offset + 1]) + agents + agents * dim


@compiled(STEP)         # called, not inlined: one compiled copy for every caller
def gather_cells(i, positions, scratch, offset):
    """Agent ``i``'s candidates (every other agent in the ``3^D`` cells round its own), in
    ascending order at :func:`candidates_at`; returns how many."""
    agents, dim = positions.shape[0], positions.shape[1]
    buckets = int(scratch[offset + 1])
    head, chain = offset + 2, offset + 2 + buckets
    cells = chain + agents
    out = cells + agents * dim
    count = 0
    ox, oy = scratch[cells + dim * i], scratch[cells + dim * i + 1]
    oz = scratch[cells + dim * i + 2] if dim == 3 else 0.0
    depth = 1 if dim == 3 else 0
    for sx in range(-1, 2):
        for sy in range(-1, 2):
            for sz in range(-depth, depth + 1):
                cx, cy, cz = ox + sx, oy + sy, oz + sz
                j = int(scratch[head + _bucket(cx, cy, cz, buckets)])
                while j >= 0:
                    if (j != i and scratch[cells + dim * j] == cx
                            and scratch[cells + dim * j + 1] == cy
                            and (dim == 2 or scratch[cells + dim * j + 2] == cz)):
                        k = count          # insertion into the ascending list
                        while k > 0 and scratch[out + k - 1] > j:
                            scratch[out + k] = scratch[out + k - 1]
                            k -= 1
                        scratch[out + k] = j
                        count += 1
                    j = int(scratch[chain + j])
    return count


@kernel
def cell_list_floats(agents, dim):
    """:func:`cell_list_size` inside compiled code."""
    buckets = 2
    while buckets < 2 * agents:
        buckets *= 2
    return 2 + buckets + agents + agents * dim + agents


@compiled(STEP)         # called, not inlined: one compiled copy for every caller
def _all_pairs_squared(r):
    smallest = np.inf      # sqrt is monotonic: the least square gives the least distance
    for i in range(r.shape[0]):
        for j in range(i + 1, r.shape[0]):
            s = 0.0
            for d in range(r.shape[1]):
                x = r[i, d] - r[j, d]
                s += x * x
            if s != s or smallest != smallest:
                smallest = np.nan
            elif s < smallest:
                smallest = s
    return smallest


@compiled(STEP)         # called, not inlined: one compiled copy for every caller
def closest_squared(r, work, offset, min_agents):
    """The least squared distance between two of the agents ``r`` (A, D), exactly as the
    all-pairs loop gives it (``nan`` if any is), in O(A k) for ``min_agents`` or more.

    The grid's cells are the swarm's extent over ``A^(1/D)`` wide: if some pair of
    neighbouring cells is closer than a cell, the closest pair is among them (every pair
    closer than a cell is), and the minimum does not depend on the order visited; else, or
    with a position that is not finite, every pair is visited. ``work`` holds
    :func:`cell_list_floats` values from ``offset``.
    """
    agents, dim = r.shape[0], r.shape[1]
    if agents < min_agents:
        return _all_pairs_squared(r)
    extent = 0.0
    for d in range(dim):
        low, high = np.inf, -np.inf
        for i in range(agents):
            x = r[i, d]
            if not abs(x) < np.inf:
                return _all_pairs_squared(r)
            low, high = min(low, x), max(high, x)
        extent = max(extent, high - low)
    width = extent / agents ** (1.0 / dim)
    if not width > 0.0:
        return _all_pairs_squared(r)
    build_cells(r, width * _WIDEN, work, offset, 0)
    if work[offset] == 0.0:
        return _all_pairs_squared(r)
    at = candidates_at(work, offset, agents, dim)
    best = np.inf
    for i in range(agents):
        for n in range(gather_cells(i, r, work, offset)):
            j = int(work[at + n])
            if j > i:
                s = 0.0
                for d in range(dim):
                    x = r[i, d] - r[j, d]
                    s += x * x
                best = min(best, s)
    if best <= width * width:
        return best
    return _all_pairs_squared(r)
