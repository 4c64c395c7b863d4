"""The compiled backend: one generated numba loop per scenario composition.

:class:`formation.engine.backends.CompiledBackend` runs here;
:func:`formation.engine.backends.choose` picks it when :func:`supports` says every
component of the model has kernels (the contract of :mod:`formation.kernels`),
unless asked for ``numpy`` (or the environment variable
``FORMATION_ENGINE=numpy`` says so). Results are the numpy backend's, bit
for bit, wherever the components' kernels follow their numpy methods'
arithmetic (the built-ins do; the conformance kit checks it).

Layout
------
``compose``       a model -> slots: every component with its kernels and packed numbers
                  (through the public contract; this package names no plug-in)
``arrange``       what a composition's loop writes out (small counts: literals, one
                  block per obstacle) and what it loops over at run time (beyond the
                  thresholds: obstacles in one loop per kind, the agent count)
``generate``      a composition -> the source of its step loop (``splice`` pastes its
                  phases into it; ``context`` writes the obstacle measurements,
                  ``driver_source`` one candidate's run and the batch driver)
``loopfile``      that source written to a content-addressed file in the user's cache,
                  imported; the lock of a first compile
``atomics``       what every generated loop imports: options, the atomic counter, helpers
``drivers``       a batch through the generated drivers; :func:`run`, :func:`warmup`
``frame``         how the driver hands a candidate's arrays to the step loop
``aside``         a first compile's step loop, built in a second process meanwhile
``raised``        a kernel that raised: numba's reports from the step loop, the component
``compile_note``  tells :mod:`formation.notices` when a first run compiles a loop

Design
------
* Generated, not switched: the loop of a composition calls each of its
  components' kernels directly, in the scenario's order (no kind codes, no
  function pointers: an indirect call per agent per term would cost more
  than the step). Only what the scenario uses is compiled, so a first
  compile takes seconds, and a third party's kernel costs what a built-in's
  does.
* Cached: the generated file's name covers the composition, the source of
  every module compiled into it and numba's, numpy's and Python's versions,
  and numba's disk cache keys the compiled drivers on that file; a later
  process loads them in well under a second. A file lock serialises first
  compiles across processes.
* Every kernel is inlined into the step loop, which runs without numba's
  reference counting (a call passing a dozen arrays costs 30-40 ns, a
  step about 300 ns). The step loop is compiled apart from the driver that
  calls it once per candidate, so that a first compile builds both at once
  in two processes.
* Candidates are simulated independently, each from its first step to its
  own stop, by one thread or by ``threads`` workers taking candidates from
  an atomic counter; results do not depend on the thread count.

Arithmetic
----------
The built-in kernels follow their numpy methods operation by operation: the
same association, sums over ``j`` in ascending order with ``j == i``
included (the ``inf`` diagonal), numpy's pairwise summation where numpy
reduces a contiguous block, ``nan``-propagating minima and maxima, numpy's
division (``error_model="numpy"``) and numpy's own power loop for
``array ** p`` (:mod:`formation.kernels.npmath`).
"""

from __future__ import annotations

from formation.engine.data import Model
from formation.kernels.jit import numba
from formation.kernels.npmath import power_loop
from formation.engine.fast import drivers as _drivers
from formation.engine.fast.compile_note import noting_compile, will_compile
from formation.engine.fast.compose import compose
from formation.engine.fast.drivers import max_threads, run_drivers, warm_drivers

run = noting_compile(_drivers.run, run_drivers)
warmup = noting_compile(_drivers.warmup, warm_drivers)

__all__ = ["supports", "unsupported", "run", "warmup", "available", "max_threads", "power_loop",
           "numba", "ready"]


def available() -> bool:
    """Whether numba is installed (the compiled backend exists at all)."""
    return numba is not None


def unsupported(model: Model) -> list[str]:
    """Why ``model`` cannot run compiled: one line per component without kernels.

    Empty when :func:`supports` is True.
    """
    if numba is None:
        return ["numba is not installed (pip install numba)"]
    return compose(model)[1]


def supports(model: Model) -> bool:
    """True when every component of ``model`` has kernels."""
    return not unsupported(model)


def ready(model: Model) -> bool:
    """Whether ``model``'s driver is compiled: in this process, or in numba's disk cache.

    False when a first run would compile it (tens of seconds), or when the
    model cannot run compiled.
    """
    if not supports(model):
        return False
    return not will_compile(warm_drivers(model))
