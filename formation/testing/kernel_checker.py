"""The core of a kernel check: set-up, calling, comparing and the messages.

:class:`KernelCheckBase` holds one component (one configuration) and what
every group's check needs: it imports the kernels its description names,
packs the component for a layout (a :class:`~formation.kernels.NoKernel` is
a skip), calls a kernel with its inputs guarded against writes, and compares
the kernel's results with the numpy method's, bit for bit or within
``rtol``, raising an :class:`AssertionError` that names the kernel, the
method, the context and the largest difference. The group's own checks
(``check_<group>``) are mixins: :mod:`formation.testing.kernel_motion`
(dynamics, limits, obstacles, leaders) and
:mod:`formation.testing.kernel_context_groups` (terms, checks, schedules,
metrics); :mod:`formation.testing.kernels` puts them together.
"""

from __future__ import annotations

import importlib
import math
from typing import Mapping, Sequence

import numpy as np

from formation.interfaces import SettlingMetric
from formation.kernels import Layout, NoKernel, Packed, SettlingKernels, resolve
from formation.testing.checker import sample_values
from formation.testing.config import BATCH, KERNEL_GROUPS, OBSTACLE_COUNTS

_AXES = "xyz"

#: the arguments every kernel of a role takes before what its description lists
_SIGNATURES = {"accelerate": ("i", "gain", "data", "tune"), "prepare": ("data", "tune"),
               "select": ("data", "tune"), "failed": ("data", "tune"), "update": ("data", "tune"),
               "step": ("data", "tune", "state", "dt", "r", "v", "a", "r_next", "v_next"),
               "start": ("data", "tune", "state"), "value": ("data", "tune", "state"),
               "done": ("data", "tune", "state"), "partial": ("data", "tune", "state"),
               "limit": ("data", "tune", "ax", "ay", "az"),
               "limit_speed": ("data", "tune", "v_next"),
               "measure": ("data", "tune", "t", "x", "y", "z"), "radius": ("data", "tune"),
               "passed": ("data", "tune", "t", "x", "y", "z", "vx", "vy", "vz"),
               "state": ("data", "t", "position", "velocity")}


def _overridden(cls: type, spec) -> str | None:
    """A mirrored numpy method overridden below the class that declares ``kernels``."""
    owner = next((k for k in cls.__mro__ if "kernels" in k.__dict__), None)
    for method in spec.mirrors:
        defined = next((k for k in cls.__mro__ if method in k.__dict__), None)
        if defined is not None and owner is not None and defined is not owner \
                and issubclass(defined, owner):
            return method
    return None


# -- comparing ----------------------------------------------------------------------------

def _words(index, axes) -> str:
    """Where in a result ``index`` is, in words: ``candidate 1, agent 0, axis y``."""
    parts = []
    for value, axis in zip(index, axes):
        parts.append(f"axis {_AXES[value]}" if axis == "axis" else f"{axis} {value}")
    return ", ".join(parts)


def _disagreement(got: np.ndarray, expected: np.ndarray, rtol, atol):
    """(mask of disagreeing values, largest difference, largest relative difference), or None."""
    got, expected = np.asarray(got), np.asarray(expected)
    if expected.dtype.kind in "biu" or got.dtype.kind in "biu":
        bad = got.astype(np.float64) != expected.astype(np.float64)
    else:
        got, expected = got.astype(np.float64), expected.astype(np.float64)
        same = (got == expected) | (np.isnan(got) & np.isnan(expected))
        if rtol is None:
            bad = ~same
        else:
            finite = np.isfinite(got) & np.isfinite(expected)
            with np.errstate(invalid="ignore"):
                close = finite & (np.abs(got - expected)
                                  <= atol + rtol * np.maximum(np.abs(got), np.abs(expected)))
            bad = ~(same | close)
    if not bad.any():
        return None
    g, e = got.astype(np.float64), expected.astype(np.float64)
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        diff = np.abs(g - e)
        scale = np.maximum(np.abs(g), np.abs(e))
        rel = np.where(scale > 0, diff / np.where(scale > 0, scale, 1.0), 0.0)
    finite = bad & np.isfinite(diff)
    largest = float(np.max(diff[finite])) if finite.any() else math.inf
    relative = float(np.max(rel[finite])) if finite.any() else math.inf
    return bad, largest, relative


