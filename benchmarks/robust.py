"""Robust evaluation: its cost per simulation against nominal, the executors, racing.

Three measurements in one run, on the paper scenario:

1. Cost per simulation at the same total batch: ``C`` candidates on ``K``
   draws (``formation.robust.draws.DrawSet``, one engine call of ``C x K`` rows, each
   with its own initial state) against the same ``C x K`` rows as nominal
   designs (the same designs repeated, one engine call). Both run the same
   designs for about the same number of steps; the ratio is per simulation
   and per simulated step. Target: robust <= 1.2x nominal.
2. One robust study (GA, worst case over the draws, failures as a
   constraint) in process, on ``--workers 2`` and on ``--scheduler local:2``:
   wall time, simulations per second, and whether the results are identical.
3. What racing saved in that study: runs simulated and runs skipped.

Usage::

    python benchmarks/robust.py [--candidates 100] [--draws 64] [--budget 400] [--repeat 3]
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import time

import numpy as np

import formation
from formation.robust.draws import DrawSet
from formation.engine.backends import choose
from formation.execution.executors import DaskExecutor, InProcess, ProcessPool
from formation.scenario.robust_spec import RobustSpec
from formation.studies.optimisation_run import run_study


def best_of(repeat: int, action):
    best, value = np.inf, None
    for _ in range(repeat):
        start = time.perf_counter()
        value = action()
        best = min(best, time.perf_counter() - start)
    return best, value


def cost_per_simulation(scenario, candidates: int, draws: int, repeat: int) -> None:
    rng = np.random.default_rng(0)
    # designs that settle (a random design may run to the 3000 s horizon): the paper's
    # fmincon design moved by up to 10 % per variable
    fmincon = np.array(scenario.references[1]["design"])
    design = fmincon * rng.uniform(0.9, 1.1, (candidates, len(fmincon)))
    draw_set = DrawSet(scenario, scenario.uncertainty.sample(draws, 1))
    robust_time, robust = best_of(repeat, lambda: draw_set.run(design))
    rows = np.repeat(design, draws, axis=0)
    params = scenario.candidate_params(rows)
    nominal_time, nominal = best_of(repeat, lambda: choose(scenario.model).run(scenario.model, params))
    total = candidates * draws
    robust_steps, nominal_steps = int(robust.steps.sum()), int(nominal.steps.sum())
    print(f"1. cost per simulation, {candidates} candidates x {draws} draws = {total} rows, "
          f"one engine call each, best of {repeat}")
    print(f"   {'':8}  {'wall [s]':>9}  {'us/sim':>8}  {'steps/sim':>9}  {'ns/step':>8}")
    for label, wall, steps in (("nominal", nominal_time, nominal_steps),
                               ("robust", robust_time, robust_steps)):
        print(f"   {label:8}  {wall:9.3f}  {1e6 * wall / total:8.1f}  {steps / total:9.0f}  "
              f"{1e9 * wall / steps:8.1f}")
    per_sim = robust_time / nominal_time
    per_step = (robust_time / robust_steps) / (nominal_time / nominal_steps)
    verdict = "PASS" if per_sim <= 1.2 else "FAIL"
    print(f"   {verdict}  robust / nominal per simulation {per_sim:.3f}x (target <= 1.2x); "
          f"per step {per_step:.3f}x")
    return total / nominal_time, 1e9 * nominal_time / nominal_steps


def robust_study(scenario, executor, budget: int, draws: int):
    spec = dataclasses.replace(scenario.objective, robust=RobustSpec(draws=draws, seed=1))
    start = time.perf_counter()
    result, problem = run_study(scenario, "ga", {}, budget, 0, None, spec=spec, executor=executor)
    return time.perf_counter() - start, result, problem


def executors(scenario, budget: int, draws: int, nominal_rate: float) -> None:
    print(f"\n2. one robust study: ga, budget {budget}, worst case over {draws} draws, failures "
          f"as a constraint (same seed everywhere)")
    print(f"   {'executor':22}  {'wall [s]':>9}  {'simulations':>11}  {'sims/s':>8}  "
          f"{'ns/step':>8}  {'best [s]':>9}  identical")
    reference = None
    for label, make in (("in-process (2 threads)", InProcess), ("--workers 2", lambda: ProcessPool(2)),
                        ("--scheduler local:2", lambda: DaskExecutor("local:2"))):
        start = time.perf_counter()
        with make() as executor:
            ready = time.perf_counter() - start
            wall, result, problem = robust_study(scenario, executor, budget, draws)
        sims, steps = problem.robust.simulated, problem.robust.simulated_steps
        same = "-" if reference is None else str(
            np.array_equal(reference.history, result.history)
            and np.array_equal(reference.best_design, result.best_design))
        reference = reference or result
        print(f"   {label:22}  {wall:9.2f}  {sims:11d}  {sims / wall:8.0f}  "
              f"{1e9 * wall / steps:8.1f}  {result.best_objective:9.4f}  {same}  "
              f"(start-up {ready:.1f} s)")
    print(f"   nominal in process (part 1): {nominal_rate[0]:.0f} sims/s, "
          f"{nominal_rate[1]:.1f} ns/step (shorter runs: those designs settle in about 35 s)")
    evaluator = problem.robust
    total = evaluator.simulated + evaluator.skipped
    print(f"\n3. racing: {evaluator.simulated} runs simulated, {evaluator.skipped} of {total} "
          f"({100 * evaluator.skipped / total:.1f} %) skipped")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--candidates", type=int, default=100)
    parser.add_argument("--draws", type=int, default=64)
    parser.add_argument("--budget", type=int, default=400)
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args()
    scenario = formation.load_scenario("paper", overrides={"objective.failure": "constraint"})
    from formation.engine import fast

    fast.warmup(scenario.model)
    print(f"paper scenario; numba threads {fast.max_threads()}; load average "
          f"{os.getloadavg()[0]:.2f}\n")
    rate = cost_per_simulation(scenario, args.candidates, args.draws, args.repeat)
    executors(scenario, args.budget, args.draws, rate)
    print(f"\nload average at the end {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
