"""Robust figures: a design over a distribution of conditions.

:func:`evaluate` simulates one design on every draw of the scenario's
``uncertainty`` section and summarises the settling time (mean, median, 95th
percentile, worst, CVaR) and the failure rate with its confidence interval.
The statistics themselves are :mod:`formation.scenario.robust_spec`'s.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from formation.scenario.robust_spec import NEVER_SETTLED, CONFIDENCE, RobustError, RobustSpec, Statistic


@dataclass(frozen=True)
class Validation:
    """Out-of-sample validation of a robust optimisation (``--validate``).

    A validation pool of ``draws`` draws comes from the uncertainty section
    with the study's draw seed, in a stream of its own
    (:data:`~formation.scenario.uncertainty.VALIDATION_STREAM`): neither the training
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
    from formation.scenario.loading import require_scenario
    from formation.robust.draws import DrawSet

    scenario = require_scenario(scenario)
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
