"""Dominance on a front: the non-dominated points, the knee, the hypervolume.

Every function takes points in minimisation form, shape (N, k): an objective to
maximise is negated first (:func:`minimised` with its senses).
"""

from __future__ import annotations

import numpy as np


def as_minimised(values, senses):
    """``values`` (N, k) with each objective to maximise negated; its own inverse."""
    signs = np.array([1.0 if s == "min" else -1.0 for s in senses])
    return values * signs


def non_dominated(points: np.ndarray) -> np.ndarray:
    """Rows of ``points`` (minimisation, (N, k)) that no other row dominates; duplicates once."""
    from pymoo.util.nds.non_dominated_sorting import NonDominatedSorting

    if len(points) == 0:
        return np.zeros(0, dtype=int)
    _, unique = np.unique(points, axis=0, return_index=True)
    unique = np.sort(unique)
    front = NonDominatedSorting().do(points[unique], only_non_dominated_front=True)
    return np.sort(unique[front])


def knee_point(points: np.ndarray) -> int:
    """Index of the knee of a front (minimisation, (P, k)): farthest from the extremes' hyperplane."""
    if len(points) <= 2:
        return 0
    low, high = points.min(axis=0), points.max(axis=0)
    scaled = (points - low) / np.where(high > low, high - low, 1.0)
    k = points.shape[1]
    extremes = scaled[np.argmin(scaled, axis=0)] if k > 2 else scaled[[np.argmin(scaled[:, 0]),
                                                                        np.argmin(scaled[:, 1])]]
    if k == 2:
        a, b = extremes
        direction = (b - a) / (np.linalg.norm(b - a) or 1.0)
        offset = scaled - a
        distance = np.abs(offset[:, 0] * direction[1] - offset[:, 1] * direction[0])
        below = offset @ np.array([direction[1], -direction[0]])
        distance = np.where(below >= 0, distance, -distance)  # only points towards the ideal count
    else:
        distance = -np.sum(scaled, axis=1)  # closest to the ideal point in many dimensions
    return int(np.argmax(distance))


def hypervolume(points: np.ndarray, reference: np.ndarray) -> float:
    """Hypervolume of ``points`` (minimisation, (N, k)) against ``reference`` (k,)."""
    from pymoo.indicators.hv import HV

    return float(HV(ref_point=reference)(points)) if len(points) and len(reference) else 0.0


def default_reference_point(points: np.ndarray) -> np.ndarray:
    """A reference point just worse than every feasible point (minimisation)."""
    if len(points) == 0:
        return np.zeros(0)
    worst, best = points.max(axis=0), points.min(axis=0)
    return worst + 0.1 * np.maximum(worst - best, 1e-9)
