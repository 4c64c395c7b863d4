"""Linearised stability analysis of a scenario's formation controller (python-control).

- :mod:`~formation.analysis.operating`: where the leader is frozen, and
  :class:`AnalysisError`;
- :mod:`~formation.analysis.closedloop`: the closed loop in the leader's frame,
  evaluated with the scenario's own term objects (any plug-in works);
- :mod:`~formation.analysis.plant`: the scenario's own dynamics in that frame,
  continuous (``Dynamics.derivative``) and sampled (``Dynamics.step``), with a
  stateful dynamics' internal state;
- :mod:`~formation.analysis.internal`: that internal state in the linearised
  loop (the states nothing reads, the symmetry directions);
- :mod:`~formation.analysis.equilibrium`: the formation at rest, its
  uniqueness, the closed-form ring radius from the terms' ``ring_acceleration``;
- :mod:`~formation.analysis.linearise`: the Jacobian (analytic where a term
  provides one), ``ss`` and ``nlsys`` systems, poles, symmetry modes, margins;
- :mod:`~formation.analysis.settling`: the linear prediction of the return to
  formation after the obstacle, against the simulation;
- :mod:`~formation.analysis.report`: :func:`analyse`, root locus, plots;
- :mod:`~formation.analysis.prefilter`: :class:`StabilityPrefilter` for optimisers.

python-control and scipy are imported only inside the functions that use them.
"""

from __future__ import annotations

from formation.analysis.closedloop import ClosedLoop
from formation.analysis.operating import AnalysisError, OperatingPoint, operating_point
from formation.analysis.equilibrium import EquilibriumResult, equilibrium, ring_balance_radius, ring_radius

__all__ = ["AnalysisError", "ClosedLoop", "OperatingPoint", "operating_point", "EquilibriumResult",
           "equilibrium", "ring_radius", "ring_balance_radius", "analyse", "root_locus",
           "StabilityPrefilter", "linearise"]


def __getattr__(name):
    if name in ("analyse", "root_locus", "Analysis", "plot_pole_map", "plot_root_locus",
                "plot_settling"):
        from formation.analysis import report

        return getattr(report, name)
    if name == "StabilityPrefilter":
        from formation.analysis.prefilter import StabilityPrefilter

        return StabilityPrefilter
    if name in ("linearise", "Linearisation", "nonlinear_system", "loop_margins"):
        from formation.analysis import linearise as module

        return getattr(module, name)
    raise AttributeError(f"module 'formation.analysis' has no attribute {name!r}")
