"""Controller terms that hold a formation shape other than the paper's ring.

Each returns its signed contribution to every agent's acceleration, shape
(B, A, D), in the style of :mod:`formation.plugins.terms`.
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from formation.interfaces import ControllerTerm, column
from formation.kernels import NoKernel, Packed, TermKernels
from formation.params import REQUIRED, Param


class LeaderOffsetSpring(ControllerTerm):
    """Spring towards a per-agent slot next to the leader: ``-gain * (r_i - r_vl - offset_i)``.

    The paper's :class:`~formation.plugins.terms.LeaderRingSpring` pulls every
    agent onto one ring round the leader, so it holds no particular shape (a
    square only by the agents' mutual repulsion). This term gives each agent
    its own slot, so any shape (a V, a line, a grid) is held; combine it with
    ``leader-velocity-match`` for damping.

    Parameters
    ----------
    gain : float, 1/s^2
        Spring stiffness towards the slot (the role of the paper's ``k_rvl``).
    offsets : list of list of float, m
        One slot per agent, in agent order: the agent's desired position
        minus the leader's, with ``agents.dim`` components each.
    frame : {"world", "heading"}
        ``world``: offsets along the world axes. ``heading``: offsets turn
        with the leader's direction of flight; the first component points
        along the leader's velocity, the second to its left (in 3-D the
        rotation is about z, by the heading of the horizontal velocity, and
        the third component is kept). A leader without horizontal speed
        gives world axes, so with ``heading`` prefer a leader that keeps
        moving (``after_end: continue``).
    """

    params = (
        Param("gain", "1/s^2", "slot-spring stiffness", role="gain", lower=0.0),
        Param("offsets", "m", "one slot per agent, relative to the leader", REQUIRED,
              kind="vectors"),
        Param("frame", "-", "offsets along the world axes or turning with the leader's heading",
              "world", kind="str", choices=("world", "heading")),
    )
    #: sample parameters for formation.testing (four agents; 2-D and 3-D)
    conformance_params: ClassVar = [
        {"offsets": [[0.0, 0.0], [-4.0, 4.0], [-4.0, -4.0], [-8.0, 0.0]]},
        {"offsets": [[0.0, 0.0], [-4.0, 4.0], [-4.0, -4.0], [-8.0, 0.0]], "frame": "heading"},
        {"offsets": [[1.0, 0.0, 0.0], [0.0, 1.0, 0.5], [-1.0, 0.0, -0.5], [0.0, -1.0, 0.0]],
         "frame": "heading"},
    ]

    kernels = TermKernels(accelerate="formation.plugins.terms_kernels:offset_spring",
                          reads=("positions", "leader_position", "leader_velocity"))

    def kernel_pack(self, layout):
        """(turns with the heading, the slots (A, D) row by row)."""
        if self.frame not in ("world", "heading"):
            raise NoKernel(f"frame={self.frame!r}")
        self.check_dimensions(layout.agents, layout.dim)
        return Packed([1.0 if self.frame == "heading" else 0.0, *self._offsets.reshape(-1)])

    def validate(self):
        if len({len(o) for o in self.offsets}) != 1:
            raise ValueError("offsets: expected every offset to have the same number of components")
        if len(self.offsets[0]) not in (2, 3):
            raise ValueError("offsets: expected 2 or 3 components per offset")
        self._offsets = np.asarray(self.offsets, dtype=np.float64)

    def check_dimensions(self, agents, dim):
        if self._offsets.shape != (agents, dim):
            raise ValueError(f"offsets: expected {agents} offsets (agents.count) of {dim} components "
                             f"(agents.dim), got {len(self.offsets)} of {len(self.offsets[0])}")

    def slots(self, leader_velocity: np.ndarray) -> np.ndarray:
        """Offsets in world axes for a leader velocity ``(B, D)``, shape (B, A, D) (m)."""
        offsets = self._offsets
        batch = leader_velocity.shape[0]
        if self.frame == "world":
            return np.broadcast_to(offsets, (batch, *offsets.shape))
        horizontal = leader_velocity[:, :2]
        speed = np.sqrt(np.sum(horizontal**2, axis=-1))
        moving = speed > 0.0
        safe = np.where(moving, speed, 1.0)
        cos = np.where(moving, horizontal[:, 0] / safe, 1.0)[:, None]
        sin = np.where(moving, horizontal[:, 1] / safe, 0.0)[:, None]
        out = np.empty((batch, *offsets.shape))
        out[..., 0] = cos * offsets[:, 0] - sin * offsets[:, 1]
        out[..., 1] = sin * offsets[:, 0] + cos * offsets[:, 1]
        if offsets.shape[1] > 2:
            out[..., 2:] = offsets[:, 2:]
        return out

    def acceleration(self, ctx, params):
        agents, dim = ctx.positions.shape[1:]
        if self._offsets.shape != (agents, dim):
            raise ValueError(f"offsets: expected {agents} offsets of {dim} components "
                             f"(agents.count x agents.dim), got {self._offsets.shape[0]} of "
                             f"{self._offsets.shape[1]}")
        error = ctx.leader_offset - self.slots(ctx.leader_velocity)
        return -column(params["gain"]) * error

    def jacobian(self, ctx, params):
        batch, agents, dim = ctx.positions.shape
        d_r = np.zeros((batch, agents, dim, agents, dim))
        idx = np.arange(agents)
        d_r[:, idx, :, idx, :] = -params["gain"][None, :, None, None] * np.eye(dim)
        return d_r, np.zeros_like(d_r)
