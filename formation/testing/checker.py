"""The checker's core: failure messages, array expectations, construction and parameters.

One :class:`Checker` checks one class with one configuration (its
constructor arguments) and records every passed check in the report. The
group-specific checks are mixins (:mod:`.stateless`, :mod:`.motion`,
:mod:`.stateful`) combined in :mod:`.suite`.
"""

from __future__ import annotations

import math

import numpy as np
import yaml

from formation.errors import PluginError
from formation.params import Param
from formation.testing.arrays import shape_words, yaml_equal
from formation.testing.config import AGENTS, BATCH, CONTEXT_GROUPS, OBSTACLE_COUNTS

UNKNOWN = "no_such_parameter_xyz"
"""The unknown keyword every plug-in must refuse."""


class Checker:
    """Checks one class with one configuration; records passed checks in ``report``."""

    def __init__(self, cls, group, kwargs, rng, report):
        self.cls, self.group, self.kwargs, self.rng, self.report = cls, group, kwargs, rng, report
        self.name = cls.__name__
        self.where = f"params={kwargs!r}"
        self.instance = None
        self.method = ""

    # -- messages ---------------------------------------------------------------
    def fail(self, message: str) -> AssertionError:
        """The failure to raise: the message and the configuration being checked."""
        return AssertionError(f"{message} [{self.where}]")

    def passed(self, check: str) -> None:
        self.report.checks.append(f"{check} [{self.where}]")

    def call(self, method: str, *args):
        """Call ``instance.method``; a write into a read-only input becomes a clear failure."""
        try:
            return getattr(self.instance, method)(*args)
        except ValueError as exc:
            if "read-only" in str(exc):
                raise self.fail(f"{self.name}.{method} wrote into one of its input arrays (they are "
                                f"read-only here; a component must never mutate its inputs): "
                                f"{exc}") from exc
            raise

    def expect_array(self, value, method: str, what: str, shape: tuple, words: str = "",
                     dtype: str = "float", finite: bool = True) -> np.ndarray:
        """``value`` must be an ndarray of ``shape`` and ``dtype`` (and finite, for floats)."""
        label = f"{self.name}.{method}" + (f" {what}" if what else "")
        if not isinstance(value, np.ndarray):
            raise self.fail(f"{label} returned {type(value).__name__} but the contract is a numpy "
                            f"array of shape {shape_words(shape, words)}")
        if value.shape != tuple(shape):
            raise self.fail(f"{label} returned shape {value.shape} but the contract is "
                            f"{shape_words(shape, words)}")
        self._expect_dtype(value, label, dtype)
        if dtype == "float" and finite and not np.all(np.isfinite(value)):
            bad = np.argwhere(~np.isfinite(value))[0]
            raise self.fail(f"{label} returned a non-finite value {value[tuple(bad)]!r} at index "
                            f"{tuple(int(i) for i in bad)} on valid input")
        return value

    def _expect_dtype(self, value: np.ndarray, label: str, dtype: str) -> None:
        if dtype == "float" and value.dtype != np.float64:
            raise self.fail(f"{label} returned dtype {value.dtype} but the contract is float64")
        if dtype == "bool" and value.dtype != np.bool_:
            raise self.fail(f"{label} returned dtype {value.dtype} but the contract is bool")
        if dtype == "int" and not np.issubdtype(value.dtype, np.integer):
            raise self.fail(f"{label} returned dtype {value.dtype} but the contract is an integer "
                            "dtype (mode indices)")

    def expect_same(self, batched, single, method: str, what: str, candidate: int, detail: str = ""):
        """Candidate ``candidate``'s row of a batched result must equal its result alone."""
        if not np.array_equal(batched, single, equal_nan=True):
            raise self.fail(f"{self.name}.{method} {what} for candidate {candidate} differs when "
                            f"simulated alone (batch of one) from its row of the batch of "
                            f"{BATCH}{detail}: batch {np.asarray(batched).tolist()!r} vs alone "
                            f"{np.asarray(single).tolist()!r}; candidates must not influence each "
                            "other and results must not depend on the batch size")

    # -- construction and parameters ----------------------------------------------
    def construct(self):
        """The sample parameters build an instance that stores them as attributes."""
        try:
            self.instance = self.cls(**self.kwargs)
        except Exception as exc:
            raise self.fail(f"{self.name}(**{self.kwargs!r}) raised {type(exc).__name__}: {exc}; "
                            "the sample parameters must build an instance") from exc
        for p in self.cls.params:
            if p.role != "gain" and not hasattr(self.instance, p.name):
                raise self.fail(f"{self.name} instance has no attribute {p.name!r}: parameters must "
                                "be stored verbatim as attributes (did __init__ skip "
                                "Component.__init__?)")
        try:
            repr(self.instance)
        except Exception as exc:
            raise self.fail(f"repr() of a {self.name} raised {type(exc).__name__}: {exc}") from exc
        self.passed("construct")

    def round_trip(self):
        """``cls(**get_params())`` rebuilds the instance, and the parameters survive YAML."""
        params = self.instance.get_params()
        if not isinstance(params, dict):
            raise self.fail(f"{self.name}.get_params returned {type(params).__name__}, expected dict")
        declared = [p.name for p in self.cls.params if p.role != "gain"]
        if sorted(params) != sorted(declared):
            raise self.fail(f"{self.name}.get_params returned keys {sorted(params)} but the declared "
                            f"(non-gain) parameters are {sorted(declared)}")
        try:
            again = self.cls(**params).get_params()
        except Exception as exc:
            raise self.fail(f"{self.name}(**get_params()) raised {type(exc).__name__}: {exc}; "
                            "get_params must return the arguments that rebuild the instance") from exc
        if not yaml_equal(again, params):
            raise self.fail(f"{self.name}(**p).get_params() != p for p = {params!r}: got {again!r}")
        self._through_yaml(params)
        self.passed("parameters round-trip through YAML")

    def _through_yaml(self, params: dict) -> None:
        from formation.yamlio import load_text

        try:
            text = yaml.safe_dump(params, sort_keys=False)
        except yaml.YAMLError as exc:
            raise self.fail(f"{self.name}.get_params() {params!r} is not YAML-serialisable "
                            f"(yaml.safe_dump: {exc}); use plain float, int, bool, str, None, "
                            "list and dict") from exc
        loaded = load_text(text, "<conformance>") if params else {}
        if not yaml_equal(dict(loaded or {}), params):
            raise self.fail(f"{self.name}.get_params() {params!r} does not survive YAML: dumped as "
                            f"{text!r}, loaded back as {dict(loaded or {})!r}")

    def refuse(self, kwargs: dict, why: str, needle: str | None = None):
        """Building with ``kwargs`` must raise a PluginError that names ``needle``."""
        try:
            self.cls(**kwargs)
        except PluginError as exc:
            if needle and needle not in str(exc):
                raise self.fail(f"{self.name}({why}) raised PluginError, but its message {str(exc)!r} "
                                f"does not name {needle!r}") from exc
            return
        except Exception as exc:
            raise self.fail(f"{self.name}({why}) raised {type(exc).__name__}: {exc}; expected "
                            "PluginError") from exc
        raise self.fail(f"{self.name}({why}) was accepted; expected PluginError")

    def bad_params(self):
        """Unknown, missing, out-of-interval and ill-typed parameters are refused."""
        base = dict(self.kwargs)
        self.refuse({**base, UNKNOWN: 1.0}, f"{UNKNOWN}=1.0, an unknown keyword", UNKNOWN)
        for p in self.cls.params:
            if p.role == "gain":
                self.refuse({**base, p.name: 1.0}, f"{p.name}=1.0, a gain (gains come from the gain "
                            "table, not the constructor)", p.name)
                continue
            if p.required:
                kwargs = {k: v for k, v in base.items() if k != p.name}
                self.refuse(kwargs, f"without the required parameter {p.name!r}", p.name)
            for value, why in bad_values(p):
                self.refuse({**base, p.name: value}, f"{p.name}={value!r}, {why}", p.name)
        self.passed("bad parameters refused with PluginError")

    # -- per-candidate parameter arrays ---------------------------------------------
    def sample(self, p: Param, base=None) -> np.ndarray:
        """(B,) values of a tunable or gain, different per candidate, within its interval."""
        return sample_values(self.rng, p, base)

    def param_arrays(self) -> dict[str, np.ndarray]:
        """The ``params`` mapping the engine would pass: every tunable and gain as (B,)."""
        arrays = {p.name: self.sample(p, getattr(self.instance, p.name))
                  for p in self.cls.tunable_params()}
        arrays.update({p.name: self.sample(p) for p in self.cls.gain_params()})
        return arrays

    # -- running the group's checks -------------------------------------------------
    def run(self, dims):
        """The group's checks in every dimension (and obstacle count, for context groups)."""
        method = getattr(self, f"check_{self.group}")
        if self.group == "leaders":
            method()
            return
        with_context = self.group in CONTEXT_GROUPS
        for dim in dims:
            self.check_dimensions(dim)
            for obstacles in (OBSTACLE_COUNTS if with_context else (None,)):
                outer = self.where
                self.where = f"{outer}, D={dim}" + (f", O={obstacles}" if with_context else "")
                try:
                    method(dim, obstacles)
                finally:
                    self.where = outer

    def check_dimensions(self, dim: int) -> None:
        """The sample parameters must suit the checked size (``Component.check_dimensions``)."""
        method = getattr(self.instance, "check_dimensions", None)
        if method is None:
            return
        try:
            method(AGENTS, dim)
        except ValueError as exc:
            raise self.fail(f"{self.name}.check_dimensions({AGENTS}, {dim}) refused the sample "
                            f"parameters ({exc}); give sample parameters sized for A = {AGENTS} "
                            f"agents in D = {dim}, or restrict the dimensions (dims=, "
                            "conformance_dims)") from exc


