"""numba, optional, and the decorator every kernel of the fast path is compiled with.

``kernel(options)`` is ``numba.njit(**options)`` with the disk cache on
(``cache=True``, always) and numba's division semantics (``error_model=
"numpy"``: ``x / 0`` is ``inf`` or ``nan``, never an exception). Every
kernel is a module-level function of this package: a kernel built in a
factory would miss numba's disk cache.

numba keys a cached kernel on the source of the one file that defines it,
yet a kernel's compiled code includes every kernel it calls, and here those
live in other files. So each kernel's cache is keyed on the sources of every
module that holds kernels or the codes they branch on (:data:`KERNEL_SOURCES`,
:func:`_package_stamp`): editing one recompiles every kernel rather than
loading a stale caller. If numba's cache internals ever change shape, its own
per-file key is kept.

Without numba, ``kernel`` returns the function unchanged and the package
reports itself unavailable (every model then runs on the numpy path).
"""

from __future__ import annotations

import hashlib
from pathlib import Path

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

__all__ = ["numba", "njit", "prange", "cgutils", "types", "intrinsic", "kernel", "DRIVER",
           "PARALLEL", "ONE_RUN", "STEP", "INLINE"]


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
#: the serial driver, and the parallel one
DRIVER = {"error_model": "numpy", "nogil": True}
PARALLEL = {"error_model": "numpy", "parallel": True}

_STAMP: bytes | None = None


#: the modules whose code is compiled into the kernels
KERNEL_SOURCES = ("codes.py", "drivers.py", "jit.py", "npmath.py", "kernels_*.py")


def _package_stamp() -> bytes:
    """sha256 over every module of :data:`KERNEL_SOURCES` (name and content, in name order)."""
    global _STAMP
    if _STAMP is None:
        digest = hashlib.sha256()
        here = Path(__file__).parent
        for path in sorted({p for pattern in KERNEL_SOURCES for p in here.glob(pattern)}):
            digest.update(path.name.encode() + b"\0" + path.read_bytes() + b"\0")
        _STAMP = digest.digest()
    return _STAMP


def _key_on_package(dispatcher) -> None:
    """Make ``dispatcher``'s disk cache stale whenever any module of the package changes."""
    try:
        cache_file = dispatcher._cache._cache_file
        cache_file._source_stamp = (cache_file._source_stamp, _package_stamp())
    except AttributeError:  # another numba: its own per-file key stays
        pass


def kernel(options: dict):
    """Decorator: compile with ``options`` (:data:`STEP`, :data:`ONE_RUN`, :data:`DRIVER`),
    cached on disk and keyed on the package's sources."""
    def decorate(function):
        compiled = njit(cache=True, **options)(function)
        if numba is not None:
            _key_on_package(compiled)
        return compiled
    return decorate
