"""Wind for the flown vehicles: RotorPy's own wind models, chosen by a short spelling.

``none``
    Still air (``rotorpy.wind.default_winds.NoWind``).
``constant:VX,VY,VZ``
    A steady wind in m/s, world frame (``ConstantWind``).
``dryden:MX,MY,MZ,SX,SY,SZ``
    Dryden turbulence (``rotorpy.wind.dryden_winds.DrydenGust``): mean wind
    ``M`` and turbulence intensity ``S`` per axis, m/s. RotorPy 3.0's Dryden
    module imports torch at its top, so this one needs torch installed.

Each vehicle gets its own wind object (a gust model has state). Wind acts on a
vehicle only through aerodynamics: with ``aero`` off RotorPy ignores it.
"""

from __future__ import annotations

from dataclasses import dataclass

WIND_FORMS = "none, constant:VX,VY,VZ or dryden:MX,MY,MZ,SX,SY,SZ (m/s)"
"""The accepted spellings, for error messages."""

TORCH_HINT = ("--wind dryden needs torch (RotorPy 3.0's rotorpy.wind.dryden_utils imports it): "
              "pip install torch")


@dataclass(frozen=True)
class WindSpec:
    """A parsed ``--wind`` value.

    Attributes
    ----------
    kind : {"none", "constant", "dryden"}
    values : tuple of float
        ``()``, ``(VX, VY, VZ)`` or ``(MX, MY, MZ, SX, SY, SZ)``, m/s.
    """

    kind: str
    values: tuple[float, ...] = ()

    def __str__(self) -> str:
        if self.kind == "none":
            return "none"
        return f"{self.kind}:" + ",".join(f"{v:g}" for v in self.values)

    def make(self, inner_dt: float, altitude: float):
        """A new RotorPy wind object with ``update(t, position) -> (3,)`` for one vehicle.

        Parameters
        ----------
        inner_dt : float
            The vehicle's integration step, s (Dryden's discretisation step).
        altitude : float
            The flight altitude, m (Dryden's turbulence scale lengths).
        """
        from rotorpy.wind.default_winds import ConstantWind, NoWind

        if self.kind == "none":
            return NoWind()
        if self.kind == "constant":
            return ConstantWind(*self.values)
        return _dryden(self.values, inner_dt, altitude)


def _dryden(values, inner_dt: float, altitude: float):
    import numpy as np

    try:
        from rotorpy.wind.dryden_winds import DrydenGust
    except ImportError as exc:   # torch missing (the only import the module lacks without it)
        from formation.flight.errors import FlightError

        raise FlightError(TORCH_HINT) from exc
    return DrydenGust(dt=inner_dt, avg_wind=np.array(values[:3]), sig_wind=np.array(values[3:]),
                      altitude=altitude)


def parse_wind(text: str) -> WindSpec:
    """``text`` as a :class:`WindSpec`.

    Raises
    ------
    ValueError
        With a message saying what is expected.
    """
    text = text.strip()
    if text == "none":
        return WindSpec("none")
    kind, colon, rest = text.partition(":")
    counts = {"constant": 3, "dryden": 6}
    if kind not in counts or not colon:
        raise ValueError(f"expected {WIND_FORMS}, got {text!r}")
    try:
        values = tuple(float(item) for item in rest.split(","))
    except ValueError:
        raise ValueError(f"expected {kind}: followed by {counts[kind]} comma-separated numbers, "
                         f"got {text!r}") from None
    if len(values) != counts[kind]:
        raise ValueError(f"expected {kind}: followed by {counts[kind]} numbers, got "
                         f"{len(values)} in {text!r}")
    if not all(abs(v) < float("inf") for v in values):
        raise ValueError(f"expected finite wind speeds, got {text!r}")
    if kind == "dryden" and any(v < 0 for v in values[3:]):
        raise ValueError(f"expected non-negative turbulence intensities SX,SY,SZ, got {text!r}")
    return WindSpec(kind, values)
