"""formation-gusts: a worked example of a third-party plug-in distribution for formation.

Two plug-ins, registered in this distribution's own ``pyproject.toml``:

``wind-gusts`` (group ``formation.terms``)
    :class:`~formation_gusts.gusts.WindGusts`, a seeded wind-gust disturbance.
``procrustes-shape-error`` (group ``formation.metrics``)
    :class:`~formation_gusts.shape.ProcrustesShapeError`, the formation's
    rotation-free distance from its desired shape (result ``shape_error``, m).
"""

from .gusts import WindGusts
from .shape import ProcrustesShapeError, procrustes_distance

__all__ = ["WindGusts", "ProcrustesShapeError", "procrustes_distance"]
