"""The scenario's ``uncertainty`` section: which fields vary, and how they are drawn.

A robust study evaluates every candidate design on the same set of draws
(common random numbers). A draw is a mapping ``{--set path: value}``: applying
it to the scenario with ``--set`` gives that draw's scenario exactly, so any
draw can be re-simulated by hand with ``formation simulate --set``.

Example::

    uncertainty:
      draws: 64                  # default number of draws (--draws)
      seed: 1                    # default draw seed (--draw-seed)
      vary:                      # each field: a distribution of its own shape
        - {path: agents.initial.velocity_noise.values, distribution: normal, mean: 0.0, std: 1.0}
        - {path: obstacles[0].radius, distribution: uniform, low: 18.0, high: 22.0}
      # or, instead of vary, explicit draws (measured initial conditions):
      # samples: [{agents.initial.velocity_noise.values: [...]}, ...]
      # samples_file: measured.yaml      # a YAML list of such mappings, beside the scenario

``mean`` defaults to the field's value in the scenario (so ``std`` alone
perturbs the nominal value); ``mean``, ``std``, ``low`` and ``high`` are a
number or one number per component of the field. Draw ``k`` of seed ``s``
comes from its own random stream (``SeedSequence(s, spawn_key=(k,))``), so
the first 64 draws of a 256-draw set are the 64-draw set. A validated study
(``--validate``) draws its validation pool from another family of streams,
``SeedSequence(s, spawn_key=(VALIDATION_STREAM, k))``: a spawn key of
length two, so no seed's ordinary draws (training or test) are among them.
"""

from __future__ import annotations

import copy
import hashlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from formation.errors import ScenarioError
from formation.params import REQUIRED, Param
from formation.scenario.validation import Where

DISTRIBUTIONS = ("normal", "uniform")
COUNT = Param("draws", "-", "default number of draws", 64, kind="int", lower=1, upper=1_000_000)
SEED = Param("seed", "-", "default seed of the draws", 0, kind="int", lower=0, upper=2**63 - 1)
PATH = Param("path", "-", "the --set path of the field that varies", REQUIRED, kind="str")
DISTRIBUTION = Param("distribution", "-", "normal or uniform", REQUIRED, kind="str",
                     choices=DISTRIBUTIONS)
SAMPLES_FILE = Param("samples_file", "-", "YAML file of explicit draws, relative to the scenario",
                     None, kind="str", optional=True)
VALIDATION_STREAM = 1
"""First spawn-key word of the validation draws (:meth:`Uncertainty.sample` ``stream``)."""
FIXED_SECTIONS = ("name", "description", "design", "objective", "references", "uncertainty")
"""Sections a draw may not change: they define the study, not the conditions."""


@dataclass(frozen=True)
class Variation:
    """One varying field: ``path`` drawn from ``distribution`` with arrays of the field's shape.

    Attributes
    ----------
    path : str
    distribution : {"normal", "uniform"}
    shape : tuple of int
        ``()`` for a number, ``(n,)`` for a vector, ``(n, d)`` for a list of vectors.
    first, second : ndarray, shape ``shape``
        ``mean`` and ``std`` (normal) or ``low`` and ``high`` (uniform).
    """

    path: str
    distribution: str
    shape: tuple
    first: np.ndarray
    second: np.ndarray

    def draw(self, rng: np.random.Generator):
        if self.distribution == "normal":
            value = self.first + self.second * rng.standard_normal(self.shape)
        else:
            value = self.first + (self.second - self.first) * rng.random(self.shape)
        return _plain_number(value)


