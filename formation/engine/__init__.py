"""The engine: a built closed loop and its candidates' parameters in, outcomes out.

Modules
-------
``data``          what a run takes and gives: ``Model``, ``CandidateParams``, ``Outcome``, ``Trace``
``numpy_engine``  the batched numpy step loop (``run``), the reference every backend matches
``stepper``       the numpy engine's controller stepped by an outside plant (``ControllerStepper``)
``backends``      which of numpy and compiled runs a model (``choose``)
``fast``          the compiled backend: a numba loop generated per composition

The engine sees numpy arrays and the contracts of :mod:`formation.interfaces` only:
no YAML, no optimiser, no penalty.
"""
