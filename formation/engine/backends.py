"""Backends: what simulates one model's batch, the numpy loop or the compiled kernels.

A backend implements one small protocol::

    backend.unsupported(model) -> list of str     # why it cannot run the model; [] if it can
    backend.run(model, params) -> Outcome         # every candidate of params, in order

:func:`choose` picks one in the API layer (:func:`formation.simulate`, the
executors' workers), never inside the engine's loop: ``"compiled"`` when
every component of the model has a kernel, else ``"numpy"``; a name forces
one (``"compiled"`` then fails with the components that have no kernel),
and the environment variable ``FORMATION_ENGINE=numpy`` is the default
when no name is given. Given the batch, ``"auto"`` also runs numpy when
the compiled driver is not built yet and the batch is small (at most
:data:`SMALL_BATCH` candidates) on a small layout (at most
:data:`SMALL_LAYOUT_OBSTACLES` obstacles): a few simulations on numpy take
seconds, a first compile tens of seconds, and the results are the same bit
for bit. Executors (:mod:`formation.execution.executors`) split a batch
across processes and call the backend named in each job, so the two
compose: any backend on any executor.
"""

from __future__ import annotations

import os
from abc import ABC, abstractmethod
from typing import ClassVar

from formation.engine.numpy_engine import CandidateParams, Model, Outcome

NAMES = ("auto", "numpy", "compiled")
#: the largest batch ``"auto"`` runs on numpy rather than compiling the driver first
SMALL_BATCH = 16
#: the most obstacles for which ``"auto"`` runs a small batch on numpy while the compiled
#: driver is not built: the numpy engine measures obstacles one by one in Python (about
#: 0.1 ms per obstacle and step on the 2-core machine), so with more of them a first compile
#: (tens of seconds, announced) is the quicker way to a result (10 000 obstacles: seconds a
#: step on numpy)
SMALL_LAYOUT_OBSTACLES = 4
ALIASES = {"fast": "compiled"}
"""Older names, accepted on input."""


class Backend(ABC):
    """Simulates a model's batch; see the module docstring for the protocol.

    Class attributes
    ----------------
    name : str
        What :func:`choose` calls it.
    """

    name: ClassVar[str] = ""

    @abstractmethod
    def unsupported(self, model: Model) -> list[str]:
        """One line per reason this backend cannot run ``model``; empty when it can."""

    @abstractmethod
    def run(self, model: Model, params: CandidateParams) -> Outcome:
        """Every candidate of ``params`` on ``model``; results do not depend on the batch."""


class NumpyBackend(Backend):
    """The batched numpy loop of :mod:`formation.engine.numpy_engine`: runs every model, records traces."""

    name = "numpy"

    def unsupported(self, model):
        return []

    def run(self, model, params, record: bool = False):
        from formation.engine.numpy_engine import run

        return run(model, params, record=record)


class CompiledBackend(Backend):
    """The compiled kernels (:mod:`formation.engine.fast`) on ``threads`` threads (default: all)."""

    name = "compiled"

    def __init__(self, threads: int | None = None):
        self.threads = threads

    def unsupported(self, model):
        from formation.engine import fast

        return fast.unsupported(model)

    def run(self, model, params):
        from formation.engine import fast

        return fast.run(model, params, self.threads)


def choose(model: Model, name: str | None = None, threads: int | None = None,
           batch: int | None = None) -> Backend:
    """The backend for ``model``: ``name`` (``auto``, ``numpy``, ``compiled``) or the environment's.

    ``batch``, optional: how many candidates the backend will run; ``auto``
    takes numpy for at most :data:`SMALL_BATCH` of them while the compiled
    driver is not built (see the module's docstring).

    Raises
    ------
    ValueError
        An unknown name, or ``compiled`` for a model with a component that
        has no kernel (the message names them).
    """
    if name is None:
        name = "numpy" if os.environ.get("FORMATION_ENGINE", "").strip().lower() == "numpy" \
            else "auto"
    name = ALIASES.get(name, name)
    if name not in NAMES:
        raise ValueError(f"backend: expected one of {', '.join(NAMES)}, got {name!r}")
    if name == "numpy":
        return NumpyBackend()
    compiled = CompiledBackend(threads)
    problems = compiled.unsupported(model)
    if not problems:
        if (name == "auto" and batch is not None and batch <= SMALL_BATCH
                and len(model.obstacles) <= SMALL_LAYOUT_OBSTACLES):
            from formation.engine import fast

            if not fast.ready(model):
                return NumpyBackend()
        return compiled
    if name == "compiled":
        raise ValueError("the compiled backend cannot run this model: " + "; ".join(problems))
    return NumpyBackend()
