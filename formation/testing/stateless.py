"""Pure, batched methods: no mutation, read-only inputs, determinism, batch equals one-by-one.

:meth:`StatelessChecks.stateless` drives a method that takes a
:class:`~formation.interfaces.StepContext` (terms, failure checks);
:meth:`StatelessChecks.pure` one that takes plain arrays (dynamics, limits,
obstacles). Each call is made three ways: on fresh inputs (then compared with
copies), on read-only inputs (an in-place write raises), and candidate by
candidate (rows must equal the batched result exactly).
"""

from __future__ import annotations

import numpy as np

from formation.interfaces import StatefulTerm
from formation.testing.arrays import copy_tree, freeze_tree, frozen, pairs, slice_tree, walk_pairs
from formation.testing.config import AGENTS, BATCH, CTX_CACHED
from formation.testing.contexts import clone_ctx, make_context, slice_ctx, snapshot_ctx

NEVER_WRITE = "a component must never write into the arrays it is given"


class StatelessChecks:
    """Mixin of :class:`~formation.testing.checker.Checker`: context-based and array methods."""

    # -- context-based methods ------------------------------------------------------
    def stateless(self, method: str, stage: str, dim: int, obstacles: int, extra, validate):
        """Call ``method(ctx, *extra)`` cold and frozen, check it, then candidate by candidate."""
        ctx = make_context(self.rng, dim=dim, obstacles=obstacles, stage=stage)
        snapshot = snapshot_ctx(ctx)
        extra_copy = copy_tree(extra)
        out = self.call(method, ctx, *extra)
        validate(out, ctx)
        self.no_mutation(method, ctx, snapshot, extra, extra_copy)
        self.passed(f"{method}: shapes, dtype, finite, no mutation")
        frozen_ctx = clone_ctx(snapshot, warm=True)
        again = self.call(method, frozen_ctx, *freeze_tree(copy_tree(extra_copy)))
        self.expect_deterministic(method, out, again)
        self.passed(f"{method}: read-only inputs, deterministic")
        for b in range(ctx.batch):
            alone = self.call(method, slice_ctx(snapshot, b), *slice_tree(extra_copy, b))
            for whole, single, what in pairs(out, alone):
                self.expect_same(whole[b:b + 1], single, method, what, b)
        self.passed(f"{method}: batch equals one-by-one")
        return out

    def expect_deterministic(self, method: str, out, again) -> None:
        for a, b, what in pairs(out, again):
            if not np.array_equal(a, b, equal_nan=True):
                raise self.fail(f"{self.name}.{method} {what} changed between two calls on the same "
                                "input (the second with read-only inputs); it must be a pure function "
                                "of its arguments")

    def no_mutation(self, method, ctx, snapshot, extra, extra_copy):
        """Every context field, shared cache and extra argument equals its copy after the call."""
        for key, before in snapshot.items():
            after = ctx.__dict__.get(key)
            if isinstance(before, np.ndarray) and not np.array_equal(before, after, equal_nan=True):
                raise self.fail(f"{self.name}.{method} mutated its input ctx.{key}; {NEVER_WRITE}")
        fresh = clone_ctx(snapshot)
        for key in CTX_CACHED:
            if key in ctx.__dict__:
                expected = getattr(fresh, key)
                if not np.array_equal(ctx.__dict__[key], expected, equal_nan=True):
                    raise self.fail(f"{self.name}.{method} mutated the shared ctx.{key} (computed once "
                                    "and read by every term and check); never write into it")
        for what, before, after in walk_pairs(extra_copy, extra):
            if not np.array_equal(before, after, equal_nan=True):
                raise self.fail(f"{self.name}.{method} mutated its input {what}; {NEVER_WRITE}")

    def check_terms(self, dim, obstacles):
        """``acceleration(ctx, params)``: (B, A, D) float64, finite (a stateful term: over a run)."""
        if issubclass(self.cls, StatefulTerm):
            self.check_stateful_terms(dim, obstacles)
            return

        def validate(out, ctx):
            self.expect_array(out, "acceleration", "", (BATCH, AGENTS, dim), "(B, A, D)")

        self.stateless("acceleration", "control", dim, obstacles, (self.param_arrays(),), validate)

    def check_checks(self, dim, obstacles):
        """``failed(ctx)``: (B,) bool."""
        def validate(out, ctx):
            self.expect_array(out, "failed", "", (BATCH,), "(B,)", dtype="bool")

        self.stateless("failed", "observe", dim, obstacles, (), validate)

    # -- array-in, array-out methods --------------------------------------------------
    def pure(self, method: str, args: tuple, outputs: int, labels: tuple = (), tail: tuple = ()):
        """Call an array-in, array-out method: no mutation, read-only, batch == one-by-one.

        ``args`` are (B, ...) arrays; ``tail`` follows them: scalars (``t``, ``dt``) and
        per-candidate mappings (``params``), sliced with the batch.
        """
        copies = [a.copy() for a in args]
        tail_copy = copy_tree(tail)
        out = self.call(method, *args, *tail)
        if outputs > 1 and (not isinstance(out, tuple) or len(out) != outputs):
            raise self.fail(f"{self.name}.{method} must return a tuple of {outputs} arrays, got "
                            f"{type(out).__name__}")
        for i, (a, c) in enumerate(zip(args, copies)):
            if not np.array_equal(a, c, equal_nan=True):
                what = labels[i] if i < len(labels) else f"argument {i}"
                raise self.fail(f"{self.name}.{method} mutated its input {what}; {NEVER_WRITE}")
        for what, before, after in walk_pairs(tail_copy, tail):
            if not np.array_equal(before, after, equal_nan=True):
                raise self.fail(f"{self.name}.{method} mutated its input {what}; {NEVER_WRITE}")
        again = self.call(method, *[frozen(c) for c in copies],
                          *freeze_tree(copy_tree(tail_copy)))
        self.expect_deterministic(method, out, again)
        for b in range(copies[0].shape[0]):
            alone = self.call(method, *[c[b:b + 1] for c in copies], *slice_tree(tail_copy, b))
            for whole, single, what in pairs(out, alone):
                self.expect_same(np.asarray(whole)[b:b + 1], single, method, what, b)
        return out
