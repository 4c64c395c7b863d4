"""formation's performance in one run: simulation cost, the usual ways, end to end, memory.

Usage::

    python benchmarks/performance.py [--quick] [--seed 0] [--no-cold]

On the paper scenario and one set of 1 024 seeded random design vectors,
uniform within the paper's bounds:

1. Simulation cost at batch sizes 1, 64 and 1 024 (the first 8, 64 and 1 024
   designs; every path of a row simulates the same designs): the fast path
   (``formation.engine.fast.run``, what ``formation.simulate`` runs, on one thread
   and on all), the numpy path (``formation.engine.numpy_engine.run``) and the compiled
   reference (benchmarks/paper_loops.py: a plain numba loop of the paper's
   model, one candidate at a time, asserted to reproduce 141.9 / 34.0 /
   34.7 s). Each path stops every candidate at its own outcome, so a row's
   cost per simulation compares like with like; the reference and the fast
   path agree on the steps of (nearly) every design (printed).
2. What a Python user would otherwise write (paper_loops.py): the loop as a
   discrete-time ``control.nlsys`` run by ``control.input_output_response``,
   and the double integrator by ``scipy.integrate.solve_ivp`` step by step
   with the command held. They have no early stop: each simulates the
   grid ``t = k dt`` (dt = 0.1 s, zero-order hold, as the paper) up to the
   fast path's stop for that design, and the checks and the paper's
   settling rule are applied afterwards to the sampled trajectory; the
   published settling times are asserted. Slow, so a few designs only,
   compared per simulation with the fast path on the same designs one at a
   time.
3. End to end: ``interior-point`` from the paper's initial point (budget
   300) and a GA of 10 000 evaluations through ``formation.studies.optimisation_run.run_study``
   (what ``formation optimize`` runs), numba's cache warm; then the cold
   first run: a fresh process with ``NUMBA_CACHE_DIR`` an empty directory
   (compiling every kernel), and a second one with that cache filled.
4. Memory peak per phase: tracemalloc (Python allocations; a separate pass,
   tracemalloc slows Python code) and the resident-set peak (getrusage
   maxrss, reset between phases through /proc/self/clear_refs on Linux).
5. ``formation --help``: median wall time of several runs of the installed script.

``--quick`` skips the numpy path at batch 1 024, runs the numpy path on 2
designs at batch 1, python-control and solve_ivp on the two short published
designs, fewer repeats and no cold start. Other processes skew the figures
(the threaded ones most): the load average is printed before and after.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import formation
from formation.engine import numpy_engine as engine
from formation.engine import fast

sys.path.insert(0, str(Path(__file__).resolve().parent))
import paper_loops  # noqa: E402  (beside this file)

TARGETS = {"fast_vs_tight": 1.5, "fast_vs_reference": 3.0, "vs_python": 50.0, "interior_point": 2.0, "ga": 10.0,
           "help": 0.3}


# -- helpers ----------------------------------------------------------------------

def random_designs(scenario, n: int, seed: int) -> np.ndarray:
    lower, upper = scenario.design.lower, scenario.design.upper
    return lower + (upper - lower) * np.random.default_rng(seed).random((n, len(lower)))


def initial_state(scenario):
    model = scenario.model
    return (np.ascontiguousarray(model.initial_positions, dtype=float),
            np.ascontiguousarray(model.initial_velocities, dtype=float))


def best_of(repeat: int, function):
    """(fastest wall time of ``repeat`` calls, the last call's result)."""
    best, result = float("inf"), None
    for _ in range(repeat):
        start = time.perf_counter()
        result = function()
        best = min(best, time.perf_counter() - start)
    return best, result


def table(header: list[str], rows: list[list[str]]) -> str:
    cells = [header] + rows
    widths = [max(len(row[i]) for row in cells) for i in range(len(header))]
    lines = ["  ".join(c.rjust(w) for c, w in zip(row, widths)) for row in cells]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)


def cell(value, fmt: str = "{:.1f}") -> str:
    return "-" if value is None else fmt.format(value)


# -- 1. simulation cost -------------------------------------------------------------

