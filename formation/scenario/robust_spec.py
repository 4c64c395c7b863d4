"""What a robust optimisation minimises: a statistic over draws, and the spec that carries it.

:class:`Statistic` (worst, mean, quantile, CVaR) and :class:`RobustSpec` (the statistic,
the draws, their seed, a failure-rate cap, a tie-break) are parsed where a scenario's
``objective`` section or a caller names them; :mod:`formation.robust.objective` applies them
to a problem's batch, :mod:`formation.robust.evaluation` to one design's draws.

Statistics are taken in each metric's own sense: for a metric to minimise
(``settling_time``) the worst draw is the largest value and the 95th
percentile the upper one; for a metric to maximise (``min_obstacle_distance``)
the worst is the smallest. Failed draws (a check fired, never settled) have
no value; they count in the failure rate.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np

from formation.errors import RobustError

STATISTICS = ("worst", "mean", "quantile", "cvar")
NEVER_SETTLED = "never settled"
CONFIDENCE = 0.95


@dataclass(frozen=True)
class Statistic:
    """A summary of a metric over draws: ``worst``, ``mean``, ``quantile:Q`` or ``cvar:A``.

    ``quantile:0.95`` is the value 95 % of the draws are no worse than;
    ``cvar:0.1`` the mean of the worst 10 % of the draws.
    """

    kind: str = "worst"
    level: float | None = None

    @property
    def label(self) -> str:
        return self.kind if self.level is None else f"{self.kind}:{self.level:g}"

    def reduce(self, values: np.ndarray, sense: str = "min") -> np.ndarray:
        """Per row of ``values`` (C, K), ``nan`` entries left out; ``nan`` for an empty row."""
        values = np.atleast_2d(np.asarray(values, dtype=np.float64))
        bad_high = values if sense != "max" else -values
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            if self.kind == "worst":
                out = np.nanmax(bad_high, axis=1) if bad_high.shape[1] else np.full(len(values), np.nan)
            elif self.kind == "mean":
                out = np.nanmean(bad_high, axis=1)
            elif self.kind == "quantile":
                out = np.nanquantile(bad_high, self.level, axis=1) if bad_high.shape[1] else \
                    np.full(len(values), np.nan)
            else:
                out = np.array([_tail_mean(row, self.level) for row in bad_high])
        return out if sense != "max" else -out


def _tail_mean(row: np.ndarray, level: float) -> float:
    row = np.sort(row[~np.isnan(row)])
    if len(row) == 0:
        return np.nan
    count = max(1, int(np.ceil(level * len(row) - 1e-9)))
    return float(np.mean(row[-count:]))


def parse_statistic(text: str, where: str = "--robust") -> Statistic:
    """``worst``, ``mean``, ``quantile:0.95`` or ``cvar:0.1`` as a :class:`Statistic`."""
    kind, colon, level = str(text).strip().partition(":")
    expected = "expected worst, mean, quantile:Q (0 < Q <= 1) or cvar:A (0 < A <= 1)"
    if kind not in STATISTICS:
        raise RobustError(f"{where}: {expected}, got {text!r}")
    if kind in ("worst", "mean"):
        if colon:
            raise RobustError(f"{where}: {kind} takes no level; {expected}, got {text!r}")
        return Statistic(kind)
    try:
        value = float(level)
    except ValueError:
        value = np.nan
    if not 0.0 < value <= 1.0:
        raise RobustError(f"{where}: {expected}, got {text!r}")
    return Statistic(kind, value)


def parse_tie_break(text, statistic: Statistic, where: str = "--tie-break") -> Statistic | None:
    """A tie-break statistic (``none``: ``None``) other than ``statistic`` itself."""
    if text is None or str(text).strip() == "none":
        return None
    tie = parse_statistic(text, where)
    if tie == statistic:
        raise RobustError(f"{where}: expected a statistic other than the objective's "
                          f"({statistic.label}) or none, got {text!r}")
    return tie


@dataclass(frozen=True)
class RobustSpec:
    """What a robust study minimises.

    Attributes
    ----------
    statistic : Statistic
        Of the objective metric over the draws.
    draws, seed : int or None
        Number of draws and their seed (``None``: the uncertainty section's).
    max_failure_rate : float
        Largest admissible share of failed draws (0: none may fail).
    race : bool
        For ``worst``: stop simulating a candidate's remaining draws once it
        has failed too often or its worst so far reaches the incumbent's.
    extra_draws : tuple of dict
        Draws (``{path: value}`` each) simulated after the ``draws`` sampled
        ones: the failed validation draws a validated study
        (:class:`Validation`) adds to the training set.
    tie_break : Statistic or None
        A second statistic that orders designs whose ``statistic`` is equal
        (settling times are whole steps, so many worst cases are): the
        objective moves by less than :data:`TIE_WEIGHT` towards designs whose
        ``tie_break`` is better (:func:`tie_broken`).
    """

    statistic: Statistic = field(default_factory=Statistic)
    draws: int | None = None
    seed: int | None = None
    max_failure_rate: float = 0.0
    race: bool = True
    extra_draws: tuple = ()
    tie_break: Statistic | None = None

    def as_dict(self) -> dict:
        out = {"statistic": self.statistic.label, "draws": self.draws, "seed": self.seed,
               "max_failure_rate": self.max_failure_rate, "race": self.race}
        if self.extra_draws:  # absent otherwise: earlier run directories stay resumable
            out["extra_draws"] = [dict(d) for d in self.extra_draws]
        if self.tie_break is not None:  # likewise
            out["tie_break"] = self.tie_break.label
        return out


#: Largest move of a robust objective by its tie-break statistic (in the metric's unit, an
#: absolute weight: far below one step of a settling time). A worst case only moves down, so
#: no difference of worst cases above it is reversed; other statistics move either way, so
#: differences above twice it are not
TIE_WEIGHT = 1e-6


def tie_broken(primary: np.ndarray, secondary: np.ndarray) -> np.ndarray:
    """``primary`` moved by less than :data:`TIE_WEIGHT` in the direction of ``secondary``.

    Both (C,) are to be minimised. The move is ``TIE_WEIGHT * d / (1 + |d|)``
    with ``d = secondary - primary``: strictly increasing in ``secondary``
    and bounded, so racing can still rule a candidate out on its primary
    statistic alone (``primary - TIE_WEIGHT >= incumbent``). Rows where
    either is ``nan`` keep ``primary``.
    """
    gap = secondary - primary
    move = TIE_WEIGHT * gap / (1.0 + np.abs(gap))
    return np.where(np.isnan(move), primary, primary + move)

