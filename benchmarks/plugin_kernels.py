"""What a plug-in's kernel is worth: a third-party copy of a built-in term against the built-in.

Usage::

    nice -n 10 python benchmarks/plugin_kernels.py [--repeats 3] [--batch 256] [--budget 1000]
        [--seed 0] [--numpy-repeats 3] [--numpy-horizon SECONDS] [--numpy-ga] [--check]

Three models of the paper scenario (``scenarios/paper.yaml``, 3 000 s horizon):

* **built-in**: as bundled (``leader_velocity: {kind: leader-velocity-match}``);
* **plug-in copy**: the same scenario with its ``leader_velocity`` term replaced by
  ``formation_match_copy.MatchCopy`` of ``examples/kernel-plugin`` (a third-party
  copy of ``leader-velocity-match`` with its own kernel), on the compiled backend;
* **plug-in without its kernel**: a subclass of ``MatchCopy`` with ``kernels = None``,
  which is what any plug-in without kernels costs: the scenario then runs on the
  numpy backend (chosen automatically, as ``formation simulate`` would).

The example does **not** need to be pip-installed: this script puts
``examples/kernel-plugin`` on ``sys.path``, imports ``MatchCopy`` and builds the
model with the class directly (``dataclasses.replace(model, terms=...)`` and
``Scenario.with_model``), so no entry point is involved (the example's own
``scenarios/paper.yaml``, ``kind: match-copy``, is that same model once the
distribution is installed).

Measured, wall time, best of ``--repeats`` after a warm-up (the generated loops
compiled, or loaded from numba's disk cache, before any timing):

(a) ``formation.simulate`` of ``--batch`` random design vectors (uniform in the
    design box, numpy seed ``--seed``; the same designs for every model);
(b) ``formation.optimize(scenario, method="ga", budget=--budget, seed=0)``, what
    ``formation optimize --method ga --budget 1000`` runs;

and the ratios plug-in copy / built-in (acceptance of issue 12: at most 1.2).
The copy's results are asserted bit-identical to the built-in's (every metric of
the batch; the GA's best design and objective). The numpy figure is (a) for the
plug-in without its kernel, best of ``--numpy-repeats`` on the full horizon
unless ``--numpy-horizon`` shortens it (printed); ``--numpy-ga`` also times (b)
on numpy, once (188 times (b) compiled in one run: 74.4 s against 0.40 s).
Other processes skew the figures: the load average is printed before and after. ``--check`` exits 1 when a ratio
is above 1.2; ``--threads N`` runs the compiled backend on N threads (read from
the command line before numba is imported).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import time
from pathlib import Path

import numpy as np


def _threads_argument(argv):
    """``--threads N``, read before numba is imported (numba reads NUMBA_NUM_THREADS once)."""
    for k, arg in enumerate(argv):
        if arg == "--threads" and k + 1 < len(argv):
            return argv[k + 1]
        if arg.startswith("--threads="):
            return arg.split("=", 1)[1]
    return None


if _threads_argument(sys.argv[1:]) is not None:
    os.environ["NUMBA_NUM_THREADS"] = _threads_argument(sys.argv[1:])

import formation  # noqa: E402
import formation.engine.fast  # noqa: E402
from formation.engine.backends import choose  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "kernel-plugin"
if str(EXAMPLE) not in sys.path:
    sys.path.insert(0, str(EXAMPLE))
from formation_match_copy import MatchCopy  # noqa: E402  (the example, not installed)

ACCEPTANCE = 1.2


class MatchCopyWithoutKernel(MatchCopy):
    """The plug-in copy as a plug-in without kernels is: numpy only."""

    kernels = None


def with_term(scenario, term):
    """``scenario`` with its ``leader_velocity`` term replaced (same id, same gains, same design)."""
    model = scenario.model
    return scenario.with_model(dataclasses.replace(
        model, terms={**model.terms, "leader_velocity": term}))


def random_designs(scenario, n: int, seed: int) -> np.ndarray:
    lower, upper = scenario.design.lower, scenario.design.upper
    return lower + (upper - lower) * np.random.default_rng(seed).random((n, len(lower)))


def best_of(repeats: int, call):
    """(best wall time in s, the last call's value)."""
    times, value = [], None
    for _ in range(repeats):
        start = time.perf_counter()
        value = call()
        times.append(time.perf_counter() - start)
    return min(times), value


def interleaved(repeats: int, calls: dict):
    """``{label: (best wall time, last value)}``, the calls taking turns (A B A B ...), so
    that a change of the machine's load hits every label alike."""
    times = {label: [] for label in calls}
    values = {}
    for _ in range(repeats):
        for label, call in calls.items():
            start = time.perf_counter()
            values[label] = call()
            times[label].append(time.perf_counter() - start)
    return {label: (min(times[label]), values[label]) for label in calls}


def same_bits(a, b) -> bool:
    return a.failure == b.failure and all(
        np.asarray(a.metrics[k]).tobytes() == np.asarray(b.metrics[k]).tobytes()
        for k in a.metrics) and sorted(a.metrics) == sorted(b.metrics) and all(
        np.asarray(getattr(a, k)).tobytes() == np.asarray(getattr(b, k)).tobytes()
        for k in ("feasible", "settled", "steps", "partial"))


def load() -> str:
    try:
        return " ".join(f"{x:.2f}" for x in os.getloadavg())
    except OSError:  # pragma: no cover
        return "n/a"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--batch", type=int, default=256)
    parser.add_argument("--budget", type=int, default=1000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--numpy-repeats", type=int, default=3, help="0: no numpy figure")
    parser.add_argument("--numpy-horizon", type=float, default=None,
                        help="shorter horizon (s) for the numpy figure")
    parser.add_argument("--numpy-ga", action="store_true", help="also time the GA on numpy, once")
    parser.add_argument("--check", action="store_true", help="exit 1 if a ratio exceeds 1.2")
    parser.add_argument("--threads", type=int, default=None,
                        help="compiled backend's threads (NUMBA_NUM_THREADS; default: all)")
    args = parser.parse_args(argv)

    load_before = load()
    builtin = formation.load_scenario("paper")
    copy = with_term(builtin, MatchCopy())
    bare = with_term(builtin, MatchCopyWithoutKernel())
    assert type(builtin.model.terms["leader_velocity"]).__name__ == "LeaderVelocityMatch"
    assert formation.engine.fast.supports(copy.model), formation.engine.fast.unsupported(copy.model)
    backends = {label: choose(s.model).name for label, s in
                (("built-in", builtin), ("plug-in copy", copy), ("without kernel", bare))}
    assert backends == {"built-in": "compiled", "plug-in copy": "compiled",
                        "without kernel": "numpy"}, backends
    designs = random_designs(builtin, args.batch, args.seed)

    # warm-up: every generated loop compiled (or loaded from the disk cache), threads started
    for scenario in (builtin, copy):
        formation.simulate(scenario, designs[:8])
        formation.simulate(scenario, designs[:1])

    rows, sims, studies = {}, {}, {}
    timed = interleaved(args.repeats, {
        label: (lambda s=scenario: formation.simulate(s, designs))
        for label, scenario in (("built-in", builtin), ("plug-in copy", copy))})
    for label, (seconds, result) in timed.items():
        rows[label, "simulate"], sims[label] = seconds, result
    assert same_bits(sims["built-in"], sims["plug-in copy"]), "simulate: results differ"
    timed = interleaved(args.repeats, {
        label: (lambda s=scenario: formation.optimize(s, method="ga", budget=args.budget, seed=0))
        for label, scenario in (("built-in", builtin), ("plug-in copy", copy))})
    for label, (seconds, study) in timed.items():
        rows[label, "ga"], studies[label] = seconds, study
    ga_b, ga_c = studies["built-in"], studies["plug-in copy"]
    assert ga_b.best_objective == ga_c.best_objective, (ga_b.best_objective, ga_c.best_objective)
    assert np.array_equal(ga_b.best_design, ga_c.best_design), "GA: best designs differ"

    horizon = args.numpy_horizon
    bare_run = bare if horizon is None else bare.with_model(
        dataclasses.replace(bare.model, steps=int(round(horizon / bare.model.dt))))
    numpy_time = numpy_same = None
    if args.numpy_repeats > 0:
        numpy_time, numpy_result = best_of(args.numpy_repeats,
                                           lambda: formation.simulate(bare_run, designs))
        numpy_same = same_bits(numpy_result, sims["built-in"]) if horizon is None else None
    numpy_ga = None
    if args.numpy_ga:
        numpy_ga, study = best_of(1, lambda: formation.optimize(bare, method="ga",
                                                                budget=args.budget, seed=0))
        assert study.best_objective == ga_b.best_objective

    print(f"paper scenario ({builtin.model.steps * builtin.model.dt:g} s horizon), "
          f"{args.batch} random designs (uniform in the design box, seed {args.seed}); "
          f"wall time, best of {args.repeats}, warm caches")
    print(f"numba threads {formation.engine.fast.max_threads()}, load average {load_before} before")
    names = {"simulate": f"simulate, batch {args.batch}",
             "ga": f"optimize --method ga --budget {args.budget}"}
    width = max(len(n) for n in names.values())
    print(f"{'':{width}}  built-in [s]  plug-in copy [s]  ratio  (acceptance <= {ACCEPTANCE})")
    ratios = {}
    for key, name in names.items():
        b, c = rows["built-in", key], rows["plug-in copy", key]
        ratios[key] = c / b
        verdict = "ok" if ratios[key] <= ACCEPTANCE else "ABOVE"
        print(f"{name:{width}}  {b:12.3f}  {c:16.3f}  {ratios[key]:5.2f}  {verdict}")
    print("results bit-identical: every metric of the batch; the GA's best design and objective "
          f"({ga_b.best_objective:.1f} s)")
    span = "full horizon" if horizon is None else f"horizon {horizon:g} s (shortened)"
    if numpy_time is not None:
        print(f"plug-in copy without its kernel (numpy backend), simulate, batch {args.batch}, "
              f"{span}, best of {args.numpy_repeats}: {numpy_time:.2f} s = "
              f"{numpy_time / rows['built-in', 'simulate']:.0f}x the built-in's "
              f"{rows['built-in', 'simulate']:.3f} s"
              + ("" if numpy_same is None else
                 f"; its results {'are' if numpy_same else 'are NOT'} bit-identical to the "
                 f"compiled"))
    if numpy_ga is not None:
        print(f"plug-in copy without its kernel (numpy backend), optimize --method ga --budget "
              f"{args.budget}, once: {numpy_ga:.1f} s = {numpy_ga / rows['built-in', 'ga']:.0f}x "
              f"the built-in's {rows['built-in', 'ga']:.2f} s")
    print(f"load average {load()} after")
    return 1 if args.check and any(r > ACCEPTANCE for r in ratios.values()) else 0


if __name__ == "__main__":
    sys.exit(main())