def fast_batches(scenario, designs, batch: int, threads: int):
    """Simulate ``designs`` in batches of ``batch`` on the fast path; observed steps (B,)."""
    steps = []
    for i in range(0, len(designs), batch):
        params = scenario.candidate_params(scenario.design.as_batch(designs[i:i + batch]))
        steps.append(fast.run(scenario.model, params, threads=threads).steps)
    return np.concatenate(steps)


def numpy_batches(scenario, designs, batch: int):
    steps = []
    for i in range(0, len(designs), batch):
        params = scenario.candidate_params(scenario.design.as_batch(designs[i:i + batch]))
        steps.append(engine.run(scenario.model, params).steps)
    return np.concatenate(steps)


def reference(scenario, designs):
    """The compiled reference over ``designs``: (settling (B,), steps (B,), metrics (B, 5))."""
    r0, v0 = initial_state(scenario)
    n = len(designs)
    settling, steps, metrics = np.empty(n), np.zeros(n, dtype=np.int64), np.empty((n, 5))
    paper_loops.reference_batch(np.ascontiguousarray(designs), r0, v0, scenario.model.steps,
                                settling, steps, metrics)
    return settling, steps, metrics


def tight(scenario, designs):
    """The tight loop over ``designs``: (settling (B,), steps (B,))."""
    r0, v0 = initial_state(scenario)
    n = len(designs)
    settling, steps = np.empty(n), np.zeros(n, dtype=np.int64)
    paper_loops.tight_batch(np.ascontiguousarray(designs), r0, v0, scenario.model.steps,
                            settling, steps)
    return settling, steps


def check_reference(scenario) -> None:
    """The reference loop reproduces the published settling times and closest pairs."""
    designs = np.array([ref["design"] for ref in scenario.references], dtype=float)
    settling, _, metrics = reference(scenario, designs)
    for ref, s, m in zip(scenario.references, settling, metrics):
        published = ref["published"]
        assert round(float(s), 1) == published["settling_time"], (ref["label"], s)
        assert round(float(m[0]), 4) == published["min_agent_distance"], (ref["label"], m[0])


def cost_row(scenario, designs, batch: int, repeat: int, with_numpy: bool) -> dict:
    """One row of the cost table: every path on the same ``designs``."""
    n = len(designs)
    threads = fast.max_threads()
    t_ref, (settling, ref_steps, _) = best_of(repeat, lambda: reference(scenario, designs))
    t_tight, (_, tight_steps) = best_of(repeat, lambda: tight(scenario, designs))
    t_one, steps = best_of(repeat, lambda: fast_batches(scenario, designs, batch, 1))
    t_all = None
    if batch > 1 and threads > 1:
        t_all, _ = best_of(repeat, lambda: fast_batches(scenario, designs, batch, threads))
    t_numpy = numpy_same = None
    if with_numpy:
        t_numpy, numpy_steps = best_of(1, lambda: numpy_batches(scenario, designs, batch))
        numpy_same = float(np.mean(numpy_steps == steps))
    per = 1e6 / n
    return {"batch": batch, "designs": n, "steps": float(steps.mean()),
            "same_steps": float(np.mean(ref_steps == steps)), "numpy_same": numpy_same,
            "reference": t_ref * per, "fast_1": t_one * per, "tight": t_tight * per,
            "same_tight": float(np.mean(tight_steps == steps)),
            "fast_all": None if t_all is None else t_all * per,
            "numpy": None if t_numpy is None else t_numpy * per, "threads": threads}


def cost_table(rows: list[dict]) -> str:
    threads = rows[0]["threads"]
    header = ["batch", "designs", "steps/sim", "tight", "reference", "fast 1T", f"fast {threads}T",
              "numpy", "fast 1T/tight", "fast 1T/ref", f"fast {threads}T/ref", "numpy/fast 1T",
              "same steps: tight", "ref", "numpy"]
    body = []
    for r in rows:
        fast_all = r["fast_all"]                 # batch 1: one thread whatever is asked
        body.append([str(r["batch"]), str(r["designs"]), f"{r['steps']:.0f}",
                     cell(r["tight"]), cell(r["reference"]), cell(r["fast_1"]), cell(fast_all),
                     cell(r["numpy"], "{:.0f}"),
                     f"{r['fast_1'] / r['tight']:.2f}x",
                     f"{r['fast_1'] / r['reference']:.2f}x",
                     cell(None if fast_all is None else fast_all / r["reference"], "{:.2f}x"),
                     cell(None if r["numpy"] is None else r["numpy"] / r["fast_1"], "{:.0f}x"),
                     f"{100 * r['same_tight']:.1f}%", f"{100 * r['same_steps']:.1f}%",
                     cell(None if r["numpy_same"] is None else 100 * r["numpy_same"], "{:.1f}%")])
    return table(header, body)


