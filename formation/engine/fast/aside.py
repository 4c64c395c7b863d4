"""A first compile in two processes: the step loop aside while this one builds the driver.

A generated module has two compiled parts: ``run_batch``, the driver (it
allocates a candidate's buffers and calls the step loop once per
candidate), and ``_run``, the step loop, a C callback of the frame
(:mod:`formation.engine.fast.frame`) that takes most of a first compile. Neither
needs the other's code, so on a first compile :func:`start` runs ``python -m
formation.engine.fast.aside FILE`` to compile the step loop into numba's disk cache
on another core, and the process that needs the loop compiles the driver
meanwhile, waits, and loads the step loop from the cache. If the second
process fails (or cannot start), the step loop compiles here, as it would
without it; the code and the numbers are the same either way.
"""

from __future__ import annotations

import os
import subprocess
import sys

#: seconds to wait for the helper before compiling here instead (a first compile takes 10-20)
TIMEOUT = 600


def start(module) -> subprocess.Popen | None:
    """Compile ``module``'s step loop in a second process (``None`` if it cannot start).

    The helper imports the kernels from this process's search path (``-P``:
    not from its working directory), so that it compiles the same code.
    """
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in sys.path if p)}
    try:
        return subprocess.Popen([sys.executable, "-P", "-m", __name__, module.__file__],
                                stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                stderr=subprocess.DEVNULL, env=env)
    except OSError:
        return None


def finish(process: subprocess.Popen | None) -> bool:
    """Wait for :func:`start`'s process; whether it compiled the loop. One that fails, or
    runs past :data:`TIMEOUT`, or is interrupted, is stopped: the loop then compiles here."""
    if process is None:
        return False
    try:
        return process.wait(timeout=TIMEOUT) == 0
    except subprocess.TimeoutExpired:
        process.kill()
        process.wait()
        return False
    except BaseException:          # interrupted: stop the helper too
        process.kill()
        process.wait()
        raise


def main(path: str) -> int:
    """Compile the step loop of the generated module at ``path`` into numba's disk cache
    (``step_address`` compiles it as the calling process would)."""
    from formation.engine.fast.loopfile import import_file

    import_file(path).step_address()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1]))