@dataclass(frozen=True)
class Uncertainty:
    """A validated ``uncertainty`` section.

    Attributes
    ----------
    draws : int
        Default number of draws.
    seed : int
        Default seed.
    variations : tuple of Variation
        Random fields (empty when ``samples`` is given).
    samples : tuple of dict
        Explicit draws, ``{path: value}`` each (empty when ``variations`` is given).
    files : dict of str to str
        ``{path: SHA-256 of its text}`` of every file the section read (a ``samples_file``).
    """

    draws: int = 64
    seed: int = 0
    variations: tuple = ()
    samples: tuple = field(default_factory=tuple)
    files: dict = field(default_factory=dict)

    @property
    def paths(self) -> list[str]:
        if self.variations:
            return [v.path for v in self.variations]
        return list(dict.fromkeys(p for s in self.samples for p in s))

    def seed_of(self, seed: int | None = None) -> int | None:
        """The seed ``sample(seed=seed)`` draws with; ``None`` for explicit samples."""
        if self.samples:
            return None
        return self.seed if seed is None else int(seed)

    def sample(self, count: int | None = None, seed: int | None = None,
               stream: int | None = None) -> list[dict[str, Any]]:
        """``count`` draws (default :attr:`draws`), each ``{path: value}`` in declaration order.

        ``stream`` (random draws only) selects another family of streams:
        draw ``k`` then comes from ``SeedSequence(seed, spawn_key=(stream, k))``,
        independent of every seed's ordinary draws (:data:`VALIDATION_STREAM`).

        Raises
        ------
        ScenarioError
            More explicit draws asked for than the section holds, or a
            ``stream`` of explicit draws.
        """
        count = self.draws if count is None else int(count)
        if self.samples and stream is not None:
            raise ScenarioError("expected random draws (uncertainty.vary) for a validation pool; "
                                "this section gives explicit samples", path="uncertainty.samples",
                                source="--validate")
        if self.samples:
            if count > len(self.samples):
                raise ScenarioError(f"expected at most {len(self.samples)} draws (the explicit "
                                    f"samples given), got {count}", path="uncertainty.samples",
                                    source="--draws")
            return [dict(s) for s in self.samples[:count]]
        seed = self.seed_of(seed)
        draws = []
        for k in range(count):
            key = (k,) if stream is None else (int(stream), k)
            rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=key))
            draws.append({v.path: v.draw(rng) for v in self.variations})
        return draws


def parse_uncertainty(w: Where, tree, design_paths) -> Uncertainty | None:
    """Validate ``tree['uncertainty']`` (absent: ``None``).

    Parameters
    ----------
    w : Where
    tree : LocatedDict
        The whole scenario (the varying fields are looked up in it).
    design_paths : collection of str
        ``sets`` paths of the design variables: a draw may not set those.
    """
    node = w.mapping(tree, "uncertainty", "uncertainty", required=False)
    if node is None:
        return None
    w.keys(node, "uncertainty", ["draws", "seed", "vary", "samples", "samples_file"])
    count, seed = w.field(node, COUNT, "uncertainty"), w.field(node, SEED, "uncertainty")
    given = [k for k in ("vary", "samples", "samples_file") if k in node]
    if len(given) != 1:
        raise w.error(node, given[-1] if given else "vary", "uncertainty",
                      "expected exactly one of vary (distributions), samples (explicit draws) "
                      f"or samples_file, got {', '.join(given) or 'none'}")
    if "vary" in node:
        records = list(w.records(node, "vary", "uncertainty.vary",
                                 ["path", "distribution", "mean", "std", "low", "high"]))
        variations = tuple(_variation(w, tree, item, path, design_paths)
                           for _, item, path in records)
        if not variations:
            raise w.error(node, "vary", "uncertainty.vary", "expected at least one field")
        _distinct_fields(w, [(item, "path", f"{path}.path", v.path)
                             for (_, item, path), v in zip(records, variations)])
        return Uncertainty(count, seed, variations)
    if "samples" in node:
        samples = w.sequence(node, "samples", "uncertainty.samples")
        where, label = w, "uncertainty.samples"
    else:
        name = w.field(node, SAMPLES_FILE, "uncertainty")
        samples, where, label, files = _samples_file(w, node, name)
    checked = tuple(_sample(where, tree, samples, i, f"{label}[{i}]", design_paths)
                    for i in range(len(samples)))
    if not checked:
        raise where.error(node, "samples", label, "expected at least one draw")
    return Uncertainty(min(count, len(checked)) if "draws" not in node else count, seed,
                       samples=checked, files=files if "samples" not in node else {})


