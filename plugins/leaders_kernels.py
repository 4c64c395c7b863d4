"""Kernels of the built-in leaders (:mod:`formation.plugins.leaders`), on the contract of
:mod:`formation.kernels`."""

from __future__ import annotations

from formation.kernels import kernel


@kernel
def constant_velocity(data, t, position, velocity):
    """``data`` = (start (D), velocity (D)): position ``start + velocity t``."""
    dim = position.shape[0]
    position[0] = data[0] + data[dim] * t
    position[1] = data[1] + data[dim + 1] * t
    velocity[0] = data[dim]
    velocity[1] = data[dim + 1]
    if dim == 3:
        position[2] = data[2] + data[dim + 2] * t
        velocity[2] = data[dim + 2]


@kernel
def waypoints(data, t, position, velocity):
    """``data`` = (points N, speed, stop at the end, points (N, D), units (N - 1, D),
    arrival times (N,)): along the legs at ``speed``; past the end stop or continue."""
    dim = position.shape[0]
    n_points = int(data[0])
    speed = data[1]
    stop = data[2] != 0.0
    points = 3
    units = points + n_points * dim
    arrive = units + (n_points - 1) * dim
    count = 0                                 # np.searchsorted(arrive, t, side="right")
    while count < n_points and data[arrive + count] <= t:
        count += 1
    leg = min(count - 1, n_points - 2)
    leg = max(leg, 0)
    if t >= data[arrive + n_points - 1] and stop:
        for d in range(dim):
            position[d] = data[points + (n_points - 1) * dim + d]
            velocity[d] = 0.0
    else:
        elapsed = t - data[arrive + leg]
        for d in range(dim):
            velocity[d] = data[units + leg * dim + d] * speed
            position[d] = data[points + leg * dim + d] + velocity[d] * elapsed
