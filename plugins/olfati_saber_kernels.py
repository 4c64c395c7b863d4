"""Kernels of Olfati-Saber's flocking terms (:mod:`formation.plugins.olfati_saber`), on the
contract of :mod:`formation.kernels`.

Each ``accelerate`` takes the term's two gains ``c1, c2`` and returns agent
``i``'s contribution ``(x, y, z)`` (``z`` unused in 2-D) in the numpy method's
order of operations, so the results are bit-identical: sums over ``j`` (or
over obstacles ``k``) in ascending order from 0.0, an agent's own pair
included with the weight 0 the numpy method gives it, ``x ** 2`` as ``x * x``
(numpy's square). The bump's cosine is the C library's ``cos``, as numpy's own
loop is on machines without AVX-512 (numpy's AVX-512 ``cos`` may differ from it
in the last bit; the conformance kit would then report the term).
"""

from __future__ import annotations

import math

from formation.kernels import kernel


@kernel
def _sigma_norm(z2, eps):
    return (math.sqrt(1.0 + eps * z2) - 1.0) / eps


@kernel
def _bump(z, h):
    """``rho_h(z)`` as :func:`formation.plugins.olfati_saber.bump` computes it."""
    if z < h:
        return 1.0
    if z <= 1.0:
        inner = min(max(z, h), 1.0)
        return 0.5 * (1.0 + math.cos(math.pi * (inner - h) / (1.0 - h)))
    return 0.0


@kernel
def _sigma_1(z):
    return z / math.sqrt(1.0 + z * z)


@kernel
def alpha(i, c1, c2, data, tune, positions, velocities):
    """:class:`OlfatiSaberAlpha`: ``c1 sum_j phi_alpha n_ij + c2 sum_j a_ij (p_j - p_i)``.

    ``data`` is ``(range_ratio, epsilon, a, b, bump)``, ``tune`` ``(spacing,)``.
    """
    ratio, eps, a, b, h = data[0], data[1], data[2], data[3], data[4]
    spacing = tune[0]
    reach = ratio * spacing
    r_alpha = _sigma_norm(reach * reach, eps)
    d_alpha = _sigma_norm(spacing * spacing, eps)
    shift = abs(a - b) / math.sqrt(4.0 * a * b)
    r, v = positions, velocities
    three = r.shape[1] == 3
    gx = gy = gz = 0.0
    cx = cy = cz = 0.0
    for j in range(r.shape[0]):
        dx = r[i, 0] - r[j, 0]
        dy = r[i, 1] - r[j, 1]
        dz = r[i, 2] - r[j, 2] if three else 0.0
        if j == i:
            s, finite = r_alpha, 0.0
        else:
            finite = 0.0
            finite += dx * dx
            finite += dy * dy
            if three:
                finite += dz * dz
            s = _sigma_norm(finite, eps)
        weight = _bump(s / r_alpha, h)
        phi = weight * (0.5 * ((a + b) * _sigma_1(s - d_alpha + shift) + (a - b)))
        scale = math.sqrt(1.0 + eps * finite)
        gx += phi * (-dx / scale)
        gy += phi * (-dy / scale)
        cx += weight * (v[j, 0] - v[i, 0])
        cy += weight * (v[j, 1] - v[i, 1])
        if three:
            gz += phi * (-dz / scale)
            cz += weight * (v[j, 2] - v[i, 2])
    return c1 * gx + c2 * cx, c1 * gy + c2 * cy, c1 * gz + c2 * cz


@kernel
def beta(i, c1, c2, data, tune, obstacle_distance, obstacle_direction, obstacle_radius,
         velocities):
    """:class:`OlfatiSaberBeta`: repulsion from and damping towards each obstacle's β-agent.

    ``data`` is ``(epsilon, bump)``, ``tune`` ``(distance,)``.
    """
    eps, h = data[0], data[1]
    distance = tune[0]
    d_beta = _sigma_norm(distance * distance, eps)
    v = velocities
    three = v.shape[1] == 3
    vx, vy = v[i, 0], v[i, 1]
    vz = v[i, 2] if three else 0.0
    px = py = pz = 0.0
    qx = qy = qz = 0.0
    for k in range(obstacle_distance.shape[0]):
        core = obstacle_distance[k, i]
        ox, oy = obstacle_direction[k, i, 0], obstacle_direction[k, i, 1]
        oz = obstacle_direction[k, i, 2] if three else 0.0
        gap = core - obstacle_radius[k]
        s = _sigma_norm(gap * gap, eps)
        weight = _bump(s / d_beta, h)
        phi = weight * (_sigma_1(s - d_beta) - 1.0)
        scale = math.sqrt(1.0 + eps * gap * gap)
        mu = obstacle_radius[k] / core
        along = 0.0
        along += ox * vx
        along += oy * vy
        if three:
            along += oz * vz
        px += phi * (-gap * ox / scale)
        py += phi * (-gap * oy / scale)
        qx += weight * (mu * (vx - along * ox) - vx)
        qy += weight * (mu * (vy - along * oy) - vy)
        if three:
            pz += phi * (-gap * oz / scale)
            qz += weight * (mu * (vz - along * oz) - vz)
    return c1 * px + c2 * qx, c1 * py + c2 * qy, c1 * pz + c2 * qz


@kernel
def gamma(i, c1, c2, data, tune, positions, leader_position, velocities, leader_velocity):
    """:class:`OlfatiSaberGamma`: ``-c1 sigma_1(q_i - q_r) - c2 (p_i - p_r)``."""
    r, rl, v, vl = positions, leader_position, velocities, leader_velocity
    three = r.shape[1] == 3
    ox = r[i, 0] - rl[0]
    oy = r[i, 1] - rl[1]
    oz = r[i, 2] - rl[2] if three else 0.0
    s = 0.0
    s += ox * ox
    s += oy * oy
    if three:
        s += oz * oz
    scale = math.sqrt(1.0 + s)
    mz = v[i, 2] - vl[2] if three else 0.0
    return (-c1 * (ox / scale) - c2 * (v[i, 0] - vl[0]), -c1 * (oy / scale) - c2 * (v[i, 1] - vl[1]),
            -c1 * (oz / scale) - c2 * mz)
