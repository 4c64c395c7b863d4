"""A third party's range-limited term, written as docs/plugins.md shows: cohesion towards the
neighbours within ``radius``, ``gain * sum_{|r_j - r_i| <= radius} (r_j - r_i)``, with kernels
that use the public cell list (:mod:`formation.kernels.neighbours`) for large swarms.

It lives outside ``plugins/`` on purpose: the neighbour search is a public contract, not a
built-in's privilege (tests/test_neighbourhoods.py checks it bit for bit against its numpy
method, with and without a grid).
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from formation.interfaces import ControllerTerm, column
from formation.kernels import Packed, TermKernels, kernel
from formation.kernels.neighbours import (CELL_LIST_MIN_AGENTS, build_cells, candidates_at,
                                          cell_list_size, cell_width, gather_cells)
from formation.params import Param


class RangedCohesion(ControllerTerm):
    """Cohesion ``gain * sum_j (r_j - r_i)`` over the agents within ``radius``.

    Parameters
    ----------
    gain : float, 1/s^2
    radius : float, m
    """

    params = (Param("gain", "1/s^2", "cohesion weight", role="gain", lower=0.0),
              Param("radius", "m", "neighbours farther away are not seen", 5.0, lower=0.0,
                    lower_open=True))
    conformance_params: ClassVar = [{}, {"radius": 2.5}]
    kernels = TermKernels(accelerate="ranged_cohesion:accelerate", reads=("positions", "scratch"),
                          prepare="ranged_cohesion:prepare", prepare_reads=("positions", "scratch"))

    def kernel_pack(self, layout):
        return Packed(data=[self.radius * self.radius, cell_width(self.radius),
                            CELL_LIST_MIN_AGENTS],
                      scratch=cell_list_size(layout.agents, layout.dim))

    def acceleration(self, ctx, params):
        toward = -ctx.relative_positions                          # r_j - r_i
        beyond = ctx.squared_distances > self.radius * self.radius
        return column(params["gain"]) * np.sum(np.where(beyond[..., None], 0.0, toward), axis=2)


@kernel
def prepare(data, tune, positions, scratch):
    build_cells(positions, data[1], scratch, 0, data[2])


@kernel
def accelerate(i, gain, data, tune, positions, scratch):
    r, reach2 = positions, data[0]
    three = r.shape[1] == 3
    listed = scratch[0] != 0.0
    count = gather_cells(i, r, scratch, 0) if listed else r.shape[0]
    at = candidates_at(scratch, 0, r.shape[0], r.shape[1]) if listed else 0
    px = py = pz = 0.0
    for n in range(count):
        j = int(scratch[at + n]) if listed else n
        if j == i:
            continue
        dx = r[j, 0] - r[i, 0]
        dy = r[j, 1] - r[i, 1]
        dz = r[j, 2] - r[i, 2] if three else 0.0
        d2 = 0.0
        d2 += dx * dx
        d2 += dy * dy
        if three:
            d2 += dz * dz
        if d2 > reach2:
            continue
        px += dx
        py += dy
        pz += dz
    return gain * px, gain * py, gain * pz
