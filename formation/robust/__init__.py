"""Robust design: candidates judged over a distribution of conditions.

Modules
-------
``draws``       a scenario's draws, built once, simulated as candidates x draws
``evaluation``  one design over every draw: ``evaluate``, ``RobustResult``, ``Validation``
``objective``   the robust objective of a problem: a statistic over draws per candidate

The statistics and the spec (``Statistic``, ``RobustSpec``) are part of a scenario's
objective and live in :mod:`formation.scenario.robust_spec`.
"""
