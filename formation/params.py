"""Parameter declarations: the one place a parameter's meaning is written down.

A component class lists its parameters as :class:`Param` objects. From that one
declaration the toolkit derives YAML validation, defaults, the design vector's
admissible bounds, the optimiser's bounds and the labels of reports and plots.

Three roles:

``static``
    Set once from the scenario, stored verbatim as an attribute of the instance
    (``self.ring_radius``), never varies between candidates.
``tunable``
    Numeric, may differ per candidate (a design variable can set it). The engine
    passes it to the batched method as a ``(batch,)`` float64 array in the
    ``params`` mapping; the instance attribute holds the scenario's value.
``gain``
    A tunable weight of a controller term whose value depends on the active gain
    mode. Gains are not written in the term's own YAML block but in the
    scenario's ``controller.gains`` table, one value per mode.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Sequence

from formation.errors import PluginError

_ROLES = ("static", "tunable", "gain")
_TYPES = ("float", "int", "bool", "str", "vector", "vectors")


@dataclass(frozen=True)
class Param:
    """Declaration of one parameter of a component.

    Parameters
    ----------
    name : str
        Field name in YAML and keyword argument of the constructor.
    unit : str
        Physical unit (``"m"``, ``"m/s^2"``, ``"1/s"``, ``"-"`` for none).
    doc : str
        One line saying what the parameter does.
    default : Any
        Value when the scenario omits the field; ``REQUIRED`` if it must be given.
    lower, upper : float
        Admissible closed interval for numbers (``-inf``/``inf`` for none).
    kind : str
        ``"float"``, ``"int"``, ``"bool"``, ``"str"``, ``"vector"`` (list of
        floats of the scenario's dimension) or ``"vectors"`` (list of vectors).
    role : str
        ``"static"``, ``"tunable"`` or ``"gain"`` (see module docstring).
    choices : tuple of str
        Allowed values for ``kind="str"``.
    optional : bool
        ``None`` is an allowed value (the feature is off).
    """

    name: str
    unit: str
    doc: str
    default: Any = None
    lower: float = -math.inf
    upper: float = math.inf
    kind: str = "float"
    role: str = "static"
    choices: tuple[str, ...] = ()
    optional: bool = False
    lower_open: bool = field(default=False)

    def __post_init__(self):
        if self.role not in _ROLES:
            raise ValueError(f"Param {self.name}: role must be one of {_ROLES}")
        if self.kind not in _TYPES:
            raise ValueError(f"Param {self.name}: kind must be one of {_TYPES}")
        if self.role != "static" and self.kind != "float":
            raise ValueError(f"Param {self.name}: tunable parameters must be floats")

    @property
    def required(self) -> bool:
        return self.default is REQUIRED

    @property
    def numeric(self) -> bool:
        return self.role != "static" or self.kind in ("float", "int")

    def label(self) -> str:
        """Report label, ``name [unit]``."""
        return f"{self.name} [{self.unit}]" if self.unit and self.unit != "-" else self.name

    def expected(self) -> str:
        """Words for what a valid value looks like, for error messages."""
        if self.kind == "str":
            return "one of " + ", ".join(self.choices) if self.choices else "a string"
        if self.kind == "bool":
            return "true or false"
        if self.kind in ("vector", "vectors"):
            return "a list of numbers" if self.kind == "vector" else "a list of lists of numbers"
        what = "an integer" if self.kind == "int" else "a number"
        return f"{what} {self.interval()}".rstrip() + (" or null" if self.optional else "")

    def interval(self) -> str:
        lo, hi = self.lower, self.upper
        left = "(" if self.lower_open else "["
        if lo == -math.inf and hi == math.inf:
            return ""
        if hi == math.inf:
            return f"> {lo:g}" if self.lower_open else f">= {lo:g}"
        if lo == -math.inf:
            return f"<= {hi:g}"
        return f"in {left}{lo:g}, {hi:g}]"

    def check(self, value: Any) -> Any:
        """Return ``value`` converted to the declared kind, or raise ``ValueError``.

        The message of the ``ValueError`` says what was expected; callers add
        the location.
        """
        if value is None:
            if self.optional:
                return None
            raise ValueError(f"expected {self.expected()}, got null")
        if self.kind == "str":
            if not isinstance(value, str) or (self.choices and value not in self.choices):
                raise ValueError(f"expected {self.expected()}, got {value!r}")
            return value
        if self.kind == "bool":
            if not isinstance(value, bool):
                raise ValueError(f"expected true or false, got {value!r}")
            return value
        if self.kind == "vector":
            return _vector(value, self.expected())
        if self.kind == "vectors":
            if not isinstance(value, (list, tuple)) or not value:
                raise ValueError(f"expected {self.expected()}, got {value!r}")
            return [_vector(item, self.expected()) for item in value]
        return self._number(value)

    def _number(self, value: Any) -> float | int:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f"expected {self.expected()}, got {value!r}")
        if self.kind == "int":
            if isinstance(value, float) and not value.is_integer():
                raise ValueError(f"expected {self.expected()}, got {value!r}")
            value = int(value)
        else:
            try:
                value = float(value)
            except OverflowError:  # an integer beyond the float range
                raise ValueError(f"expected {self.expected()}, got an integer of {len(str(value))} "
                                 f"digits") from None
        if not math.isfinite(value):
            raise ValueError(f"expected {self.expected()} (finite), got {value!r}")
        too_low = value <= self.lower if self.lower_open else value < self.lower
        if too_low or value > self.upper:
            raise ValueError(f"expected {self.expected()}, got {value!r}")
        return value


class _Required:
    def __repr__(self) -> str:
        return "REQUIRED"


REQUIRED: Any = _Required()


def _vector(value: Any, expected: str) -> list[float]:
    if not isinstance(value, (list, tuple)) or not value:
        raise ValueError(f"expected {expected}, got {value!r}")
    out = []
    for item in value:
        if isinstance(item, bool) or not isinstance(item, (int, float)) or not math.isfinite(item):
            raise ValueError(f"expected {expected}, got {value!r}")
        out.append(float(item))
    return out


def bind_params(owner: str, declared: Sequence[Param], given: dict[str, Any]) -> dict[str, Any]:
    """Check keyword arguments against declarations and fill defaults.

    Parameters
    ----------
    owner : str
        Name of the component, for messages.
    declared : sequence of Param
        The class's declarations (gains excluded: they come from the gain table).
    given : dict
        Keyword arguments as the user wrote them.

    Returns
    -------
    dict
        Every declared parameter with its checked value.

    Raises
    ------
    PluginError
        Unknown name, missing required parameter or invalid value; the message
        starts with the parameter's name.
    """
    by_name = {p.name: p for p in declared}
    for name in given:
        if name not in by_name:
            from formation.suggest import suggest

            raise PluginError(f"{name}: unknown parameter of {owner}{suggest(name, by_name)}")
    values = {}
    for p in declared:
        if p.name in given:
            try:
                values[p.name] = p.check(given[p.name])
            except ValueError as exc:
                raise PluginError(f"{p.name}: {exc}") from None
        elif p.required:
            raise PluginError(f"{p.name}: required parameter of {owner} is missing ({p.expected()})")
        else:
            values[p.name] = p.default
    return values