def _variation(w: Where, tree, item, path: str, design_paths) -> Variation:
    field_path = w.field(item, PATH, path)
    nominal = _nominal(w, tree, item, "path", f"{path}.path", field_path, design_paths)
    shape = np.shape(nominal)
    distribution = w.field(item, DISTRIBUTION, path)
    names = ("mean", "std") if distribution == "normal" else ("low", "high")
    other = {"normal": ("low", "high"), "uniform": ("mean", "std")}[distribution]
    for key in other:
        if key in item:
            raise w.error(item, key, f"{path}.{key}", f"not a parameter of a {distribution} "
                          f"distribution; expected {' and '.join(names)}")
    defaults = {"mean": np.asarray(nominal, dtype=np.float64)}
    arrays = []
    for key in names:
        if key not in item:
            if key in defaults:
                arrays.append(defaults[key])
                continue
            raise w.error(item, key, f"{path}.{key}", f"required field is missing (a number, or "
                          f"one number per component of {field_path}, shape {shape})")
        arrays.append(_array(w, item, key, f"{path}.{key}", shape))
    first, second = arrays
    if distribution == "normal" and np.any(second < 0):
        raise w.error(item, "std", f"{path}.std", "expected numbers >= 0")
    if distribution == "uniform" and np.any(second < first):
        raise w.error(item, "high", f"{path}.high", "expected high >= low in every component")
    return Variation(field_path, distribution, shape, first, second)


def _array(w: Where, item, key, path: str, shape) -> np.ndarray:
    value = item[key]
    try:
        array = np.asarray(_numbers(value), dtype=np.float64)
    except ValueError:
        raise w.error(item, key, path, f"expected a number or numbers of shape {shape}, got "
                      f"{value!r}") from None
    if array.ndim == 0:
        return np.full(shape, float(array))
    if array.shape != shape:
        raise w.error(item, key, path, f"expected a number or numbers of shape {shape} (the "
                      f"field's), got shape {array.shape}")
    return array


def _sample(w: Where, tree, samples, i: int, path: str, design_paths) -> dict:
    item = samples[i]
    if not isinstance(item, dict) or not item:
        raise w.error(samples, i, path, "expected a mapping of --set paths to values")
    draw = {}
    for key, value in item.items():
        nominal = _nominal(w, tree, item, key, f"{path}.{key}", str(key), design_paths)
        try:
            array = np.asarray(_numbers(value), dtype=np.float64)
        except ValueError:
            array = None
        if array is None or array.shape != np.shape(nominal):
            raise w.error(item, key, f"{path}.{key}", f"expected a value of shape "
                          f"{np.shape(nominal)} (the field's), got {value!r}")
        draw[str(key)] = _plain_number(array)
    _distinct_fields(w, [(item, key, f"{path}.{key}", str(key)) for key in item])
    return draw


def overlapping(first: str, second: str) -> bool:
    """Whether two ``--set`` paths name one field, or one lies inside the other
    (``leader.velocity`` and ``leader.velocity[0]``)."""
    short, long = sorted((first.strip(), second.strip()), key=len)
    return short == long or (long.startswith(short) and long[len(short)] in ".[")


def _distinct_fields(w: Where, entries) -> None:
    """Refuse two entries on one field (one would silently win), naming both.

    ``entries``: ``(node, key, label, field path)`` in the file's order."""
    for j, (node, key, label, field_path) in enumerate(entries):
        for _, _, other_label, other_path in entries[:j]:
            if overlapping(field_path, other_path):
                raise w.error(node, key, label, f"one entry per field: {field_path!r} overlaps "
                              f"{other_path!r} of {other_label}")


