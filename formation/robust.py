"""Robust figures: a design over a distribution of conditions.

:func:`evaluate` simulates one design on every draw of the scenario's
``uncertainty`` section and summarises the settling time (mean, median, 95th
percentile, worst, CVaR) and the failure rate with its confidence interval.
:class:`Statistic` and :class:`RobustSpec` say what a robust optimisation
minimises (see :mod:`formation.robust_problem`).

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

from .errors import FormationError

STATISTICS = ("worst", "mean", "quantile", "cvar")
NEVER_SETTLED = "never settled"
CONFIDENCE = 0.95


class RobustError(FormationError, ValueError):
    """A robust option or section is invalid, or the scenario has no uncertainty."""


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


@dataclass(frozen=True)
class Validation:
    """Out-of-sample validation of a robust optimisation (``--validate``).

    A validation pool of ``draws`` draws comes from the uncertainty section
    with the study's draw seed, in a stream of its own
    (:data:`~formation.uncertainty.VALIDATION_STREAM`): neither the training
    draws nor any seed's test draws are among them. Each round runs the
    optimiser from the previous round's best design on the training draws
    plus the failed validation draws collected so far, then simulates its
    best design on the whole pool and adds up to ``add`` of the draws it
    failed (the furthest past their limit first). It stops after ``rounds``
    rounds, or when a round would repeat the last one. The design returned
    is, of the rounds feasible on their training draws with no failed
    validation draw, the one with the best worst case over the pool (the same
    pool for every round); if there is none, the one that failed least.

    Attributes
    ----------
    draws : int
        Size of the validation pool.
    rounds : int
        Largest number of optimiser runs.
    add : int
        Failed validation draws added to the training draws per round.
    """

    draws: int
    rounds: int = 4
    add: int = 8

    def __post_init__(self):
        for name, value, low in (("--validate", self.draws, 1), ("--validate-rounds", self.rounds, 1),
                                 ("--validate-add", self.add, 1)):
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low \
                    or value > 1_000_000:
                raise RobustError(f"{name}: expected an integer from {low} to 1000000, got {value!r}")

    def as_dict(self) -> dict:
        return {"draws": int(self.draws), "rounds": int(self.rounds), "add": int(self.add)}


def failure_interval(failures: int, count: int, confidence: float = CONFIDENCE) -> tuple[float, float]:
    """Clopper-Pearson (exact) confidence interval of a failure rate ``failures / count``."""
    from scipy.stats import beta

    alpha = 1.0 - confidence
    low = 0.0 if failures == 0 else float(beta.ppf(alpha / 2, failures, count - failures + 1))
    high = 1.0 if failures == count else float(beta.ppf(1 - alpha / 2, failures + 1, count - failures))
    return low, high


@dataclass
class RobustResult:
    """One design over K draws, every array shape (K,).

    Attributes
    ----------
    design : ndarray, shape (n,)
    values : list of dict
        Each draw's sampled values by ``--set`` path.
    metrics : dict of str to ndarray
        Every metric of every draw (the settling time ``nan`` where the draw failed).
    feasible : ndarray of bool
        No check fired.
    settled : ndarray of bool
    failure : list of (str or None)
        Why the draw failed: a check's reason, ``"never settled"``, or ``None``.
    seed : int or None
        The draw seed (``None`` for explicit samples).
    units : dict of str to str
    """

    design: np.ndarray
    values: list
    metrics: dict
    feasible: np.ndarray
    settled: np.ndarray
    failure: list
    seed: int | None
    units: dict = field(default_factory=dict)
    senses: dict = field(default_factory=dict)

    @property
    def settling_time(self) -> np.ndarray:
        return self.metrics["settling_time"]

    def __len__(self) -> int:
        return len(self.feasible)

    def summary(self, metric: str = "settling_time", cvar: float = 0.1) -> dict:
        """Mean, median, 95th percentile, worst, CVaR and the failure rate with its interval."""
        ok = np.array([f is None for f in self.failure])
        values = np.where(ok, self.metrics[metric], np.nan)[None, :]
        sense = self.senses.get(metric, "min")
        failures = int(np.sum(~ok))
        low, high = failure_interval(failures, len(self))
        reasons: dict[str, int] = {}
        for reason in self.failure:
            if reason is not None:
                reasons[reason] = reasons.get(reason, 0) + 1

        def stat(kind, level=None):
            value = Statistic(kind, level).reduce(values, sense)[0]
            return None if np.isnan(value) else float(value)

        return {"metric": metric, "unit": self.units.get(metric, ""), "draws": len(self),
                "seed": self.seed, "mean": stat("mean"), "median": stat("quantile", 0.5),
                "p95": stat("quantile", 0.95), "worst": stat("worst"), "cvar_level": cvar,
                "cvar": stat("cvar", cvar), "failures": failures,
                "failure_rate": failures / len(self), "failure_rate_ci": [low, high],
                "failure_rate_confidence": CONFIDENCE, "failure_reasons": reasons}

    def draw_rows(self) -> list[dict]:
        """Each draw as plain data: index, values, every metric, feasible, settled, failure."""
        rows = []
        for k in range(len(self)):
            row = {"index": k, "values": self.values[k]}
            for name, array in self.metrics.items():
                value = float(array[k])
                row[name] = None if np.isnan(value) else value
            row.update(feasible=bool(self.feasible[k]), settled=bool(self.settled[k]),
                       failure=self.failure[k])
            rows.append(row)
        return rows


def draw_failures(outcome, cap: float | None = None) -> np.ndarray:
    """Each run's failure (C, K): a check's reason, ``"never settled"`` or ``None``.

    A run stopped by ``cap`` (its settling time reached the cap) is censored,
    not failed.
    """
    failure = outcome.failure.copy()
    unsettled = (failure == None) & ~outcome.settled  # noqa: E711 (elementwise on objects)
    if cap is not None:
        unsettled &= ~(outcome.partial >= cap)
    failure[unsettled] = NEVER_SETTLED
    return failure


def check_robust(scenario, where: str = "--robust") -> None:
    """Raise :class:`RobustError` unless ``scenario`` declares an uncertainty section."""
    if scenario.uncertainty is None:
        raise RobustError(f"{where}: scenario {scenario.name!r} ({scenario.source}) declares no "
                          f"uncertainty section; add one (see docs/robust.md)")


def evaluate(scenario, design=None, draws: int | None = None, seed: int | None = None,
             executor=None):
    """Simulate design vectors on every draw of the scenario's uncertainty section.

    Parameters
    ----------
    scenario : Scenario
        With an ``uncertainty`` section.
    design : array_like, shape (n,) or (B, n), optional
        Raw design vector(s) (default: the scenario's initial point). All
        designs of a batch see the same draws, simulated in one call.
    draws, seed : int, optional
        Number of draws and their seed (default: the section's).
    executor : Executor, optional
        Where to run (default: this process); results do not depend on it.

    Returns
    -------
    RobustResult, or list of RobustResult for a ``(B, n)`` design

    Raises
    ------
    RobustError, ScenarioError, DesignError
    """
    from .draws import DrawSet

    check_robust(scenario, "evaluate")
    batch = scenario.design.as_batch(design)
    values = scenario.uncertainty.sample(draws, seed)
    draw_set = DrawSet(scenario, values)
    outcome = draw_set.run(batch, executor=executor)
    failures = draw_failures(outcome, draw_set.cap)
    model = scenario.model
    used_seed = scenario.uncertainty.seed_of(seed)
    results = []
    for c in range(len(batch)):
        failure = failures[c]
        checked = np.array([f is None or f == NEVER_SETTLED for f in failure])
        metrics = {name: array[c].copy() for name, array in outcome.metrics.items()}
        results.append(RobustResult(batch[c], values, metrics, checked, outcome.settled[c].copy(),
                                    list(failure), used_seed,
                                    {m.result_name: m.unit for m in model.all_metrics},
                                    {m.result_name: m.sense for m in model.all_metrics}))
    single = design is None or np.ndim(design) == 1
    return results[0] if single else results
