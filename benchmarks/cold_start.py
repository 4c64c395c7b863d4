"""How long a first run takes with formation's and numba's caches empty, and a later run from
a filled cache.

Runs, in fresh processes with empty caches (the generated loops' directory
``FORMATION_CACHE_DIR`` and numba's ``NUMBA_CACHE_DIR``; matplotlib's font
cache, per user, is kept, as a new virtual environment keeps it), a user's
first commands after installing:

* ``formation simulate paper``, cold: a batch this small runs on numpy while
  the step loop is not compiled (``backends.SMALL_BATCH``), so it compiles
  nothing;
* ``formation reproduce``, cold: compiles the paper's driver and step loop (the
  step loop in a second process meanwhile, :mod:`formation.engine.fast.aside`);
  README's first command;
* ``formation reproduce --out DIR``, cold: the same loop, then the figures and
  the recorded runs behind them;

each command from empty caches of its own, then again from the caches it
filled (warm: load, no compile), and the time to load the paper's loop from
the filled cache alone.

    python benchmarks/cold_start.py

Targets (issue 12): cold ``simulate paper`` <= 10 s, cold ``reproduce`` <= 20 s
on a two-core machine; from a filled cache under 1 s of compile or load.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time

COMMANDS = {
    "simulate paper": ["simulate", "paper"],
    "reproduce": ["reproduce"],
    "reproduce --out": ["reproduce", "--out"],
}

LOAD_ONLY = ("import time, formation\n"
             "from formation import fast\n"
             "s = formation.load_scenario('paper')\n"
             "t = time.perf_counter(); fast.warmup(s.model)\n"
             "print(f'{time.perf_counter() - t:.3f}')\n")


def timed(argv: list[str], env: dict) -> float:
    start = time.perf_counter()
    subprocess.run(argv, env=env, check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - start


def empty_caches(root: str) -> dict:
    """The environment of a process whose caches (loops, numba's) start empty under ``root``."""
    return {**os.environ, "FORMATION_CACHE_DIR": os.path.join(root, "formation"),
            "NUMBA_CACHE_DIR": os.path.join(root, "numba")}


def main() -> None:
    argparse.ArgumentParser(description=__doc__.splitlines()[0]).parse_args()
    exe = shutil.which("formation") or sys.exit("formation is not installed in this environment")
    print(f"python {sys.version.split()[0]}; load average {os.getloadavg()[0]:.2f}; "
          f"{os.cpu_count()} cores")
    times, load = {}, None
    with tempfile.TemporaryDirectory() as scratch:
        for n, (name, argv) in enumerate(COMMANDS.items()):
            env = empty_caches(os.path.join(scratch, f"caches{n}"))
            for state in ("cold", "warm"):
                extra = [os.path.join(scratch, f"out{n}-{state}")] if argv[-1] == "--out" else []
                times[name, state] = timed([exe, *argv, *extra], env)
            if name == "reproduce":
                load = subprocess.run([sys.executable, "-c", LOAD_ONLY], env=env, check=True,
                                      capture_output=True, text=True).stdout.strip()
    for name in COMMANDS:
        print(f"formation {name:<16} cold {times[name, 'cold']:6.1f} s   "
              f"warm {times[name, 'warm']:6.1f} s")
    print(f"the paper's loop loaded from the filled cache in {float(load):.2f} s")


if __name__ == "__main__":
    main()