def _samples_file(w: Where, node, name: str | None):
    """The draws of a ``samples_file``, its ``Where``, label and ``{path: sha256 of its text}``
    (the run identity holds the digest, so a resume on changed samples is refused)."""
    from formation.yamlio import load_text, read_file

    if name is None:
        raise w.error(node, "samples_file", "uncertainty.samples_file",
                      "expected the name of a YAML file of draws, got null")
    base = Path(w.source).parent if Path(w.source).is_file() else Path.cwd()
    path = base / name
    text = read_file(path)       # a regular file within the size limit, or one line saying why
    samples = load_text(text, str(path))
    if not isinstance(samples, list):
        raise ScenarioError("expected a list of draws (mappings of --set paths to values)",
                            source=str(path), line=1)
    digest = hashlib.sha256(text.encode("utf-8")).hexdigest()
    return samples, Where(str(path)), "samples", {str(path): digest}


def _nominal(w: Where, tree, node, key, path: str, field_path: str, design_paths):
    """The scenario's value at ``field_path``: a number, a vector or a list of vectors."""
    from formation.scenario.overrides import split_path

    try:
        parts = split_path(field_path)
    except ScenarioError as exc:
        raise w.error(node, key, path, exc.message) from None
    if str(parts[0]) in FIXED_SECTIONS:
        raise w.error(node, key, path, f"{field_path} is in section {parts[0]}, which a draw "
                      f"may not change")
    if field_path in design_paths:
        raise w.error(node, key, path, f"{field_path} is set by the design vector; a field "
                      f"cannot be both designed and uncertain")
    value: Any = tree
    for depth, part in enumerate(parts):
        inside = isinstance(value, list) and isinstance(part, int) and 0 <= part < len(value)
        if not inside and not (isinstance(value, dict) and part in value):
            here = ".".join(map(str, parts[:depth + 1]))
            raise w.error(node, key, path, f"no field {here} in this scenario; an uncertain "
                          f"field must be written in the scenario (its value is the nominal one)")
        value = value[part]
    try:
        return _numbers(value)
    except ValueError:
        raise w.error(node, key, path, f"{field_path} is {value!r}; expected a numeric field "
                      f"(a number, a list of numbers or a list of lists of numbers)") from None


def _numbers(value):
    """``value`` (a number, a list of numbers or a list of equally long lists of numbers) as
    plain floats of the same structure, or ``ValueError``."""
    def number(item):
        if isinstance(item, bool) or not isinstance(item, (int, float)) or not np.isfinite(item):
            raise ValueError(value)
        return float(item)

    if not isinstance(value, list):
        return number(value)
    if all(not isinstance(item, list) for item in value):
        return [number(item) for item in value]
    if not all(isinstance(row, list) for row in value):  # numbers and lists mixed
        raise ValueError(value)
    rows = [[number(x) for x in row] for row in value]
    if len({len(row) for row in rows}) != 1:
        raise ValueError(value)
    return rows


def _plain_number(value):
    value = np.asarray(value, dtype=np.float64)
    return float(value) if value.ndim == 0 else value.tolist()


def apply_draw(tree: dict, draw: dict[str, Any]) -> dict:
    """A copy of the plain scenario ``tree`` with ``draw`` written in: one fixed condition, so
    without the uncertainty section and without ``objective.robust`` (which needs it)."""
    from formation.scenario.overrides import apply_overrides

    out = copy.deepcopy({k: v for k, v in tree.items() if k != "uncertainty"})
    objective = out.get("objective")
    if isinstance(objective, dict):
        objective.pop("robust", None)
    apply_overrides(out, draw)
    return out


def inline_samples(tree: dict, uncertainty: Uncertainty | None) -> dict:
    """``tree`` with a ``samples_file`` replaced by its samples written in (a self-contained file)."""
    section = tree.get("uncertainty")
    if uncertainty is None or not isinstance(section, dict) or "samples_file" not in section:
        return tree
    out = dict(tree)
    out["uncertainty"] = {k: v for k, v in section.items() if k != "samples_file"}
    out["uncertainty"]["samples"] = [dict(s) for s in uncertainty.samples]
    return out