class KernelCheckBase:
    """What the kernel checks of one component (one configuration) share.

    A mixin per group of kernels adds ``check_<group>``, which :meth:`run` calls.
    """

    def __init__(self, component, group, rtol, atol, seeds, dims, report):
        self.component, self.group, self.rtol, self.atol = component, group, rtol, atol
        self.seeds, self.dims, self.report = seeds, dims, report
        self.cls = type(component)
        self.name = self.cls.__name__
        self.label = f"params={component.get_params()!r}"
        self.settling = group == "metrics" and isinstance(component, SettlingMetric)
        self.expected = SettlingKernels if self.settling else KERNEL_GROUPS[group]
        self.where = self.label

    # -- messages ---------------------------------------------------------------------
    def fail(self, message: str) -> AssertionError:
        return AssertionError(f"{message} [{self.where}]")

    def skip(self, why: str) -> None:
        self.report.skipped.append(f"{self.name}: {why} [{self.where}]")

    def passed(self, what: str) -> None:
        self.report.checks.append(f"{what} [{self.where}]")

    def kernel_name(self, role: str) -> str:
        """``Name kernel 'role' (path)``; for a chain ``a+b``, every kernel of it."""
        roles = [r for r in role.split("+") if r in self.paths]
        if len(roles) == 1:
            return f"{self.name} kernel {roles[0]!r} ({self.paths[roles[0]]})"
        return (f"{self.name} kernels {', '.join(map(repr, roles))} "
                f"({', '.join(self.paths[r] for r in roles)})")

    def argument(self, role: str, position: int) -> str:
        """The name of argument ``position`` of kernel ``role``, as the contract lists them."""
        names = list(_SIGNATURES.get(role, ()))
        if role in ("accelerate", "select", "failed", "update"):
            names += list(self.spec.reads)
        elif role == "prepare":
            names += list(self.spec.prepare_reads)
        return repr(names[position]) if position < len(names) else str(position)

    # -- set-up -------------------------------------------------------------------------
    def run(self) -> None:
        spec = getattr(self.cls, "kernels", None)
        if spec is None:
            self.skip("no kernels (it runs on numpy)")
            return
        if not isinstance(spec, self.expected):
            raise self.fail(f"{self.name}.kernels is a {type(spec).__name__}, but a "
                            f"{'settling metric' if self.settling else self.group[:-1]}'s kernels "
                            f"are described by {self.expected.__name__}; the compiled backend "
                            "cannot use them")
        overridden = _overridden(self.cls, spec)
        if overridden:
            self.skip(f"overrides {overridden}() of the class that declares its kernels, without "
                      "kernels of its own (it runs on numpy)")
            return
        self.spec = spec
        self.paths = spec.paths()
        if self.group == "terms" and not self.cls.gain_params():
            raise self.fail(f"{self.name} declares kernels but no gain; a term's accelerate "
                            "kernel takes one argument per gain, at least one, so the "
                            "compiled backend cannot use them")
        self.functions = {role: self._import(role, path) for role, path in self.paths.items()}
        getattr(self, f"check_{self.group}")()

    def _import(self, role, path):
        module, _, function = str(path).partition(":")
        try:
            return getattr(importlib.import_module(module), function)
        except Exception as exc:
            raise self.fail(f"{self.name}.kernels names {role}={path!r}, which does not import "
                            f"({type(exc).__name__}: {exc}); expected 'package.module:function'") \
                from exc

    def pack(self, layout: Layout) -> Packed | None:
        """The packed numbers for ``layout``, or None (skipped) when kernel_pack refuses it."""
        try:
            self.component.kernel_pack(layout)
        except NoKernel as exc:
            self.skip(f"kernel_pack refuses {layout}: {exc} (it runs on numpy)")
            return None
        except Exception as exc:
            raise self.fail(f"{self.name}.kernel_pack({layout}) raised {type(exc).__name__}: "
                            f"{exc}; raise formation.kernels.NoKernel for what the kernels do "
                            "not cover") from exc
        try:
            _, packed = resolve(self.component, self.expected, layout)
        except NoKernel as exc:
            raise self.fail(f"the compiled backend cannot use {self.name}'s kernels: "
                            f"{exc}") from exc
        return packed

    def contexts(self, seed):
        """(dim, obstacles) pairs, with ``where`` set for each."""
        for dim in self.dims:
            for obstacles in OBSTACLE_COUNTS:
                self.where = f"{self.label}, seed={seed}, D={dim}, O={obstacles}"
                yield dim, obstacles

    # -- calling ------------------------------------------------------------------------
    def call(self, role: str, *args, writes: Sequence = ()):
        """Call kernel ``role``; its array arguments but ``writes`` must come back unchanged."""
        own = {id(w) for w in writes}
        before = [a.tobytes() if isinstance(a, np.ndarray) and id(a) not in own else None
                  for a in args]
        try:
            result = self.functions[role](*args)
        except Exception as exc:
            text = str(exc)
            text = text if len(text) < 1500 else text[:1500] + " ..."
            raise self.fail(f"{self.kernel_name(role)} raised {type(exc).__name__}: "
                            f"{text}") from exc
        for position, (arg, copy) in enumerate(zip(args, before)):
            if copy is not None and arg.tobytes() != copy:
                raise self.fail(f"{self.kernel_name(role)} wrote into its argument "
                                f"{self.argument(role, position)} (shape {arg.shape}); a kernel "
                                "may write only its state, scratch and outputs")
        return result

    def vector(self, role: str, result, size: int, what: str):
        """A kernel's tuple result, checked for length, as a float array."""
        if not isinstance(result, tuple) or len(result) != size:
            raise self.fail(f"{self.kernel_name(role)} returned {result!r}; the contract is "
                            f"a tuple of {size} ({what})")
        return result

    def compare(self, role: str, got, expected, method: str, axes: Sequence[str],
                detail: str = "") -> None:
        """Kernel results ``got`` must equal (or be within tolerance of) ``expected``."""
        got, expected = np.asarray(got), np.asarray(expected)
        if got.shape != expected.shape:
            raise self.fail(f"{self.kernel_name(role)} gave shape {got.shape}, {method} "
                            f"{expected.shape}{detail}")
        found = _disagreement(got, expected, self.rtol, self.atol)
        if found is None:
            self.passed(f"{role} vs {method}{detail}")
            return
        bad, largest, relative = found
        first = tuple(int(i) for i in np.argwhere(bad)[0]) if bad.ndim else ()
        exact = expected.dtype.kind in "biu" or got.dtype.kind in "biu"
        rule = ("must agree exactly" if exact else "bit-identical results are required"
                if self.rtol is None else f"tolerance rtol={self.rtol:g}, atol={self.atol:g}")
        raise self.fail(
            f"{self.kernel_name(role)} disagrees with {self.name}.{method}{detail}"
            f"{' at ' + _words(first, axes) if first else ''}: kernel {got[first].item()!r} vs "
            f"numpy "
            f"{expected[first].item()!r}; {int(bad.sum())} of {bad.size} values differ, largest "
            f"difference {largest:.3g} (relative {relative:.3g}); {rule}")

    def tunables(self, rng, per_candidate: bool) -> dict[str, np.ndarray]:
        """(B,) values of the tunables (and gains): drawn, or the instance's (not per candidate)."""
        values = {}
        for p in self.cls.tunable_params():
            base = getattr(self.component, p.name)
            values[p.name] = (sample_values(rng, p, base) if per_candidate
                              else np.full(BATCH, float(base)))
        for p in self.cls.gain_params():
            values[p.name] = sample_values(rng, p)
        return values

    def tune(self, values: Mapping[str, np.ndarray], b: int) -> np.ndarray:
        return np.array([values[p.name][b] for p in self.cls.tunable_params()], dtype=np.float64)

    def rng(self, seed, *salt):
        return np.random.default_rng([seed, *salt])
