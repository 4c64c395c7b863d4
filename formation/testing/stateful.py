"""Stateful components (schedules, metrics, stateful terms): a whole synthetic run, batched,
alone and compacted.

The component's per-candidate ``state`` must behave like the engine expects:
every array leads with the batch, so removing finished candidates
(``state[key][keep]``) leaves the others' results unchanged, and each
candidate's results equal those of a run of it alone.
"""

from __future__ import annotations

import numpy as np

from formation.interfaces import SettlingMetric
from formation.testing.arrays import copy_tree, freeze_tree, pairs, slice_tree
from formation.testing.config import AGENTS, BATCH, DT
from formation.testing.contexts import clone_ctx, make_context, make_run, slice_ctx, snapshot_ctx
from formation.testing.stateless import NEVER_WRITE

KEEP = np.arange(BATCH) != 0
"""Candidates kept when the run is compacted half-way (candidate 0 removed)."""


class StatefulChecks:
    """Mixin of :class:`~formation.testing.checker.Checker` for schedules, metrics and
    stateful terms."""

    def stateful_run(self, dim, obstacles, stage, step, outputs):
        """Drive a stateful component over a run batched, one-by-one and compacted.

        ``step(ctx, params, state)`` returns the per-step outputs (tuple of
        arrays); ``outputs(out, batch)`` validates them.
        """
        run = make_run(self.rng, dim=dim, obstacles=obstacles, stage=stage)
        params = self.param_arrays()
        params_copy = copy_tree(params)
        frozen_params = freeze_tree(copy_tree(params))
        state = self.init_state(BATCH)
        singles = [self.init_state(1) for _ in range(BATCH)]
        half, compacted = len(run) // 2, None
        for k, ctx in enumerate(run):
            snapshot = snapshot_ctx(ctx)
            frozen = clone_ctx(snapshot, warm=True)
            out = step(frozen, frozen_params, state)
            outputs(out, BATCH)
            self._unchanged(snapshot, frozen)
            self._alone(k, step, out, snapshot, params_copy, singles)
            if k == half:
                compacted = {key: value[KEEP] for key, value in state.items()}
            if compacted is not None and k > half:
                self._compacted(k, step, out, snapshot, params_copy, compacted)
        self.passed(f"{self.method}: shapes over a run, batch equals one-by-one, compaction")

    def _unchanged(self, snapshot, ctx):
        for key, before in snapshot.items():
            if isinstance(before, np.ndarray) and not np.array_equal(before, ctx.__dict__[key],
                                                                      equal_nan=True):
                raise self.fail(f"{self.name} mutated its input ctx.{key}; {NEVER_WRITE}")

    def _alone(self, k, step, out, snapshot, params, singles):
        for b in range(BATCH):
            alone = step(slice_ctx(snapshot, b), slice_tree(params, b), singles[b])
            for whole, single, what in pairs(out, alone):
                self.expect_same(whole[b:b + 1], single, self.method, what, b,
                                 f" at step {k} of a synthetic run")

    def _compacted(self, k, step, out, snapshot, params, compacted):
        sub = clone_ctx(snapshot).subset(KEEP)
        got = step(sub, {n: a[KEEP] for n, a in params.items()}, compacted)
        for whole, part, what in pairs(out, got):
            if not np.array_equal(whole[KEEP], part, equal_nan=True):
                raise self.fail(f"{self.name}.{self.method} {what} changed when the batch was "
                                f"compacted (candidate 0 removed from the state arrays with "
                                f"state[key][keep], as the engine does) at step {k}; every "
                                "state array must be per-candidate along axis 0")

    def init_state(self, batch):
        """``init_state(batch)``: a dict of writable arrays, each leading with ``batch``."""
        state = self.call("init_state", batch)
        if not isinstance(state, dict):
            raise self.fail(f"{self.name}.init_state({batch}) returned {type(state).__name__}, "
                            "expected a dict of arrays")
        for key, value in state.items():
            if not isinstance(value, np.ndarray) or value.ndim == 0 or value.shape[0] != batch:
                raise self.fail(f"{self.name}.init_state({batch})[{key!r}] has shape "
                                f"{np.shape(value)}; every state array must lead with the batch "
                                f"({batch},...) so the engine can compact it")
            if not value.flags.writeable:
                raise self.fail(f"{self.name}.init_state({batch})[{key!r}] is read-only; state is "
                                "updated in place")
        return state

    # -- schedules ---------------------------------------------------------------------
    def check_schedules(self, dim, obstacles):
        """``select(ctx, params, state)``: (B,) integers in ``range(len(modes))``."""
        self.method = "select"
        n_modes = len(self.cls.modes)

        def step(ctx, params, state):
            return self.call("select", ctx, params, state)

        def outputs(out, batch):
            self.expect_array(out, "select", "", (batch,), "(B,)", dtype="int")
            if np.any((out < 0) | (out >= n_modes)):
                raise self.fail(f"{self.name}.select returned mode {out.tolist()} outside "
                                f"range(len(modes)) = range({n_modes})")

        self.stateful_run(dim, obstacles, "schedule", step, outputs)

    # -- stateful terms ------------------------------------------------------------------
    def check_stateful_terms(self, dim, obstacles):
        """``acceleration(ctx, params, state, dt)``: (B, A, D) float64, finite, over a run."""
        self.method = "acceleration"

        def step(ctx, params, state):
            return self.call("acceleration", ctx, params, state, DT)

        def outputs(out, batch):
            self.expect_array(out, "acceleration", "", (batch, AGENTS, dim), "(B, A, D)")

        self.stateful_run(dim, obstacles, "control", step, outputs)

    # -- metrics -------------------------------------------------------------------------
    def check_metrics(self, dim, obstacles):
        """``update`` returns None; ``value`` (B,) float64, ``done`` (B,) bool; settling extras."""
        self.method = "update"
        settling = issubclass(self.cls, SettlingMetric)
        partial = settling and hasattr(self.instance, "partial")
        self.stateful_run(dim, obstacles, "observe", self._metric_step(partial),
                          self._metric_outputs(partial))
        if settling:
            ctx = make_context(self.rng, dim=dim, obstacles=obstacles)
            args = (ctx.positions, ctx.velocities, ctx.leader_position, ctx.leader_velocity)
            error = self.pure("error", args, 1, ("positions", "velocities", "leader_position",
                                                 "leader_velocity"))
            self.expect_array(error, "error", "", (BATCH,), "(B,)")
            self.passed("error: shape, finite")

    def _metric_step(self, partial):
        def step(ctx, params, state):
            result = self.call("update", ctx, params, state, DT)
            if result is not None:
                raise self.fail(f"{self.name}.update returned {result!r}; it updates state in place "
                                "and returns None")
            out = (self.call("value", state), self.call("done", state))
            if partial:
                out += (self.call("partial", state),)
            return out
        return step

    def _metric_outputs(self, partial):
        previous = []

        def outputs(out, batch):
            value, done = out[:2]
            self.expect_array(value, "value", "", (batch,), "(B,)", finite=False)
            self.expect_array(done, "done", "", (batch,), "(B,)", dtype="bool")
            if not partial:
                return
            so_far = self.expect_array(out[2], "partial", "", (batch,), "(B,)")
            if previous and np.any(so_far < previous[-1]):
                raise self.fail(f"{self.name}.partial decreased during a run ({previous[-1].tolist()} "
                                f"-> {so_far.tolist()}); the settling time so far never decreases")
            previous.append(so_far.copy())
        return outputs
