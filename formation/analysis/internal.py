"""The dynamics' internal state in the linearised loop: which of it counts, and how it turns.

A :class:`~formation.interfaces.StatefulDynamics` (an actuator lag, an attitude
loop) adds ``m = A * K`` states to the linearisation, ``x = [rho, w, z]``
(:mod:`formation.analysis.plant`). Two things follow.

*Internal states the model does not read.* A component of ``z`` whose column
is zero in the continuous Jacobian and in the sampled step's (nothing, not
even ``z`` itself, depends on it) is a memoryless copy of something else: the
first-order lag with ``tau = 0`` keeps the command it was given but moves
with it directly. Such a column makes the Jacobian block triangular, with an
eigenvalue exactly 0 per inert component (continuous and sampled alike) and
the rest those of the matrix without its row and column; so inert components are
dropped (:func:`read_states`), and a model without a lag gives the point
mass's poles instead of spurious zeros.

*The symmetry modes.* The formation turned about the leader is an
equilibrium too, with the internal state at rest under that formation's
command; so the neutral direction of the full state is
``(g, 0, dz*/drho g)``, where ``z*`` is the dynamics' ``steady_internal``
(:func:`symmetry_basis`). For the lag ``z* = u`` and the rotation leaves the
command's size unchanged, so the internal part is the command's own turning.
"""

from __future__ import annotations

import numpy as np


def read_states(plant_state: np.ndarray, step_state: np.ndarray, motion: int) -> np.ndarray:
    """Indices of the full state that the model reads: every motion state, and the internal
    states with a nonzero column in the continuous or the sampled Jacobian.

    Parameters
    ----------
    plant_state, step_state : ndarray, shape (S, S)
        ``d [drho, dw, dz] / dx`` and one step's ``d x+ / dx`` (``S = 2n + m``).
    motion : int
        ``2n``: the position and velocity states, always kept.

    Returns
    -------
    ndarray of int, shape (S',)
        Increasing indices; ``arange(S)`` when every internal state is read.
    """
    size = plant_state.shape[-1]
    read = np.ones(size, dtype=bool)
    internal = slice(motion, size)
    read[internal] = (np.any(plant_state[:, internal] != 0.0, axis=0)
                      | np.any(step_state[:, internal] != 0.0, axis=0))
    return np.flatnonzero(read)


def symmetry_basis(position_basis: np.ndarray, internal_tangent: np.ndarray | None,
                   kept: np.ndarray) -> np.ndarray:
    """The symmetry directions of the full state, over the kept states.

    Parameters
    ----------
    position_basis : ndarray, shape (n, s)
        Orthonormal position tangents ``g`` of the formation's symmetries
        (:func:`~formation.analysis.symmetry.symmetries`).
    internal_tangent : ndarray, shape (m, n), or None
        ``d z* / d rho`` at the equilibrium (``None`` or ``m = 0``: a point mass).
    kept : ndarray of int, shape (S',)
        The states kept (:func:`read_states`).

    Returns
    -------
    ndarray, shape (S', s)
        Orthonormal; ``[g; 0]`` for a point mass, exactly.
    """
    n, count = position_basis.shape
    parts = [position_basis, np.zeros_like(position_basis)]
    if internal_tangent is not None and internal_tangent.shape[0]:
        parts.append(internal_tangent @ position_basis)
    basis = np.vstack(parts)[kept]
    if count == 0 or not np.any(basis[2 * n:]):
        return basis
    q, _ = np.linalg.qr(basis)
    return q

