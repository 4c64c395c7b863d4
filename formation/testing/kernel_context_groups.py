"""Kernel checks of the groups whose kernels read a step context: terms, checks, schedules,
metrics.

``terms``: ``prepare`` (if any), then ``accelerate`` for each agent, on
random and crowded contexts; a stateful term's over sequences of steps, its
``state`` kept. ``checks``: ``failed`` on random, crowded and non-finite
contexts. ``schedules``: ``select`` over sequences of steps, its ``state``
kept. ``metrics``: ``start`` (if any), then ``update`` over sequences of
steps, the readings (``value``; a settling metric's ``done`` and
``partial`` too) compared after every step. The sequences (a synthetic run,
random steps) come from :func:`~formation.testing.kernel_inputs._sequences`;
what each kernel reads, from :func:`~formation.testing.kernel_inputs._reads`.
"""

from __future__ import annotations

import numpy as np

from formation.interfaces import StatefulTerm
from formation.kernels import Layout
from formation.testing.config import AGENTS, BATCH, DT
from formation.testing.contexts import make_context, make_crowded_context
from formation.testing.kernel_checker import _disagreement
from formation.testing.kernel_inputs import _FILTER, _Own, _reads, _sequences, _Workspaces, add_filter_record


class ContextKernelChecks:
    """Mixin of :class:`~formation.testing.kernel_checker.KernelCheckBase` for the groups whose
    kernels read a step context."""

    # -- terms ----------------------------------------------------------------------------
    def check_terms(self):
        if issubclass(self.cls, StatefulTerm):
            self.check_stateful_terms()
            return
        for seed, dim, obstacles, packed, work in self.packed_contexts():
            for number, variant in enumerate(("random", "crowded")):
                rng = self.rng(seed, dim, obstacles, number, 1)
                build = make_context if variant == "random" else make_crowded_context
                ctx = build(rng, dim=dim, obstacles=obstacles, stage="control")
                params = self.tunables(rng, per_candidate=True)
                expected = self.component.acceleration(ctx, params)
                owns = [_Own(packed) for _ in range(BATCH)]
                got = self.term_step(packed, work, ctx, params, owns)
                self.compare("accelerate", got, expected, "acceleration()",
                             ("candidate", "agent", "axis"), f" ({variant} context)")

    def term_step(self, packed, work, ctx, params, owns):
        """The loop's control step of a term for every candidate: ``prepare``, then
        ``accelerate`` for each agent; (B, A, D)."""
        spec, gains = self.spec, [p.name for p in self.cls.gain_params()]
        dim = ctx.positions.shape[-1]
        got = np.full((BATCH, AGENTS, dim), np.nan)
        for b in range(BATCH):
            tune, own = self.tune(params, b), owns[b]
            if "prepare" in self.functions:
                self.call("prepare", packed.data, tune,
                          *_reads(spec.prepare_reads, ctx, b, own, work, DT), writes=own.arrays)
            reads = _reads(spec.reads, ctx, b, own, work, DT)
            for i in range(AGENTS):
                out = self.vector("accelerate", self.call(
                    "accelerate", i, *[float(params[g][b]) for g in gains], packed.data, tune,
                    *reads,
                    writes=own.arrays), 3, "ax, ay, az")
                got[b, i] = out[:dim]
        return got

    def check_stateful_terms(self):
        """Both sides over sequences of control steps, the state kept (zero at the start)."""
        for packed, work, variant, steps, rng in self.sequence_runs("control", 11):
            params = self.tunables(rng, per_candidate=True)
            state = self.component.init_state(BATCH)
            owns = [_Own(packed) for _ in range(BATCH)]
            for k, ctx in enumerate(steps):
                expected = self.component.acceleration(ctx, params, state, DT)
                got = self.term_step(packed, work, ctx, params, owns)
                self.compare("prepare+accelerate", got, expected, "acceleration()",
                             ("candidate", "agent", "axis"),
                             f" ({variant}, step {k} of {len(steps)}, state kept)")

    # -- checks ------------------------------------------------------------------------------
    def check_checks(self):
        spec = self.spec
        for seed, dim, obstacles, packed, work in self.packed_contexts():
            for number, variant in enumerate(("random", "crowded", "non-finite")):
                rng = self.rng(seed, dim, obstacles, number, 6)
                if variant == "random":
                    ctx = make_context(rng, dim=dim, obstacles=obstacles)
                else:
                    ctx = make_crowded_context(rng, dim=dim, obstacles=obstacles,
                                               nonfinite=variant == "non-finite")
                if set(spec.reads) & set(_FILTER):
                    add_filter_record(ctx, rng)
                tunes = self.tunables(rng, per_candidate=False)
                with np.errstate(all="ignore"):
                    expected = self.component.failed(ctx)
                got = np.zeros(BATCH, dtype=bool)
                for b in range(BATCH):
                    own = _Own(packed)
                    got[b] = bool(self.call("failed", packed.data, self.tune(tunes, b),
                                            *_reads(spec.reads, ctx, b, own, work, DT),
                                            writes=own.arrays))
                self.compare("failed", got, expected, "failed()", ("candidate",),
                             f" ({variant} context)")

    # -- schedules ----------------------------------------------------------------------------
    def check_schedules(self):
        spec = self.spec
        for packed, work, variant, steps, rng in self.sequence_runs("schedule", 7):
            params = self.tunables(rng, per_candidate=True)
            state = self.component.init_state(BATCH)
            owns = [_Own(packed) for _ in range(BATCH)]
            for k, ctx in enumerate(steps):
                expected = np.asarray(self.component.select(ctx, params, state))
                got = np.zeros(BATCH, dtype=np.int64)
                for b in range(BATCH):
                    mode = self.call("select", packed.data, self.tune(params, b),
                                     *_reads(spec.reads, ctx, b, owns[b], work, DT),
                                     writes=owns[b].arrays)
                    got[b] = int(mode)
                self.compare("select", got, expected, "select()", ("candidate",),
                             f" ({variant}, step {k} of {len(steps)}, state kept)")

    # -- contexts and step sequences -------------------------------------------------------
    def packed_contexts(self):
        """``(seed, dim, obstacles, packed, work)`` for every seed and context shape, ``where``
        set for each (shapes the component does not pack are skipped)."""
        for seed in self.seeds:
            for dim, obstacles in self.contexts(seed):
                layout = Layout(AGENTS, dim, obstacles, DT)
                packed = self.pack(layout)
                if packed is None:
                    continue
                yield seed, dim, obstacles, packed, _Workspaces(layout)

    def sequences(self, seed, dim, obstacles, stage):
        """(variant, contexts): a synthetic run, and independent random steps."""
        return _sequences(seed, dim, obstacles, stage)

    def sequence_runs(self, stage, salt):
        """``(packed, work, variant, steps, rng)`` for every seed, context shape and sequence of
        ``stage`` (shapes the component does not pack are skipped); ``salt`` keeps each
        check's random numbers its own."""
        for seed, dim, obstacles, packed, work in self.packed_contexts():
            for number, (variant, steps) in enumerate(self.sequences(seed, dim, obstacles,
                                                                     stage)):
                yield packed, work, variant, steps, self.rng(seed, dim, obstacles, number, salt)

    # -- metrics ---------------------------------------------------------------------------
    def check_metrics(self):
        spec = self.spec
        for packed, work, variant, steps, rng in self.sequence_runs("observe", 10):
            if set(spec.reads) & set(_FILTER):
                for ctx in steps:
                    add_filter_record(ctx, rng)
            self.metric_run(packed, work, variant, steps, rng)

    def metric_run(self, packed, work, variant, steps, rng):
        """Both sides over ``steps``; after each update, the readings compared (earliest first)."""
        spec, component = self.spec, self.component
        params = self.tunables(rng, per_candidate=True)
        state = component.init_state(BATCH)
        owns = [_Own(packed) for _ in range(BATCH)]
        tunes = [self.tune(params, b) for b in range(BATCH)]
        if "start" in self.functions:
            for b in range(BATCH):
                self.call("start", packed.data, tunes[b], owns[b].state, writes=owns[b].arrays)
        readings = ("value", "done", "partial") if self.settling else ("value",)
        got = {role: np.zeros((len(steps), BATCH)) for role in readings}
        expected = {role: np.zeros((len(steps), BATCH)) for role in readings}
        for k, ctx in enumerate(steps):
            component.update(ctx, params, state, DT)
            for b in range(BATCH):
                self.call("update", packed.data, tunes[b],
                          *_reads(spec.reads, ctx, b, owns[b], work, DT), writes=owns[b].arrays)
            for role in readings:
                expected[role][k] = getattr(component, role)(state)
                got[role][k] = [self.call(role, packed.data, tunes[b], owns[b].state)
                                for b in range(BATCH)]
        if self.settling:
            # the loop reads a settling metric's value only once it is done
            done = expected["done"] != 0.0
            got["value"] = np.where(done, got["value"], np.nan)
            expected["value"] = np.where(done, expected["value"], np.nan)
            got["done"], expected["done"] = got["done"] != 0.0, done
        where_done = {"value": ", where done"} if self.settling else {}
        detail = {role: f" (update then {role}{where_done.get(role, '')}, {variant} of "
                        f"{len(steps)} steps)" for role in readings}

        def first(role):
            found = _disagreement(got[role], expected[role], self.rtol, self.atol)
            return len(steps) if found is None else int(np.argwhere(found[0])[0][0])

        chain = "+".join(r for r in ("start", "update") if r in self.functions)
        for role in sorted(readings, key=first):   # the earliest disagreement is reported
            self.compare(f"{chain}+{role}", got[role], expected[role], f"{role}()",
                         ("step", "candidate"), detail[role])
