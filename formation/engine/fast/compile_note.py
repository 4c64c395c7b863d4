"""A note while the compiled backend compiles: numba's disk cache misses on a first run.

:func:`noting_compile` wraps the drivers' Python entry points (:func:`run`,
:func:`warmup`). Before a call it looks at the generated drivers that call
will use (``run_batch``, for any number of threads): one neither compiled
in this process nor in numba's disk cache will compile, so it tells :func:`formation.notices.compile_notice` before the call and again
with the time taken. Once a driver is in memory the check is one attribute
test.

Like every file of this package, it is part of each loop's digest
(:func:`formation.engine.fast.loopfile.digest`).
"""

from __future__ import annotations

import functools
import time

from formation import notices

COMPILE_NOTE = ("compiling the step loop of this scenario's components (the first run after "
                "installing or changing them; cached on disk for later runs) ...")


def will_compile(dispatchers) -> bool:
    """Whether any of ``dispatchers`` is neither compiled in memory nor in numba's disk cache.

    Without numba, or with a numba whose cache internals differ, ``False`` (no note).
    """
    for dispatcher in dispatchers:
        if getattr(dispatcher, "signatures", True):   # compiled or loaded already; or plain Python
            continue
        try:
            index = dispatcher._cache._cache_file._load_index()
        except (AttributeError, OSError):
            return False
        if not index:  # no index file, or one written for other sources
            return True
    return False


def noting_compile(function, needed):
    """``function`` (a driver entry point) noting a compilation of the drivers ``needed(*args)`` names."""
    @functools.wraps(function)
    def wrapper(*args, **kwargs):
        try:
            compiles = will_compile(needed(*args, **kwargs))
        except (TypeError, ValueError):   # bad arguments: the function itself says what is wrong
            compiles = False
        if not compiles:
            return function(*args, **kwargs)
        notices.compile_notice(COMPILE_NOTE)
        start = time.perf_counter()
        result = function(*args, **kwargs)
        notices.compile_notice(f"kernels compiled in {time.perf_counter() - start:.0f} s")
        return result
    return wrapper
