"""A model as a *composition*: its components in loop order, each with its kernels.

:func:`compose` resolves every component of a model through the kernel
contract (:func:`formation.kernels.resolve`) into a :class:`Slot`, and
:func:`problems` lists what has no kernel. :func:`pack` turns a composition
and the candidates' parameters into the generated loop's arguments. Nothing
here names a plug-in: the components describe themselves.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from formation.engine.numpy_engine import ORDERS, CandidateParams, Model
from formation.kernels import (CheckKernels, DynamicsKernels, FilterKernels, Layout, LeaderKernels, LimitsKernels,
                       MetricKernels, NoKernel, ObstacleKernels, Packed, ScheduleKernels,
                       SettlingKernels, TermKernels, resolve)

#: role -> the kernel description its interface uses
DESCRIPTIONS = {
    "dynamics": DynamicsKernels, "term": TermKernels, "filter": FilterKernels,
    "schedule": ScheduleKernels,
    "leader": LeaderKernels, "obstacle": ObstacleKernels, "limits": LimitsKernels,
    "check": CheckKernels, "settling": SettlingKernels, "metric": MetricKernels,
}


@dataclass
class Slot:
    """One component in the loop.

    Attributes
    ----------
    role : str
        A key of :data:`DESCRIPTIONS`.
    label : str
        Where it sits in the scenario (``terms.obstacle``, ``checks[1]``).
    key : str
        Its key in :class:`~formation.engine.numpy_engine.CandidateParams`.
    component
    kernels
        Its kernel description.
    packed : formation.kernels.Packed
    gains : tuple of str
        A term's gain parameters, in declaration order (its kernel takes one argument each).
    """

    role: str
    label: str
    key: str
    component: object
    kernels: object = None
    packed: Packed | None = None
    gains: tuple[str, ...] = ()

    def signature(self) -> tuple:
        """What the generated source depends on: the role, kernels and what they read."""
        return (self.role, tuple(sorted(self.kernels.paths().items())), self.kernels.reads,
                getattr(self.kernels, "prepare_reads", ()))


def layout_of(model: Model) -> Layout:
    agents, dim = np.asarray(model.initial_positions).shape[-2:]
    return Layout(agents=int(agents), dim=int(dim), obstacles=len(model.obstacles),
                  dt=float(model.dt))


def _places(model: Model):
    """(role, label, params key, component) in loop order."""
    yield "dynamics", "dynamics", "dynamics", model.dynamics
    for term_id, term in model.terms.items():
        yield "term", f"terms.{term_id}", f"terms.{term_id}", term
    if getattr(model, "filter", None) is not None:
        yield "filter", "controller.filter", "filter", model.filter
    yield "schedule", "schedule", "schedule", model.schedule
    yield "leader", "leader", "leader", model.leader
    for i, obstacle in enumerate(model.obstacles):
        yield "obstacle", f"obstacles[{i}]", f"obstacles[{i}]", obstacle
    yield "limits", "limits", "limits", model.limits
    for i, check in enumerate(model.checks):
        yield "check", f"checks[{i}]", f"checks[{i}]", check
    settling = model.settling
    yield "settling", "settling", f"metrics.{settling.result_name}", settling
    for metric in model.metrics:
        yield "metric", f"metrics.{metric.result_name}", f"metrics.{metric.result_name}", metric


def _slot(role: str, label: str, key: str, component, layout: Layout) -> Slot:
    kernels, packed = resolve(component, DESCRIPTIONS[role], layout)
    gains = ()
    if role == "term":
        gains = tuple(p.name for p in component.gain_params())
        if not gains:
            raise NoKernel(f"{type(component).__qualname__} declares no gain; a term kernel "
                           f"takes at least one")
    return Slot(role, label, key, component, kernels, packed, gains)


def compose(model: Model) -> tuple[list[Slot], list[str]]:
    """Every component of ``model`` as a slot, and one line per component without a kernel."""
    layout = layout_of(model)
    slots, problems = [], []
    if model.order not in ORDERS:
        problems.append(f"order {model.order!r}")
    for role, label, key, component in _places(model):
        try:
            slots.append(_slot(role, label, key, component, layout))
        except NoKernel as exc:
            problems.append(f"{label}: {exc}")
    return slots, problems


def tune_table(slot: Slot, params: CandidateParams) -> np.ndarray:
    """(B, k): this candidate batch's values of the slot's tunable parameters."""
    names = [p.name for p in slot.component.tunable_params()]
    table = params.for_component(slot.key)
    columns = [np.asarray(table[name], dtype=np.float64) if name in table
               else np.full(params.batch, float(getattr(slot.component, name)))
               for name in names]
    if not columns:
        return np.zeros((params.batch, 0))
    return np.ascontiguousarray(np.stack(columns, axis=1), dtype=np.float64)


def gain_columns(slots: list[Slot]) -> list[int]:
    """The first row of each term's gains in :func:`gains_table`, in term order."""
    starts, row = [], 0
    for slot in slots:
        if slot.role == "term":
            starts.append(row)
            row += len(slot.gains)
    return starts


def gains_table(model: Model, slots: list[Slot], params: CandidateParams) -> np.ndarray:
    """(B, G, modes): every term's gains (one row each, terms in order) in every mode."""
    terms = [s for s in slots if s.role == "term"]
    n_modes = len(model.schedule.modes)
    gains = np.zeros((params.batch, sum(len(s.gains) for s in terms), n_modes))
    for start, slot in zip(gain_columns(slots), terms):
        term_id = slot.label.split(".", 1)[1]
        table = params.gains.get(term_id, {})
        for offset, name in enumerate(slot.gains):
            if name not in table:
                raise KeyError(f"no {name} of term {term_id!r} in the candidate parameters")
            values = np.asarray(table[name], dtype=np.float64).reshape(params.batch, -1)
            gains[:, start + offset, :] = values[:, :n_modes]
    return gains


def initial_states(model: Model, batch: int) -> tuple[np.ndarray, np.ndarray]:
    """Initial positions and velocities, (B, A, D) each."""
    def expand(values):
        values = np.asarray(values, dtype=np.float64)
        if values.ndim == 2:
            values = np.repeat(values[None], batch, axis=0)
        return np.ascontiguousarray(values, dtype=np.float64)

    positions, velocities = expand(model.initial_positions), expand(model.initial_velocities)
    if positions.shape[0] != batch or velocities.shape[0] != batch:
        raise ValueError(f"initial state holds {positions.shape[0]} candidates, the parameters "
                         f"{batch}")
    if velocities.shape != positions.shape:
        raise ValueError(f"initial velocities of shape {velocities.shape[1:]} for positions of "
                         f"shape {positions.shape[1:]} (agents, dimension)")
    return positions, velocities
