"""The numpy engine's controller, stepped by a plant outside the engine.

:func:`formation.engine.numpy_engine.run` owns the whole loop: context,
control, observe, propagate. A plant the engine does not own (a multirotor
simulator, hardware in the loop) needs the same controller one step at a
time: give it the state at step ``k``, get the command to hold over
``[k dt, (k+1) dt)``, and let the engine's own checks and metrics judge the
flown states. :class:`ControllerStepper` is that API. It drives the numpy
engine's own step pieces (``_Run.context``, ``control``, ``observe``), so
the terms, schedule, filter, limits, checks and metrics are the numpy
engine's, in the scenario's step order, with the same early stop and
compaction; only the propagation is the caller's.

Stepped with the scenario's own dynamics (:meth:`ControllerStepper.point_mass`),
the stepper gives exactly :func:`~formation.engine.numpy_engine.run`'s
outcome (tested).

Step orders, seen from the plant
--------------------------------
``standard``
    ``command(k, r_k, v_k)`` computes ``u_k`` from the state at ``k`` and
    observes that state.
``paper``
    ``command(0, r_0, v_0)`` is ``u_0 = 0``; ``command(k+1, r_{k+1},
    v_{k+1})`` computes ``u_{k+1}`` and then observes the state at ``k``
    with the mode just chosen, as the engine does.
"""

from __future__ import annotations

import numpy as np

from formation.engine.data import CandidateParams, Model, Outcome, check_trace_size
from formation.engine.numpy_engine import _assemble, _Blame, _Run
from formation.errors import FormationError
from formation.interfaces import StepContext


