"""What flying a design can refuse: RotorPy missing, an unusable vehicle setting."""

from __future__ import annotations

from formation.errors import FlightError

FLIGHT_HINT = 'formation fly needs the flight extra: pip install "formation-toolkit[flight]"'
"""The one line printed when RotorPy is not installed."""


def require_rotorpy() -> None:
    """Import RotorPy's vehicle, controller and wind modules, or raise :class:`FlightError`.

    Raises
    ------
    FlightError
        :data:`FLIGHT_HINT`, when ``rotorpy`` cannot be imported.
    """
    try:
        import rotorpy.controllers.quadrotor_control  # noqa: F401
        import rotorpy.vehicles.multirotor  # noqa: F401
        import rotorpy.wind.default_winds  # noqa: F401
    except ImportError as exc:
        raise FlightError(FLIGHT_HINT) from exc
