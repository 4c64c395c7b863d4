"""Command-line values checked at the boundary: each bad value is one line naming the option.

Limits are not restated here: a population size is checked against the
optimiser's own ``Param`` declaration, the same one that validates
``--option pop_size=...``.
"""

from __future__ import annotations

import click

from formation.studies.pareto.study import PYMOO_SEED_MAX

SEED_LIMIT = 2**64
"""Seeds are non-negative and below 2^64 (what numpy's generators take)."""

SEED = click.IntRange(min=0, max=SEED_LIMIT - 1)
"""The click type of every ``--seed`` option."""


def name_list(ctx, param, value: str | None) -> list[str] | None:
    """A ``--methods a,b,c`` value as a non-empty list of distinct, non-empty names."""
    if value is None:
        return None
    names = [item.strip() for item in value.split(",")]
    if not any(names):
        raise click.BadParameter(f"expected comma-separated names like ga,de, got {value!r}",
                                 ctx, param)
    if "" in names:
        raise click.BadParameter(f"empty name in {value!r} (two commas, or one at an end)", ctx, param)
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated:
        raise click.BadParameter(f"{', '.join(repeated)} given twice in {value!r}", ctx, param)
    return names


def declared(optimiser: str, name: str):
    """A callback checking an option against ``Param`` ``name`` of optimiser plug-in ``optimiser``."""

    def check(ctx, param, value):
        if value is None:
            return value
        from formation.registry import registry

        declaration = next(p for p in registry().get("optimisers", optimiser).params if p.name == name)
        try:
            return declaration.check(value)
        except ValueError as exc:
            raise click.BadParameter(str(exc), ctx, param) from None

    return check

PYMOO_SEED = click.IntRange(min=0, max=PYMOO_SEED_MAX)
"""``formation pareto`` hands its seed to pymoo, which seeds numpy's legacy generator: below 2^32."""