# -- 2. what a Python user would write -------------------------------------------------

def python_user_rows(scenario, labelled: list[tuple[str, np.ndarray]]) -> list[dict]:
    """python-control and solve_ivp against the fast path (one design at a time), same designs."""
    import control  # noqa: F401  (imported before timing)

    r0, v0 = initial_state(scenario)
    published = {ref["label"]: ref["published"]["settling_time"] for ref in scenario.references}
    rows = []
    for label, x in labelled:
        t_fast, outcome = best_of(5, lambda: fast.run(
            scenario.model, scenario.candidate_params(scenario.design.as_batch(x)), threads=1))
        steps = int(outcome.steps[0])
        row = {"design": label, "steps": steps, "fast": t_fast}
        for name, run in (("python-control", paper_loops.python_control_run),
                          ("solve_ivp", paper_loops.solve_ivp_run)):
            start = time.perf_counter()
            settling, observed, _ = run(x, r0, v0, steps)
            row[name] = time.perf_counter() - start
            assert observed == steps, (name, label, observed, steps)
            expected = outcome.metrics["settling_time"][0]
            assert np.isnan(settling) == np.isnan(expected), (name, label)
            if label in published:
                assert round(settling, 1) == published[label], (name, label, settling)
        rows.append(row)
    return rows


def python_user_table(rows: list[dict]) -> str:
    header = ["design", "steps", "fast 1T [ms]", "python-control [ms]", "solve_ivp [ms]",
              "python-control/fast", "solve_ivp/fast"]
    body = [[r["design"], str(r["steps"]), f"{1e3 * r['fast']:.3f}",
             f"{1e3 * r['python-control']:.0f}", f"{1e3 * r['solve_ivp']:.0f}",
             f"{r['python-control'] / r['fast']:.0f}x", f"{r['solve_ivp'] / r['fast']:.0f}x"]
            for r in rows]
    total = {k: sum(r[k] for r in rows) for k in ("fast", "python-control", "solve_ivp")}
    body.append(["all (per simulation)", f"{sum(r['steps'] for r in rows) / len(rows):.0f}",
                 f"{1e3 * total['fast'] / len(rows):.3f}",
                 f"{1e3 * total['python-control'] / len(rows):.0f}",
                 f"{1e3 * total['solve_ivp'] / len(rows):.0f}",
                 f"{total['python-control'] / total['fast']:.0f}x",
                 f"{total['solve_ivp'] / total['fast']:.0f}x"])
    return table(header, body)


# -- 3. end to end ---------------------------------------------------------------------

def end_to_end_one(scenario, method: str, budget: int, seed: int):
    from formation.studies.optimisation_run import run_study

    return run_study(scenario, method, {}, budget, seed)


def end_to_end(scenario, seed: int) -> dict:
    """Wall time of interior-point (300, from the initial point) and GA (10 000)."""
    out = {}
    for method, budget in (("interior-point", 300), ("ga", 10_000)):
        # warm: a gradient method's study runs on the interpolated objective's own step loop
        end_to_end_one(scenario, method, 8, seed)
        start = time.perf_counter()
        result, _ = end_to_end_one(scenario, method, budget, seed)
        out[method] = {"budget": budget, "evaluations": result.evaluations,
                       "seconds": time.perf_counter() - start,
                       "best": float(result.best_objective)}
    return out


