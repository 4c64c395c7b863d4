"""Read-only containers for what a :class:`~formation.scenario.loading.Scenario` exposes.

:func:`freeze` turns nested dicts into :class:`FrozenDict` (a read-only
mapping: ``frozen[key] = value`` raises ``TypeError``), lists into tuples
and numpy arrays into read-only copies. Unlike ``types.MappingProxyType``
a :class:`FrozenDict` pickles and deep-copies, so a scenario still travels
to worker processes.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any


class FrozenDict(Mapping):
    """A read-only mapping; equal to a dict with the same items.

    Parameters
    ----------
    items : mapping or iterable of pairs, optional
    """

    __slots__ = ("_data",)

    def __init__(self, items=()):
        object.__setattr__(self, "_data", dict(items))

    def __getitem__(self, key):
        return self._data[key]

    def __iter__(self):
        return iter(self._data)

    def __len__(self) -> int:
        return len(self._data)

    def __repr__(self) -> str:
        return f"FrozenDict({self._data!r})"

    def __setattr__(self, name, value):
        raise TypeError(f"{type(self).__name__} is read-only")

    def __reduce__(self):
        return (type(self), (self._data,))

    def thaw(self) -> dict:
        """A plain, mutable deep copy (nested ``FrozenDict`` and tuples become dicts and lists)."""
        return thaw(self)


def freeze(value: Any) -> Any:
    """``value`` with every dict made a :class:`FrozenDict`, every list a tuple, arrays read-only."""
    if isinstance(value, Mapping):
        return FrozenDict((key, freeze(item)) for key, item in value.items())
    if isinstance(value, (list, tuple)):
        return tuple(freeze(item) for item in value)
    if hasattr(value, "__array__") and hasattr(value, "setflags"):
        array = value.copy()
        array.setflags(write=False)
        return array
    return value


def thaw(value: Any) -> Any:
    """The inverse of :func:`freeze`: plain dicts and lists (arrays are copied, writeable)."""
    if isinstance(value, Mapping):
        return {key: thaw(item) for key, item in value.items()}
    if isinstance(value, tuple):
        return [thaw(item) for item in value]
    if hasattr(value, "__array__") and hasattr(value, "setflags"):
        return value.copy()
    return value
