"""The plug-in API's version and what changed between versions, for plug-in authors.

A plug-in class may declare ``api_version`` (an int): the version of these contracts it was
written against. The registry (:func:`formation.registry.Entry.load`) refuses, with one line
at ``formation validate`` and ``formation plugins`` time rather than a ``TypeError``
mid-simulation, a plug-in that

- declares a version newer than :data:`API_VERSION` (upgrade formation), or
- overrides a contract method with a signature the engine cannot call (too few positional
  parameters: written against an older contract); the message names the contract's
  signature and what changed since the version the plug-in declares (:data:`CHANGES`).

A class that declares nothing is checked by its signatures alone.
"""

from __future__ import annotations

API_VERSION = 3
"""The version of the plug-in contracts this formation implements."""

CHANGES: dict[int, tuple[tuple[str, str], ...]] = {
    2: (("Obstacle.measure", "measure(positions, t, params): the time and the obstacle's "
                             "tunables per candidate were added (moving and tunable obstacles)"),
        ("Dynamics.step", "step(positions, velocities, acceleration, dt, params): the "
                          "dynamics' tunables per candidate were added"),
        ("StatefulDynamics", "new: dynamics with internal state per agent "
                             "(step(..., params, internal) -> (r, v, internal))")),
    3: (("TermKernels.accelerate", "a term with several gains has kernels: accelerate(i, "
                                   "gain_1, ..., gain_G, data, tune, *reads), one argument per "
                                   "gain in declaration order (one gain: unchanged)"),),
}
"""``{version: ((contract method, what changed), ...)}``: what each version changed."""


def changes_since(version: int, method: str | None = None) -> list[str]:
    """What changed after ``version`` (for ``method``, ``"Obstacle.measure"``, if given)."""
    return [f"API {v}: {what}" for v in sorted(CHANGES) if v > version
            for name, what in CHANGES[v] if method is None or name == method]
