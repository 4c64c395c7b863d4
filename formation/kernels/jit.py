"""numba, optional, and the compile options of the step loop and its helpers.

Without numba, :func:`compiled` returns the function unchanged and the
compiled backend reports itself unavailable (every model then runs on numpy).
The generated step loops (:mod:`formation.engine.fast.loopfile`) are cached on disk
by numba, in files whose names cover every source they compile in; the
helpers here are compiled into them.
"""

from __future__ import annotations


try:  # numba is optional: without it every model runs on the numpy path
    import numba
    from numba import njit, prange
    from numba.core import cgutils, types
    from numba.extending import intrinsic
except ImportError:  # pragma: no cover - exercised only without numba
    numba = None
    prange = range
    cgutils = types = None

    def njit(*args, **kwargs):
        if len(args) == 1 and callable(args[0]) and not kwargs:
            return args[0]
        return lambda f: f

    def intrinsic(f):
        return f

__all__ = ["numba", "njit", "prange", "cgutils", "types", "intrinsic", "compiled", "DRIVER",
           "ONE_RUN", "STEP", "INLINE"]


def _no_refcount_option() -> dict:
    """``_nrt=False`` where numba knows it: helpers called every step, which never allocate,
    then skip the reference counting of their array arguments (an atomic update per array
    on entry and exit, the largest cost of a step otherwise)."""
    try:
        from numba.core.cpu import CPUTargetOptions
    except ImportError:
        return {}
    return {"_nrt": False} if hasattr(CPUTargetOptions, "_nrt") else {}


#: the step loop and helpers of scalars only (LLVM inlines those): no allocation, no
#: reference counting
STEP = {"error_model": "numpy", **_no_refcount_option()}
#: helpers of a step that take arrays, inlined into their caller at numba's level (a call
#: passing arrays costs 30-40 ns; each inlined copy costs compile time)
INLINE = {**STEP, "inline": "always"}
#: one candidate's whole run (allocates its scratch arrays)
ONE_RUN = {"error_model": "numpy"}
#: the driver: without the GIL, so that several threads run it at once
DRIVER = {"error_model": "numpy", "nogil": True}

def compiled(options: dict):
    """Decorator: ``numba.njit(**options)`` (no disk cache: these helpers are compiled into
    the generated step loops, whose files are content-addressed and cached)."""
    def decorate(function):
        return njit(**options)(function)
    return decorate