class ControllerStepper:
    """The scenario's formation controller and its bookkeeping, one step at a time.

    Parameters
    ----------
    model : Model
        The built closed loop (its ``dynamics`` is used only by :meth:`point_mass`).
    params : CandidateParams
        Per-candidate tunables and gains, batch ``B``.
    record : bool
        Keep every observed step (for :attr:`Outcome.traces`).

    Attributes
    ----------
    alive : ndarray of int, shape (B_alive,)
        The candidates still running, in the row order :meth:`command` expects
        and returns.
    kept : ndarray of bool, shape (B_rows,)
        After a :meth:`command` call: which of the rows passed in still run
        (the plant drops the others).
    """

    def __init__(self, model: Model, params: CandidateParams, record: bool = False):
        if record:
            check_trace_size(model, params.batch)
        self.model = model
        self._params = params
        self._blame = _Blame()
        self._run = self._guard(_Run, model, params, record, self._blame)
        self._pending: StepContext | None = None
        self._next_step = 0
        self._at_horizon = False
        self.kept = np.ones(params.batch, dtype=bool)

    @property
    def alive(self) -> np.ndarray:
        return self._run.alive

    @property
    def done(self) -> bool:
        """Every candidate has finished (failed, settled, capped or reached the horizon)."""
        return self._at_horizon or len(self._run.alive) == 0

    @property
    def initial_state(self) -> tuple[np.ndarray, np.ndarray]:
        """The scenario's initial positions and velocities, each (B, A, D)."""
        return self._run.positions.copy(), self._run.velocities.copy()

    def command(self, step: int, positions: np.ndarray, velocities: np.ndarray) -> np.ndarray:
        """The limited command to hold from step ``step`` to ``step + 1``.

        Parameters
        ----------
        step : int
            0, 1, 2, ... in turn.
        positions, velocities : ndarray, shape (B_alive, A, D)
            The plant's state at ``step`` for the rows of :attr:`alive`.

        Returns
        -------
        ndarray, shape (B_kept, A, D)
            The command of the candidates still running after this step's
            observation (rows of the new :attr:`alive`; :attr:`kept` says
            which input rows they are).
        """
        if self.done:
            raise RuntimeError("the stepper has finished: every candidate is done")
        if step != self._next_step:
            raise ValueError(f"step {step} out of turn: expected {self._next_step}")
        self._next_step += 1
        positions = np.ascontiguousarray(positions, dtype=np.float64)
        velocities = np.ascontiguousarray(velocities, dtype=np.float64)
        if self.model.order == "paper":
            return self._guard(self._paper_command, step, positions, velocities)
        return self._guard(self._standard_command, step, positions, velocities)

    def point_mass(self, positions: np.ndarray, velocities: np.ndarray,
                   acceleration: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The scenario's own dynamics over one step (the engine's plant), each (B_alive, A, D)."""
        return self._guard(self._run.propagate, positions, velocities, acceleration)

    def outcome(self) -> Outcome:
        """The outcome of every candidate (call once :attr:`done`, or to stop early).

        Candidates still running end unsettled with their metrics as they stand, as at
        the horizon.
        """
        run = self._run
        if not self._at_horizon:
            self._guard(run.finish_at_horizon)
            self._at_horizon = True
        traces = _assemble(self.model, run.record, self._params) if run.record is not None else None
        return Outcome(run.final_metrics, run.settled, run.failure, run.steps, run.partial, traces)

    # -- the two orders ----------------------------------------------------------------------
    def _paper_command(self, step, positions, velocities) -> np.ndarray:
        run = self._run
        nxt = run.context(step, positions, velocities)
        if step == 0:
            _hold_zero(nxt, self.model.filter is not None)
            self._pending = nxt
            self.kept = np.ones(len(run.alive), dtype=bool)
            return nxt.acceleration.copy()
        run.control(nxt)
        observed = self._pending
        observed.mode = nxt.mode
        self._pending = self._observe(observed, nxt)
        return self._pending.acceleration.copy()

    def _standard_command(self, step, positions, velocities) -> np.ndarray:
        run = self._run
        ctx = run.context(step, positions, velocities)
        run.control(ctx)
        kept = self._observe(ctx, ctx)
        return kept.acceleration.copy()

    def _observe(self, observed: StepContext, current: StepContext) -> StepContext:
        """Checks and metrics on ``observed``; compacts; ``current`` restricted to the survivors."""
        run = self._run
        finished = run.observe(observed)
        self.kept = ~finished
        if finished.any():
            run.compact(self.kept)
            current = current.subset(self.kept)
        if observed.step + 1 >= self.model.steps:
            self._guard(run.finish_at_horizon)
            self._at_horizon = True
        return current

    def _guard(self, function, *args):
        """Call ``function``; a plug-in's exception becomes the engine's ``PluginFailure``."""
        try:
            return function(*args)
        except FormationError:
            raise
        except Exception as exc:
            failure = self._blame.failure(exc)
            if failure is None:
                raise
            raise failure from exc


def _hold_zero(ctx: StepContext, filtered: bool) -> None:
    """The paper order's first command: ``u_0 = 0``, unsaturated, not filtered."""
    shape = ctx.positions.shape
    ctx.acceleration = np.zeros(shape)
    ctx.saturated = np.zeros(shape[:2], dtype=bool)
    if filtered:
        ctx.filter_active = np.zeros(shape[:2], dtype=bool)
        ctx.filter_change = np.zeros(shape[:2])
        ctx.filter_infeasibility = np.zeros(shape[:2])
        ctx.barrier = np.full(shape[0], np.nan)


def closed_loop(model: Model, params: CandidateParams, plant=None, record: bool = False) -> Outcome:
    """Run the stepper against ``plant`` until every candidate is done.

    Parameters
    ----------
    model : Model
    params : CandidateParams
    plant : callable, optional
        ``plant(positions, velocities, acceleration, kept) -> (positions, velocities)``,
        arrays (B_alive, A, D): the state one ``dt`` later with ``acceleration`` held;
        ``kept`` (B_rows,) bool says which rows of the previous call still run.
        Default: the scenario's own dynamics (then the outcome is exactly
        :func:`formation.engine.numpy_engine.run`'s).
    record : bool

    Returns
    -------
    Outcome
    """
    stepper = ControllerStepper(model, params, record)
    if plant is None:
        def plant(r, v, u, kept):
            return stepper.point_mass(r, v, u)
    positions, velocities = stepper.initial_state
    step = 0
    while not stepper.done:
        acceleration = stepper.command(step, positions, velocities)
        if stepper.done:
            break
        keep = stepper.kept
        positions, velocities = plant(positions[keep], velocities[keep], acceleration, keep)
        step += 1
    return stepper.outcome()
