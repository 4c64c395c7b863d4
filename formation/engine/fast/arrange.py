"""What a composition's step loop writes out and what it loops over at run time.

The generated loop (:mod:`formation.engine.fast.generate`) is fastest when the
layout's sizes are literals: LLVM unrolls the loops over agents and over
obstacles, and the source holds one block per obstacle. Its compile time
then grows with the counts (148 s for 50 obstacles, where one took 21 s).
:func:`arrange` decides, per composition, what stays literal:

* up to :data:`UNROLL_OBSTACLES` obstacles, each obstacle is a block of its
  own (today's loop, the paper's step cost); beyond it every obstacle runs
  in a *group*: the obstacles of one kind whose packed numbers have the same
  length, measured by one loop body over their stacked numbers, the count
  and the obstacles' places in the scenario read at run time. The source
  then depends on the kinds, not on how many of each;
* up to :data:`UNROLL_AGENTS` agents the agent count is a literal of the
  loop's array shapes; beyond it the loop reads it from the frame, so one
  compile serves every larger swarm of the composition.

Both thresholds are measured (``benchmarks/compile_growth.py``; README,
"Performance"). The numbers are the same either way: a group writes each
obstacle's measurements at its place in the scenario and the loop reduces
them (the clearance, the leader's nearest obstacle) in the scenario's order.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from formation.kernels import Layout
from formation.engine.fast.compose import Slot

#: ``ipar``, the loop's integers: the steps, whether a settling cap is set, numpy's power loop,
#: the step loop's address, the obstacle count; then :meth:`Arrangement.table`
I_STEPS, I_HAS_CAP, I_POW_LOOP, I_STEP_LOOP, I_OBSTACLES = 0, 1, 2, 3, 4
N_I = 5

#: the most obstacles written out one block each; beyond, obstacles run in groups.
#: Measured on the paper's composition (benchmarks/compile_growth.py, empty caches, CPU
#: time of a first result on the shared 2-core machine): written out, 25.7 / 31.5 / 42.8 s
#: for 1 / 4 / 10 obstacles (about 1.9 s per obstacle); in groups 24-29 s for 1 to 200.
#: The step costs 6 % more in a group at 4 obstacles (792 against 745 ns per candidate-step)
#: and about 13 % more at one: a handful stays written out, and no count costs more than
#: 1.25x a single obstacle's first compile
UNROLL_OBSTACLES = 4
#: the most agents written into the loop's array shapes; beyond, the count is read at run
#: time. Literal shapes make the paper's 4-agent step 205 ns instead of 305 (README,
#: "Performance"); at 16 and 64 agents they neither cost compile time (24-26 s CPU either
#: way) nor save step time measurably, so beyond 16 one loop serves every agent count
UNROLL_AGENTS = 16


@dataclass(frozen=True)
class ObstacleGroup:
    """Obstacles of one kind and packed layout, measured by one loop body.

    Attributes
    ----------
    first : int
        The column (index in :attr:`Arrangement.slots`) of its first member;
        its members' columns follow.
    places : tuple of int
        Each member's index among the model's obstacles, ascending.
    shape : tuple
        What the generated body depends on: the kernels' signature and the
        lengths of a member's packed numbers and tunables.
    """

    first: int
    places: tuple[int, ...]
    shape: tuple


@dataclass(frozen=True)
class Arrangement:
    """A composition's slots in the order of the loop's columns, and what runs in loops.

    Attributes
    ----------
    slots : list of Slot
        Column order: the slots written out (:attr:`fixed` of them, in the
        scenario's order), then each group's members.
    fixed : int
        The columns the source names one by one (``D3``, ``T3``, ...).
    groups : tuple of ObstacleGroup
        Empty when every obstacle is written out.
    layout : Layout
    literal_agents : bool
        Whether the agent count is a literal of the loop's shapes.
    """

    slots: list
    fixed: int
    groups: tuple[ObstacleGroup, ...]
    layout: Layout
    literal_agents: bool

    @property
    def looped(self) -> bool:
        """Whether the obstacles run in groups (their count read at run time)."""
        return bool(self.groups)

    def key(self) -> tuple:
        """Everything the generated source depends on, besides the step order."""
        layout = self.layout
        return (tuple(s.signature() for s in self.slots[:self.fixed]),
                tuple(g.shape for g in self.groups), layout.dim,
                layout.agents if self.literal_agents else None,
                None if self.looped else layout.obstacles)

    def table(self) -> np.ndarray:
        """(2 G + O_looped,) int64, the groups at run time: each group's first column and
        member count, then every grouped member's place among the obstacles, in column
        order (the step loop reads it after the fixed part of ``ipar``)."""
        heads = [n for g in self.groups for n in (g.first, len(g.places))]
        places = [p for g in self.groups for p in g.places]
        return np.array(heads + places, dtype=np.int64)


def place_of(slot: Slot) -> int:
    """An obstacle slot's index among the model's obstacles (its key ``obstacles[i]``)."""
    return int(slot.key[len("obstacles["):-1])


def _shapes(obstacles: list[Slot]) -> list[tuple]:
    """Each obstacle slot's group key: its kernels' signature, the lengths of its packed
    numbers and of its tunables (the first two of a class's: its own declarations, found once
    per class, so that 10 000 obstacles arrange in milliseconds)."""
    of_class: dict[type, tuple] = {}
    keys = []
    for slot in obstacles:
        cls = type(slot.component)
        if cls not in of_class:
            of_class[cls] = (slot.signature(), len(slot.component.tunable_params()))
        signature, tunables = of_class[cls]
        keys.append((signature, len(slot.packed.data), tunables))
    return keys


def arrange(slots: list[Slot], layout: Layout, unroll_obstacles: int | None = None,
            unroll_agents: int | None = None) -> Arrangement:
    """The arrangement of ``slots`` (from :func:`~formation.engine.fast.compose.compose`, or an
    arrangement's own slots: arranging again gives the same) for ``layout``.

    Parameters
    ----------
    slots : list of Slot
    layout : Layout
    unroll_obstacles, unroll_agents : int, optional
        The thresholds (default :data:`UNROLL_OBSTACLES`, :data:`UNROLL_AGENTS`).
    """
    unroll_obstacles = UNROLL_OBSTACLES if unroll_obstacles is None else unroll_obstacles
    unroll_agents = UNROLL_AGENTS if unroll_agents is None else unroll_agents
    literal_agents = layout.agents <= unroll_agents
    obstacles = [s for s in slots if s.role == "obstacle"]
    if len(obstacles) <= unroll_obstacles:
        return Arrangement(list(slots), len(slots), (), layout, literal_agents)
    fixed = [s for s in slots if s.role != "obstacle"]
    by_shape: dict[tuple, list[Slot]] = {}
    obstacles.sort(key=place_of)
    for slot, shape in zip(obstacles, _shapes(obstacles)):
        by_shape.setdefault(shape, []).append(slot)
    ordered, groups = list(fixed), []
    for shape, members in by_shape.items():
        groups.append(ObstacleGroup(len(ordered), tuple(place_of(s) for s in members), shape))
        ordered += members
    return Arrangement(ordered, len(fixed), tuple(groups), layout, literal_agents)