COLD_CHILD = """
import json, sys, time
start = time.perf_counter()
import formation
from formation.studies.optimisation_run import run_study
scenario = formation.load_scenario("paper")
formation.simulate(scenario)
first = time.perf_counter() - start
t = time.perf_counter()
result, _ = run_study(scenario, "interior-point", {}, 300, int(sys.argv[1]))
print(json.dumps({"first_result": first, "interior_point": time.perf_counter() - t,
                  "evaluations": result.evaluations}))
"""


def cold_start(seed: int) -> list[dict]:
    """Two fresh processes on one new numba cache: compiling into it, then loading from it."""
    runs = []
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=os.path.join(cache, "numba"),
                   FORMATION_CACHE_DIR=os.path.join(cache, "formation"))
        for label in ("empty cache (compiles)", "cache filled (loads)"):
            start = time.perf_counter()
            done = subprocess.run([sys.executable, "-c", COLD_CHILD, str(seed)], env=env,
                                  capture_output=True, text=True, check=True)
            report = json.loads(done.stdout.strip().splitlines()[-1])
            report.update(label=label, process=time.perf_counter() - start)
            runs.append(report)
    return runs


def end_to_end_table(warm: dict, cold: list[dict]) -> str:
    header = ["run", "evaluations", "wall [s]", "best objective [s]"]
    body = [[f"{m} (warm)", str(r["evaluations"]), f"{r['seconds']:.2f}", f"{r['best']:.1f}"]
            for m, r in warm.items()]
    for run in cold:
        body.append([f"fresh process, {run['label']}: import + first simulate (compiles the driver)",
                     "1", f"{run['first_result']:.2f}", ""])
        body.append([f"fresh process, {run['label']}: interior-point",
                     str(run["evaluations"]), f"{run['interior_point']:.2f}",
                     f"(whole process {run['process']:.1f} s)"])
    return table(header, body)


# -- 4. memory ---------------------------------------------------------------------------

def _reset_rss_peak() -> bool:
    try:
        with open("/proc/self/clear_refs", "w") as stream:
            stream.write("5")
        return True
    except OSError:
        return False


def _rss_now() -> float:
    """Resident set size now, MiB (0 where /proc is missing)."""
    try:
        with open("/proc/self/status") as stream:
            line = next(line for line in stream if line.startswith("VmRSS"))
        return int(line.split()[1]) / 1024
    except (OSError, StopIteration):
        return 0.0


def memory(phases: list[tuple[str, callable]]) -> str:
    import resource
    import tracemalloc

    body = []
    for label, function in phases:
        before = _rss_now()
        reset = _reset_rss_peak()
        tracemalloc.start()
        function()
        _, traced = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
        body.append([label, f"{traced / 2**20:.1f}", f"{before:.0f}",
                     f"{rss:.0f}" + ("" if reset else " (process peak so far)")])
    return table(["phase", "tracemalloc peak [MiB]", "RSS before [MiB]", "maxrss [MiB]"], body)


# -- 5. start-up -------------------------------------------------------------------------

def help_time(repeats: int) -> float:
    script = Path(sys.executable).with_name("formation")
    command = [str(script)] if script.exists() else ["formation"]
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        subprocess.run(command + ["--help"], capture_output=True, check=True)
        times.append(time.perf_counter() - start)
    return statistics.median(times)


# -- targets and main ------------------------------------------------------------------------

