"""Fly a design on an independent multirotor simulator (RotorPy), beside the point mass.

An optional extra: ``pip install "formation-toolkit[flight]"`` installs RotorPy;
without it :func:`fly` raises :class:`FlightError` naming the extra. Importing this
package imports neither RotorPy nor anything heavy.

Modules
-------
``flying``  :func:`fly`: the engine's controller (``engine.stepper``) against the fleet; the result
``draws``   :func:`fly_draws`: one design flown on every draw of the uncertainty section
``fleet``   one RotorPy ``Multirotor`` + ``SE3Control`` per agent, tracking the held command
``wind``    ``--wind`` spellings and RotorPy's wind models
``errors``  :class:`FlightError`, the missing-extra line
"""

from __future__ import annotations

from formation.flight.errors import FLIGHT_HINT, FlightError

__all__ = ["FLIGHT_HINT", "FlightError", "FlightResult", "FlightDraws", "FlightSettings", "WindSpec", "fly",
           "fly_draws", "parse_wind"]


def __getattr__(name: str):
    import importlib

    homes = {"fly": "flying", "FlightResult": "flying", "FlightSettings": "fleet",
             "WindSpec": "wind", "parse_wind": "wind", "fly_draws": "draws", "FlightDraws": "draws"}
    if name not in homes:
        raise AttributeError(f"module 'formation.flight' has no attribute {name!r}")
    return getattr(importlib.import_module(f"formation.flight.{homes[name]}"), name)
