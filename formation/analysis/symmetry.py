"""The formation's continuous symmetries: rotations about the leader and translations.

An equilibrium of a formation law is rarely isolated: a ring of agents may turn
about the leader, a law without a leader term may drift. :func:`symmetries` finds
which of those motions the position stiffness does not resist, so the
equilibrium search (:mod:`formation.analysis.equilibrium`) and the linearisation
(:mod:`formation.analysis.linearise`) can set them aside.
"""

from __future__ import annotations

import itertools

import numpy as np


def symmetry_generators(offsets: np.ndarray) -> list[tuple[str, np.ndarray]]:
    """Candidate continuous symmetries at ``offsets`` (A, D): rotations about the leader, translations.

    Each is ``(name, g)`` with ``g`` the unit tangent (A*D,) of the motion.
    """
    agents, dim = offsets.shape
    out = []
    axes = "xyz"
    for p, q in itertools.combinations(range(dim), 2):
        tangent = np.zeros_like(offsets)
        tangent[:, p] = -offsets[:, q]
        tangent[:, q] = offsets[:, p]
        norm = np.linalg.norm(tangent)
        if norm > 1e-12 * max(1.0, np.linalg.norm(offsets)):
            out.append((f"rotation {axes[p]}{axes[q]}", tangent.ravel() / norm))
    for k in range(dim):
        tangent = np.zeros_like(offsets)
        tangent[:, k] = 1.0
        out.append((f"translation {axes[k]}", tangent.ravel() / np.sqrt(agents)))
    return out


def symmetries(offsets: np.ndarray, stiffness: np.ndarray, tol: float = 1e-7):
    """The generators along which the position stiffness vanishes.

    Parameters
    ----------
    offsets : ndarray, shape (A, D)
    stiffness : ndarray, shape (m, A*D)
        A derivative with respect to rho at the equilibrium (d command / d rho,
        or the closed loop's d (d rho/dt, d w/dt) / d rho).
    tol : float
        Relative to the stiffness's largest entry.

    Returns
    -------
    names : list of str
    basis : ndarray, shape (A*D, m)
        Orthonormal basis of their span.
    """
    scale = max(1e-300, float(np.max(np.abs(stiffness))))
    names, vectors = [], []
    for name, g in symmetry_generators(offsets):
        if np.linalg.norm(stiffness @ g) <= tol * scale:
            names.append(name)
            vectors.append(g)
    if not vectors:
        return [], np.zeros((offsets.size, 0))
    q, r = np.linalg.qr(np.array(vectors).T)
    keep = np.abs(np.diag(r)) > 1e-9
    return [n for n, k in zip(names, keep) if k], q[:, keep]


def shape_signature(offsets: np.ndarray) -> np.ndarray:
    """Sorted leader distances then sorted pair distances: equal for congruent formations."""
    lead = np.sort(np.linalg.norm(offsets, axis=1))
    i, j = np.triu_indices(len(offsets), k=1)
    pairs = np.sort(np.linalg.norm(offsets[i] - offsets[j], axis=1))
    return np.concatenate([lead, pairs])


def align(reference: np.ndarray, target: np.ndarray, reflections: bool = True):
    """Rotate (and relabel) ``reference`` (A, D) to best match ``target`` (A, D).

    Tries every relabelling for up to 7 agents (Kabsch for the rotation about
    the leader), else keeps the labels. Returns candidates sorted by their
    distance to ``target``: a list of ``(distance, aligned (A, D))``.
    """
    agents, dim = reference.shape
    perms = itertools.permutations(range(agents)) if agents <= 7 else [tuple(range(agents))]
    out = []
    for perm in perms:
        ref = reference[list(perm)]
        u, _, vt = np.linalg.svd(ref.T @ target)
        for flip in ((1.0, -1.0) if reflections else (1.0,)):
            d = np.ones(dim)
            d[-1] = np.sign(np.linalg.det(u @ vt)) * flip
            rot = u @ np.diag(d) @ vt
            aligned = ref @ rot
            out.append((float(np.linalg.norm(aligned - target)), aligned))
    out.sort(key=lambda item: item[0])
    return out