def verdicts(cost: list[dict], python_rows: list[dict], warm: dict, help_s: float) -> str:
    big = next(r for r in cost if r["batch"] == 1024)
    total = {k: sum(r[k] for r in python_rows) for k in ("fast", "python-control", "solve_ivp")}
    checks = [
        ("fast path <= 1.5x the tight compiled loop per simulation, batch 1 024, one thread",
         big["fast_1"] / big["tight"], "x", lambda v: v <= TARGETS["fast_vs_tight"]),
        ("fast path <= 3x the compiled reference per simulation, batch 1 024, one thread",
         big["fast_1"] / big["reference"], "x", lambda v: v <= TARGETS["fast_vs_reference"]),
        ("fast path >= 50x faster than python-control (per simulation)",
         total["python-control"] / total["fast"], "x", lambda v: v >= TARGETS["vs_python"]),
        ("fast path >= 50x faster than solve_ivp (per simulation)",
         total["solve_ivp"] / total["fast"], "x", lambda v: v >= TARGETS["vs_python"]),
        ("interior-point end to end <= 2 s (warm)", warm["interior-point"]["seconds"], " s",
         lambda v: v <= TARGETS["interior_point"]),
        ("GA of 10 000 evaluations <= 10 s (warm)", warm["ga"]["seconds"], " s",
         lambda v: v <= TARGETS["ga"]),
        ("formation --help < 0.3 s (median)", help_s, " s", lambda v: v < TARGETS["help"]),
    ]
    lines = [f"{'PASS' if ok(value) else 'MISS'}  {text}: {value:.2f}{unit}"
             for text, value, unit, ok in checks]
    if big["fast_all"] is not None:
        lines.insert(1, f"info  the same with the fast path on {big['threads']} threads: "
                        f"{big['fast_all'] / big['tight']:.2f}x")
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="a short run (see the docstring)")
    parser.add_argument("--seed", type=int, default=0,
                        help="seed of the random designs and the optimisers (default 0)")
    parser.add_argument("--no-cold", action="store_true", help="skip the fresh-process runs")
    args = parser.parse_args(argv)
    quick = args.quick
    scenario = formation.load_scenario("paper")
    designs = random_designs(scenario, 1024, args.seed)
    print(f"paper scenario; 1 024 designs uniform in the bounds, seed {args.seed}; "
          f"numba {fast.numba.__version__}, {fast.max_threads()} threads; numpy's power loop "
          f"reused: {bool(fast.power_loop())}; load average {os.getloadavg()[0]:.2f}")
    print(f"kernels ready in {fast.warmup(scenario.model):.2f} s (numba cache); reference loop: "
          f"{best_of(1, lambda: check_reference(scenario))[0]:.2f} s to compile or load and "
          f"reproduce 141.9 / 34.0 / 34.7 s; tight loop: "
          f"{best_of(1, lambda: tight(scenario, designs[:1]))[0]:.2f} s to compile or load")

    repeat = 1 if quick else 3
    cost = [cost_row(scenario, designs[:2 if quick else 8], 1, repeat, True),
            cost_row(scenario, designs[:64], 64, repeat, True),
            cost_row(scenario, designs, 1024, repeat, not quick)]
    print("\n1. cost per simulation [us], wall time (every path of a row on the same designs; "
          "steps/sim: mean observed steps;\n   same steps: share of designs where the reference "
          "and the numpy path stop at the fast path's step)")
    print(cost_table(cost))

    labelled = [(ref["label"], np.array(ref["design"], dtype=float)) for ref in scenario.references]
    if quick:
        labelled = labelled[1:]
    else:
        labelled += [(f"random #{i}", designs[i]) for i in range(2)]
    python_rows = python_user_rows(scenario, labelled)
    print("\n2. what a Python user would write (dt = 0.1 s grid up to the fast path's stop; "
          "checks and settling applied afterwards; published settling times reproduced)")
    print(python_user_table(python_rows))

    warm = end_to_end(scenario, args.seed)
    cold = [] if (quick or args.no_cold) else cold_start(args.seed)
    print("\n3. end to end (formation.studies.optimisation_run.run_study)")
    print(end_to_end_table(warm, cold))

    params = scenario.candidate_params(designs)
    phases = [("fast path, batch 1 024, all threads", lambda: fast.run(scenario.model, params)),
              ("interior-point, budget 300",
               lambda: end_to_end_one(scenario, "interior-point", 300, args.seed))]
    if not quick:
        phases[1:1] = [("numpy path, batch 64", lambda: engine.run(
            scenario.model, scenario.candidate_params(designs[:64])))]
        phases.append(("GA, 10 000 evaluations",
                       lambda: end_to_end_one(scenario, "ga", 10_000, args.seed)))
    print("\n4. memory peak per phase")
    print(memory(phases))

    help_s = help_time(3 if quick else 9)
    print(f"\n5. formation --help: {help_s:.3f} s (median of {3 if quick else 9})")
    print(f"\ntargets (load average now {os.getloadavg()[0]:.2f})")
    print(verdicts(cost, python_rows, warm, help_s))
    return 0


if __name__ == "__main__":
    sys.exit(main())
