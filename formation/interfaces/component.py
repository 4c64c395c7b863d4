"""The base of every plug-in: declared parameters stored verbatim, and the kernels hook
(:mod:`formation.interfaces`)."""

from __future__ import annotations

from typing import Any, ClassVar, Mapping

import numpy as np

from formation.params import Param, bind_params

Params = Mapping[str, np.ndarray]
"""Per-candidate values of a component's tunable parameters, each ``(B,)``."""


class Component:
    """Base of every plug-in: declared parameters, stored verbatim.

    Subclasses set ``params`` and never override ``__init__`` without calling
    it. ``get_params()`` returns the keyword arguments needed to rebuild an
    identical instance (so scenarios round-trip to YAML).
    """

    name: ClassVar[str] = ""
    params: ClassVar[tuple[Param, ...]] = ()

    def __init__(self, **kwargs: Any):
        declared = [p for p in self.params if p.role != "gain"]
        values = bind_params(self.display_name(), declared, kwargs)
        for key, value in values.items():
            setattr(self, key, value)
        self.validate()

    @classmethod
    def display_name(cls) -> str:
        return cls.name or cls.__name__

    def validate(self) -> None:
        """Check relations between parameters; raise ``ValueError`` naming them."""

    def check_dimensions(self, agents: int, dim: int) -> None:
        """Check per-agent or per-axis parameters against the scenario's size.

        Raise ``ValueError("param_name: expected ...")``; the default checks
        nothing.
        """

    def get_params(self) -> dict[str, Any]:
        return {p.name: getattr(self, p.name) for p in self.params if p.role != "gain"}

    @classmethod
    def tunable_params(cls) -> tuple[Param, ...]:
        return tuple(p for p in cls.params if p.role == "tunable")

    @classmethod
    def gain_params(cls) -> tuple[Param, ...]:
        return tuple(p for p in cls.params if p.role == "gain")

    def tunable_values(self, params: Params, batch: int) -> dict[str, np.ndarray]:
        """Every tunable parameter per candidate, as the engine passes them.

        Parameters
        ----------
        params : mapping of str to ndarray (B,)
            Per-candidate values (a design's); a tunable missing from it takes
            the attribute's value, the scenario's.
        batch : int
            ``B``.

        Returns
        -------
        dict of str to ndarray, each shape (B,)
        """
        return {p.name: (np.asarray(params[p.name], dtype=np.float64) if p.name in params
                         else np.full(batch, float(getattr(self, p.name))))
                for p in self.tunable_params()}

    def init_state(self, batch: int) -> dict[str, np.ndarray]:
        """Per-candidate state arrays, each with leading dimension ``batch``."""
        return {}

    #: the compiled kernels of this class (a ``*Kernels`` description of
    #: :mod:`formation.kernels`), or ``None``: the model then runs on numpy
    kernels: ClassVar[Any] = None

    def kernel_pack(self, layout) -> Any:
        """The static numbers and per-candidate sizes the kernels read.

        Parameters
        ----------
        layout : formation.kernels.Layout
            The model's agents, dimension, obstacles and time step.

        Returns
        -------
        formation.kernels.Packed
            Raise :class:`formation.kernels.NoKernel` for an option the
            kernels do not cover. The default packs nothing.
        """
        from formation.kernels import Packed

        return Packed()

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.get_params().items())
        return f"{type(self).__name__}({args})"