def bad_values(p: Param):
    """``(value, why)`` pairs that a declaration must refuse."""
    if p.kind in ("float", "int") or p.role != "static":
        integer = p.kind == "int"
        if math.isfinite(p.lower):
            value = p.lower if p.lower_open else p.lower - 1
            yield (int(value) if integer else float(value)), f"outside {p.interval()}"
        if math.isfinite(p.upper):
            yield (int(p.upper) + 1 if integer else float(p.upper) + 1.0), f"outside {p.interval()}"
        yield "1.0", "a string where a number is expected"
    elif p.kind == "str" and p.choices:
        yield "no-such-choice", f"not one of {', '.join(p.choices)}"
    elif p.kind == "bool":
        yield "yes", "a string where true or false is expected"
    elif p.kind in ("vector", "vectors"):
        yield "not-a-list", "a string where a list is expected"


def sample_values(rng: np.random.Generator, p: Param, base=None) -> np.ndarray:
    """(B,) values of ``p`` within its interval, near ``base`` when it is a non-zero number."""
    lo, hi = p.lower, p.upper

    def ok(values):
        low = values > lo if p.lower_open else values >= lo
        return bool(np.all(low & (values <= hi)))

    if base is not None and isinstance(base, (int, float)) and math.isfinite(base) and base != 0:
        values = float(base) * rng.uniform(0.8, 1.25, BATCH)
        if ok(values):
            return values
    if math.isfinite(lo) and math.isfinite(hi):
        values = rng.uniform(lo, hi, BATCH)
    elif math.isfinite(lo):
        values = lo + rng.uniform(0.1, 2.0, BATCH)
    elif math.isfinite(hi):
        values = hi - rng.uniform(0.1, 2.0, BATCH)
    else:
        values = rng.uniform(-2.0, 2.0, BATCH)
    if not ok(values):
        values = np.full(BATCH, float(base) if base is not None else lo)
    return values
