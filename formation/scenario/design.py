"""The design vector: the tunable numbers an optimiser moves, declared in a scenario.

Each design variable names what it sets (a gain in one mode, or a tunable
parameter of a term, the schedule, the filter, the settling metric, the
dynamics or an obstacle), a scale between its raw value and the
effective one (``effective = scale * raw``; the paper's avoidance gains are
``[x1, x2/10, x3/100, x4/10, x5]``), its bounds and its initial value, all in
raw units. The bounds, the labels of reports and the validation of a
design's values all come from these declarations and from the target
parameter's own :class:`~formation.params.Param`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from formation.errors import DesignError, DesignTypeError
from formation.params import Param


@dataclass(frozen=True)
class Target:
    """What a design variable sets.

    Attributes
    ----------
    component : str
        ``"gains"``, or the :class:`~formation.engine.numpy_engine.CandidateParams` key of the
        component: ``"schedule"``, ``"terms.<id>"``, ``"filter"``,
        ``"metrics.<name>"``, ``"dynamics"`` or ``"obstacles[<i>]"``.
    name : str
        Parameter (or gain) name.
    term : str
        For gains: the term id.
    mode : int
        For gains: the mode index; -1 otherwise.
    param : Param
        The target's declaration (its unit and admissible interval).
    """

    component: str
    name: str
    param: Param
    term: str = ""
    mode: int = -1


@dataclass(frozen=True)
class DesignVariable:
    """One entry of the design vector (raw units).

    Attributes
    ----------
    name : str
        Short name (``x1``).
    sets : str
        Dotted path of the target as written in the scenario.
    scale : float
        ``effective = scale * raw``.
    lower, upper, initial : float
        Bounds and starting point, raw.
    target : Target
    fd_step : float or None
        Relative forward-difference step for gradient methods.
    """

    name: str
    sets: str
    scale: float
    lower: float
    upper: float
    initial: float
    target: Target
    fd_step: float | None = None

    @property
    def unit(self) -> str:
        return self.target.param.unit

    def label(self) -> str:
        scale = "" if self.scale == 1.0 else f" x {self.scale:g}"
        return f"{self.name} ({self.sets}{scale})"


class DesignMap:
    """Maps design vectors ``(B, n)`` to per-candidate effective values.

    Parameters
    ----------
    variables : list of DesignVariable
    """

    def __init__(self, variables: list[DesignVariable]):
        self.variables = tuple(variables)  # read-only: a scenario's design does not change

    def __len__(self) -> int:
        return len(self.variables)

    @property
    def names(self) -> list[str]:
        return [v.name for v in self.variables]

    @property
    def lower(self) -> np.ndarray:
        return np.array([v.lower for v in self.variables], dtype=np.float64)

    @property
    def upper(self) -> np.ndarray:
        return np.array([v.upper for v in self.variables], dtype=np.float64)

    @property
    def initial(self) -> np.ndarray:
        return np.array([v.initial for v in self.variables], dtype=np.float64)

    @property
    def fd_steps(self) -> np.ndarray:
        """Relative finite-difference steps, ``nan`` where the scenario gives none."""
        return np.array([np.nan if v.fd_step is None else v.fd_step for v in self.variables])

    @property
    def scales(self) -> np.ndarray:
        return np.array([v.scale for v in self.variables], dtype=np.float64)

    def as_batch(self, design) -> np.ndarray:
        """Check a design given as ``(n,)`` or ``(B, n)`` and return it as ``(B, n)``.

        ``None`` means the initial point. Values outside the declared bounds
        are allowed (a user may explore beyond the optimiser's box) but an
        effective value outside the target parameter's admissible interval (a
        negative gain) is an error.

        Raises
        ------
        DesignError
        """
        if design is None:
            return self.initial[None, :]
        try:
            given = np.asarray(design)
        except ValueError:    # ragged lists
            raise DesignError(f"design: expected {len(self)} numbers per vector "
                              f"({', '.join(self.names)})") from None
        if given.dtype.kind not in "iuf":  # strings, complex, objects, booleans are not designs
            raise DesignTypeError(f"design: expected real numbers (an integer or float array), "
                                  f"got an array of dtype {given.dtype}")
        array = np.array(given, dtype=np.float64)
        if array.ndim == 1:
            array = array[None, :]
        if array.ndim != 2 or array.shape[1] != len(self) or len(array) == 0:
            raise DesignError(f"design: expected {len(self)} values per vector "
                              f"({', '.join(self.names)}), got shape {np.shape(design)}")
        if not np.all(np.isfinite(array)):
            raise DesignError("design: expected finite numbers")
        for j, var in enumerate(self.variables):
            effective = array[:, j] * var.scale
            param = var.target.param
            low_bad = effective <= param.lower if param.lower_open else effective < param.lower
            bad = low_bad | (effective > param.upper)
            if bad.any():
                raise DesignError(f"design: {var.name} sets {var.sets}, which must be "
                                  f"{param.interval()} (effective value), got raw "
                                  f"{array[np.argmax(bad), j]:g}")
        return array

    def effective(self, design: np.ndarray) -> list[tuple[Target, np.ndarray]]:
        """Targets and their effective per-candidate values ``(B,)``."""
        return [(v.target, design[:, j] * v.scale) for j, v in enumerate(self.variables)]

