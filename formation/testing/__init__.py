"""The conformance kit: the suite every plug-in passes, built-in or third-party.

A plug-in author calls it from their own tests::

    import formation.testing

    def test_my_term_conforms():
        formation.testing.check_plugin(MyTerm, params={"reach": 12.0})

    def test_everything_installed_conforms():
        formation.testing.check_registered()      # every installed plug-in but the optimisers
        formation.testing.check_registered("optimisers", "my-optimiser")

The toolkit's own ``tests/test_conformance.py`` runs exactly the same checks
on every registered plug-in, so what passes here is what the engine relies
on. Every check raises :class:`AssertionError` with a message that says which
method broke which rule, with the shapes involved and the configuration being
checked, e.g. ``MyTerm.acceleration returned shape (3, 4) but the contract is
(B, A, D) = (3, 4, 2) [params={}, D=2, O=1]`` or ``MyTerm.acceleration
mutated its input ctx.velocities; a component must never write into the
arrays it is given [params={}, D=2, O=0]``.

What is checked
---------------
For every plug-in (any group):

- the class subclasses its group's interface and is concrete; ``params`` is a
  tuple of :class:`~formation.params.Param` with unique names; gains
  (``role="gain"``) only on controller terms;
- **parameters round-trip**: ``cls(**inst.get_params()).get_params()`` equals
  ``inst.get_params()``, and the values are YAML-serialisable
  (``yaml.safe_dump``, then the toolkit's strict loader, loads back equal);
- **bad parameters are refused with PluginError** naming the parameter: an
  unknown keyword; a gain passed to the constructor; a missing required
  parameter; a number outside its declared interval; a string outside its
  choices; a non-boolean for a ``bool``; a non-list for a vector.

For every component (all groups but optimisers), in addition:

- **no mutation of inputs**: every input array is compared with a copy after
  the call; then the call is repeated with every input (and every cached
  pairwise quantity of the context) made read-only with
  ``setflags(write=False)``, which turns an in-place write into an error;
  the two calls must agree exactly (determinism);
- **batch equals one-by-one exactly**: the batched call is repeated for each
  candidate alone (batch of one) and the rows compared with
  ``np.array_equal``; for stateful components (schedules, metrics) over a
  whole synthetic run, including a run whose batch is compacted half-way
  (finished candidates removed, as the engine does);
- the sample parameters pass ``check_dimensions(A, D)`` for each size checked;
- outputs are ``numpy.ndarray`` of the contract's shape and dtype (float64
  for numbers, bool for masks, an integer dtype for modes) and finite on
  valid input.

Per group:

``terms`` (:class:`~formation.interfaces.ControllerTerm`)
    ``acceleration(ctx, params)`` is (B, A, D) float64 and finite; ``params``
    holds every gain and tunable as (B,) arrays, different per candidate. A
    :class:`~formation.interfaces.StatefulTerm`'s ``acceleration(ctx, params,
    state, dt)`` over a whole synthetic run, as a schedule's ``select``.
``schedules`` (:class:`~formation.interfaces.GainSchedule`)
    ``modes`` is a non-empty tuple of unique strings; ``init_state`` arrays
    lead with B; ``select`` returns (B,) integers in ``range(len(modes))``.
``dynamics`` (:class:`~formation.interfaces.Dynamics`)
    ``step(r, v, u, dt, params)`` returns new (B, A, D) float64 arrays sharing
    no memory with its inputs, candidate by candidate as batched (``params``
    differ per candidate); with the instance's own parameters, rest with zero
    input stays at rest and zero input keeps velocity (unless the instance
    sets ``conformance_dissipative = True``, e.g. drag); a model that cannot
    keep every velocity (a fixed wing's speed band) defines
    ``conformance_velocities(velocities)``, the velocities it keeps, and is
    checked coasting from those (and at rest only if it keeps rest).
``leaders`` (:class:`~formation.interfaces.Leader`)
    ``state(t, batch)`` gives (batch, D) position and velocity, D in {2, 3},
    every row equal (a function of time only), earlier results unchanged by
    later calls, velocity the (right) derivative of position.
``obstacles`` (:class:`~formation.interfaces.Obstacle`)
    ``radius`` is a finite float >= 0 and ``radius_of(params, B)`` (B,) >= 0;
    ``measure(points, t, params)`` gives (B, N) distances >= 0 and (B, N, D)
    unit directions pointing away from the core (a small step along them does
    not bring a point closer), the same at every ``t`` unless the class sets
    ``moves = True``; ``passed(position, velocity, t, params)`` is (B,) bool.
``limits`` (:class:`~formation.interfaces.Limits`)
    ``limit`` gives (B, A, D) float64 and (B, A) bool; unsaturated agents keep
    their command exactly; no command norm grows; limiting twice changes
    nothing more (to rounding); an instance with a numeric ``max_acceleration``
    (``max_speed``) never exceeds it; ``limit_speed`` gives (B, A, D) float64.
``checks`` (:class:`~formation.interfaces.FailureCheck`)
    ``failed(ctx)`` is (B,) bool; ``reason`` a non-empty string.
``metrics`` (:class:`~formation.interfaces.Metric`)
    ``result_name`` a non-empty identifier (``settling_time`` exactly for a
    :class:`~formation.interfaces.SettlingMetric`, never for another);
    ``sense`` ``"min"`` or ``"max"``; ``init_state`` arrays lead with B;
    after each ``update``, ``value`` is (B,) float64 (``nan`` and ``inf``
    allowed: "not reached", "no obstacle") and ``done`` (B,) bool; a settling
    metric's ``error`` maps (B, A, D) to (B,) finite, and its ``partial``
    is (B,) finite and never decreases over a run.
``optimisers`` (:class:`~formation.optimiser.Optimiser`)
    ``local`` and ``sees_constraints`` are booleans; options are static; run
    by the toolkit's driver with a small budget on a synthetic problem (in
    penalty and in constraint mode) or on ``scenario=``: every evaluated
    batch is (B, n) or (n,), finite and within the bounds; the budget is
    respected and spent; ``evaluate`` is not called again and again after
    ``BudgetExhausted``; ``search`` returns ``None`` or an (n,) array; the
    same seed evaluates the same designs in the same order
    (:mod:`formation.testing.optimisers`).

Kernels
-------
A component that declares compiled kernels (:mod:`formation.kernels`) is
also held to them: :func:`check_kernels` (an instance),
:func:`check_plugin_kernels` (a class and its sample parameters) and
:func:`check_registered_kernels` call each kernel as the compiled step loop
does, on random, crowded and synthetic-run contexts in 2-D and 3-D with 0-2
obstacles and seeds :data:`KERNEL_SEEDS`, and compare it with the numpy
method it mirrors, bit for bit by default or within ``rtol`` (a third
party: ``rtol=THIRD_PARTY_RTOL``, 1e-12); see :mod:`formation.testing.kernels`.

Contexts
--------
Contexts are :class:`~formation.interfaces.StepContext` objects built directly
(as the engine builds them), with batch B = 3, agents A = 4, dimension D = 2
and 3 (a class that supports only some sets ``conformance_dims = (2,)``),
and O = 0, 1 and 2 circles (the kit's own test double) that no agent touches; leader state,
obstacle passage and mode differ per candidate. As in the engine, a term
sees ``ctx.mode`` but not yet ``ctx.acceleration`` / ``ctx.saturated``
(``None``); a schedule sees neither; checks and metrics see all three.
:func:`make_context` and :func:`make_run` build them for your own tests.

Parameters for the check
------------------------
A plug-in with required parameters needs sample values: pass ``params=``
(a dict, or a list of dicts to check several configurations), or give the
class a ``conformance_params`` attribute (or classmethod) holding the same;
``params=`` wins. Without either, the defaults are used. Unless ``dims=`` or
``conformance_dims`` says otherwise, a configuration whose vector parameters
have D = 2 or 3 components is checked in D dimensions only (give one
configuration per dimension); per-agent parameters must be sized for A = 4
agents.

The modules
-----------
``suite`` (the entry points), ``classes`` (class-level rules), ``checker``
(messages, construction, parameters), ``stateless`` (pure batched methods:
terms, checks), ``motion`` (dynamics, limits, obstacles, leaders),
``stateful`` (schedules, metrics over a run), ``optimisers``, ``contexts``
(:func:`make_context`, :func:`make_run`), ``arrays`` (copy, freeze, slice),
``config`` (the sizes above); for kernels, ``kernels`` (the entry points),
``kernel_inputs`` (what a kernel reads), ``kernel_checker`` (calling and
comparing), ``kernel_motion`` and ``kernel_context_groups`` (the groups'
checks); ``filters`` (safety filters). Import from ``formation.testing``
itself: the module layout may change.
"""

