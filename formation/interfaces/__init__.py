"""The abstract contracts every component implements, built-in or third-party.

This layer knows numpy arrays and nothing else: no YAML, no click, no pymoo.
Shapes use ``B`` for the batch (candidate design vectors simulated together),
``A`` for agents, ``D`` for the spatial dimension and ``O`` for obstacles. All
arrays are float64. A component never mutates the arrays it is given; the only
arrays it may write to are its own per-candidate ``state`` dictionary, which the
engine allocates through :meth:`init_state` and compacts when candidates finish.

Every component class sets

``name``
    The plug-in's registered name (its ``kind:`` in YAML). Set by the registry
    from the entry-point name; a class may set it too.
``params``
    A tuple of :class:`~formation.params.Param` declarations. The constructor
    accepts exactly these as keyword arguments and stores them verbatim as
    attributes. Tunable ones (and gains) also reach the batched method as
    ``(B,)`` arrays in a ``params`` mapping, because a design vector may set
    them per candidate.

and implements the one batched abstract method of its interface. A class may
also set ``kernels`` and implement ``kernel_pack``: compiled kernels of the
same arithmetic, for the compiled backend (:mod:`formation.kernels`).

The contracts live in submodules (:mod:`.component`, :mod:`.context`,
:mod:`.motion`, :mod:`.control`, :mod:`.observing`); import them from here.
"""

from __future__ import annotations

from formation.interfaces.component import Component, Params
from formation.interfaces.context import StepContext, column
from formation.interfaces.control import ControllerTerm, GainSchedule, Limits, SafetyFilter, StatefulTerm
from formation.interfaces.motion import Dynamics, Leader, Obstacle, StatefulDynamics
from formation.interfaces.observing import FailureCheck, Metric, SettlingMetric
from formation.interfaces.versions import API_VERSION  # noqa: F401  (a number, not a contract)

__all__ = ["Component", "Params", "StepContext", "column", "Dynamics", "StatefulDynamics", "Leader", "Obstacle",
           "ControllerTerm", "StatefulTerm", "GainSchedule", "Limits", "SafetyFilter",
           "FailureCheck", "Metric", "SettlingMetric"]

