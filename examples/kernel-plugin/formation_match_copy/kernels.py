"""The compiled kernel of :class:`formation_match_copy.term.MatchCopy`.

A term's ``accelerate`` kernel returns agent ``i``'s contribution
``(ax, ay, az)`` (``az`` unused in 2-D). It is inlined into the generated
step loop, so it must not allocate (no arrays, no lists: scalars only), and
it follows the numpy method's arithmetic operation by operation:
``-column(gain) * (v - v_vl)`` is ``(-gain) * (v[i, d] - vl[d])`` per
element, so the results are bit-identical.
"""

from __future__ import annotations

from formation.kernels import kernel


@kernel
def velocity_match(i, gain, data, tune, velocities, leader_velocity):
    """``-gain * (v_i - v_vl)`` for agent ``i``; ``data`` and ``tune`` are empty."""
    v, vl = velocities, leader_velocity
    ax = -gain * (v[i, 0] - vl[0])
    ay = -gain * (v[i, 1] - vl[1])
    az = -gain * (v[i, 2] - vl[2]) if v.shape[1] == 3 else 0.0
    return ax, ay, az