from __future__ import annotations

from formation.testing.config import AGENTS, BATCH, DIMS, DT, INTERFACES, OBSTACLE_COUNTS, OPTIMISERS, RUN_STEPS
from formation.testing.contexts import make_context, make_run
from formation.testing.contexts import make_crowded_context
from formation.testing.filters import FILTERS, check_filter, check_filters  # the filters group
from formation.testing.kernels import (KERNEL_GROUPS, KERNEL_SEEDS, THIRD_PARTY_RTOL, KernelReport,
                      check_kernels, check_plugin_kernels, check_registered_kernels,
                      registered_kernel_plugins)
from formation.testing.optimisers import BUDGET
from formation.testing.report import ConformanceReport
from formation.testing.suite import check_optimiser, check_plugin, check_registered, registered_plugins

__all__ = ["check_plugin", "check_optimiser", "check_registered", "registered_plugins",
           "make_context", "make_run", "ConformanceReport", "INTERFACES", "OPTIMISERS", "BATCH",
           "AGENTS", "DIMS", "DT", "OBSTACLE_COUNTS", "RUN_STEPS", "BUDGET"]
__all__ += ["check_kernels", "check_plugin_kernels", "check_registered_kernels",
            "registered_kernel_plugins", "KernelReport", "KERNEL_GROUPS", "KERNEL_SEEDS",
            "THIRD_PARTY_RTOL", "make_crowded_context"]
__all__ += ["check_filter", "check_filters", "FILTERS"]
