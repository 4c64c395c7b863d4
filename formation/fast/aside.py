"""A first compile in two processes: the step loop aside while this one builds the driver.

A generated module has two compiled parts: ``run_batch``, the driver (it
allocates a candidate's buffers and calls the step loop once per
candidate), and ``_run``, the step loop, a C callback of the frame
(:mod:`formation.fast.frame`) that takes most of a first compile. Neither
needs the other's code, so on a first compile :func:`start` runs ``python -m
formation.fast.aside FILE`` to compile the step loop into numba's disk cache
on another core, and the process that needs the loop compiles the driver
meanwhile, waits, and loads the step loop from the cache. If the second
process fails (or cannot start), the step loop compiles here, as it would
without it; the code and the numbers are the same either way.

This module holds no kernel: editing it does not recompile them.
"""

from __future__ import annotations

import subprocess
import sys


def start(module) -> subprocess.Popen | None:
    """Compile ``module``'s step loop in a second process (``None`` if it cannot start)."""
    try:
        return subprocess.Popen([sys.executable, "-m", __name__, module.__file__],
                                stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL)
    except OSError:
        return None


def finish(process: subprocess.Popen | None) -> None:
    """Wait for :func:`start`'s process (its failure only means the loop compiles here)."""
    if process is not None:
        process.wait()


def main(path: str) -> int:
    """Compile the step loop of the generated module at ``path`` into numba's disk cache."""
    from .atomics import scalar_loops
    from .loopfile import import_file

    with scalar_loops():
        import_file(path).step_address()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1]))
