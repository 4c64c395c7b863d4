"""Result objects of the studies that return a document: ``compare`` and ``pareto``.

Each is the study's JSON document (a ``dict``, exactly as ``--json`` prints it, so code
written against the dict keeps working) with its entries as attributes, the run directory it
wrote (``out``), ``to_dict()`` (plain JSON data) and ``to_frame()`` (a pandas DataFrame, one
row per method or front point).
"""

from __future__ import annotations

from pathlib import Path
from typing import ClassVar

from formation.errors import FormationError


class StudyResult(dict):
    """A study's document with attribute access.

    Attributes
    ----------
    out : Path or None
        The run directory the study wrote (``out=`` of the call), else ``None``.
    """

    #: entries that are not JSON (``histories``: arrays); left out of :meth:`to_dict`
    transient: ClassVar[tuple[str, ...]] = ()

    def __init__(self, document: dict, out=None):
        super().__init__(document)
        self.out = None if out is None else Path(out)

    def __getattr__(self, name: str):
        try:
            return self[name]
        except KeyError:
            raise AttributeError(f"{type(self).__name__} has no attribute {name!r}; its entries: "
                                 f"{', '.join(self)}") from None

    def to_dict(self) -> dict:
        """The document as plain JSON data (non-finite floats as ``None``)."""
        from formation.output import json_ready

        return json_ready({k: v for k, v in self.items() if k not in self.transient})

    def rows(self) -> list[dict]:
        """One flat mapping per row of :meth:`to_frame`."""
        raise NotImplementedError

    def to_frame(self):
        """A pandas DataFrame of :meth:`rows` (pandas is not a dependency: install it)."""
        try:
            import pandas
        except ImportError:
            raise FormationError(f"{type(self).__name__}.to_frame needs pandas: pip install pandas") \
                from None
        return pandas.DataFrame(self.rows())


class CompareResult(StudyResult):
    """What :func:`formation.compare` returns: ``scenario``, ``budget``, ``seeds``, ``objective``,
    ``robust``, ``methods`` (one row per method: best / median / worst, feasible count,
    evaluations, wall time, per-seed values, best design) and ``histories`` (each method's
    best-so-far arrays per seed; not in :meth:`to_dict`)."""

    transient = ("histories",)

    def rows(self) -> list[dict]:
        """One row per method, without its per-seed values and best design."""
        return [{k: v for k, v in m.items() if k not in ("per_seed", "best_design")}
                for m in self["methods"]]


class ParetoResult(StudyResult):
    """What :func:`formation.pareto` returns: ``scenario``, ``objectives``, ``senses``,
    ``evaluations``, ``front`` (each point's ``design`` and ``objectives``), ``knee``,
    ``hypervolume`` and its history; with ``seeds > 1`` the spread over seeds and
    ``union_front`` (the same entries for the union of the seeds' fronts)."""

    def rows(self) -> list[dict]:
        """One row per front point (the union front over seeds): its objectives and design."""
        front = self["front"] if "front" in self else self["union_front"]["front"]
        return [{**point["objectives"], **{f"x{i + 1}": x for i, x in enumerate(point["design"])}}
                for point in front]
