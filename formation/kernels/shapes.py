"""numpy geometry that plug-ins and the conformance kit share (imports no numba, so loading a
plug-in stays cheap)."""

from __future__ import annotations

import numpy as np


def circle_measure(positions: np.ndarray, center: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distance from a vertical axis through ``center`` and the unit direction away from it.

    Parameters
    ----------
    positions : ndarray, shape (B, N, D)
    center : ndarray, shape (2,) or (B, 1, 2)
        The axis's x-y position, for every candidate or per candidate.

    Returns
    -------
    distance : ndarray, shape (B, N)
    direction : ndarray, shape (B, N, D)
        ``0`` in z, and everywhere for a point on the axis.
    """
    offset = positions[..., :2] - center
    distance = np.sqrt(np.sum(offset**2, axis=-1))
    # a point exactly at the centre (the paper's leader at t = 10 s) has no direction
    direction = np.divide(offset, distance[..., None], out=np.zeros_like(offset),
                          where=distance[..., None] > 0.0)
    if positions.shape[-1] > 2:
        pad = np.zeros(positions.shape[:-1] + (positions.shape[-1] - 2,))
        direction = np.concatenate([direction, pad], axis=-1)
    return distance, direction
