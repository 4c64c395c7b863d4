"""Compiled fast path of the engine: one numba loop per candidate.

:class:`formation.backends.CompiledBackend` runs here;
:func:`formation.backends.choose` picks it when :func:`supports` says every
component of the model has a kernel, unless asked for ``numpy`` (or the
environment variable ``FORMATION_ENGINE=numpy`` says so). Results are the
numpy path's, bit for bit (see *Arithmetic*).

Layout
------
``jit``              numba (optional) and the ``kernel`` decorator: ``njit(cache=True)``,
                     each kernel's disk cache keyed on the sources of all kernel modules
``codes``            kind codes and the slots of the packed scalars
``adapters``         each built-in class -> its kind code and static numbers; what has none
``packing``          a model and its candidate parameters -> the kernels' arrays
``npmath``           numpy's arithmetic: nan-propagating min/max, pairwise summation,
                     numpy's own power loop
``kernels_context``  leader state, obstacle measurements, closest pair; the gain schedule
``kernels_terms``    every built-in term, their sum, the acceleration clip
``kernels_dynamics`` the double integrator and the speed limit
``kernels_checks``   failure checks
``kernels_metrics``  settling metrics and every other metric, streamed
``kernels_loop``     one candidate's step loop, in either step order
``drivers``          the serial and parallel loops over candidates; :func:`run`, :func:`warmup`
``compile_note``     tells :mod:`formation.notices` when a first run compiles the kernels

Design
------
* Every kernel is defined once, at module level, with ``cache=True``
  (:func:`formation.fast.jit.kernel`): compiled code goes to numba's disk
  cache and later processes load it in well under a second instead of
  recompiling. A kernel built in a factory would miss the cache. The cache
  is keyed on the sources of all kernel modules, since a kernel's compiled
  code includes the kernels it calls (in other files).
* Components are *described*, not compiled: an adapter per built-in class
  (the ``*_ADAPTERS`` tables, keyed on the exact class) packs its kind and
  static parameters into small float64/int64 arrays, and the kernels branch
  on those runtime codes. A subclass or a third party's plug-in has no
  adapter, so :func:`supports` is False and the numpy path runs it.
* Every argument is a C-contiguous float64 or int64 array of fixed ndim, so
  each kernel has exactly one compiled signature.
* Candidates are simulated independently, each from its first step to its
  own stop (no compaction needed), by one thread or by ``threads`` workers
  taking candidates from an atomic counter; which thread runs a candidate
  never changes its numbers, so results are bit-identical for any thread count.

Arithmetic
----------
The kernels follow ``formation/engine.py`` and the plug-ins operation by
operation: the same association, sums over ``j`` in ascending order with
``j == i`` included (the ``inf`` diagonal), numpy's pairwise summation where
numpy reduces a contiguous block, ``nan``-propagating minima and maxima, and
numpy's division semantics (``error_model="numpy"``: ``x / 0`` is ``inf`` or
``nan``, never an exception). ``array ** p`` in numpy runs numpy's own power
loop (on AVX-512 machines a SIMD pow that differs from the C library's in the
last bit for a few percent of arguments, enough to change a long chaotic
run), so the obstacle term calls that very loop (:func:`power_loop`) and
falls back to the C library's pow only if the loop cannot be found and
verified.

Speed
-----
About 0.35 us per candidate-step on one core for the paper's four agents
(benchmarks/performance.py: about 2x a plain compiled loop of the paper's
model, whose obstacle term needs no call of numpy's pow). What matters: the
step loop is compiled without reference counting and every helper it calls
per step is inlined into it (a call passing a dozen arrays costs 30-40 ns),
and the per-agent sums are kept in local variables, not written to and read
back from small arrays. The price is compile time: about 40 s into an empty
cache, well under a second from a filled one.
"""

from __future__ import annotations

from ..engine import Model
from .adapters import problems as _problems
from . import drivers as _drivers
from .compile_note import noting_compile, run_drivers
from .drivers import max_threads
from .jit import numba
from .npmath import power_loop

run = noting_compile(_drivers.run, run_drivers)
warmup = noting_compile(_drivers.warmup)

__all__ = ["supports", "unsupported", "run", "warmup", "available", "max_threads", "power_loop"]


def available() -> bool:
    """Whether numba is installed (the fast path exists at all)."""
    return numba is not None


def unsupported(model: Model) -> list[str]:
    """Why ``model`` cannot run on the fast path: one line per component without a kernel.

    Empty when :func:`supports` is True.
    """
    if numba is None:
        return ["numba is not installed (pip install numba)"]
    return _problems(model)


def supports(model: Model) -> bool:
    """True when every component of ``model`` is a built-in class with a kernel."""
    return not unsupported(model)
