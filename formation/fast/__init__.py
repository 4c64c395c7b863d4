"""Deprecated: the compiled backend moved to :mod:`formation.engine.fast` (0.x layout change).

``import formation.fast`` still works and forwards the public names
(``supports``, ``unsupported``, ``run``, ``warmup``, ``available``, ...) with a
:class:`DeprecationWarning`; import :mod:`formation.engine.fast` instead. The
submodules (``formation.fast.raised``, ``python -m formation.fast.aside``) are
not forwarded: they were never public.
"""

from __future__ import annotations

import warnings

from formation.engine import fast as _moved

warnings.warn("formation.fast moved to formation.engine.fast; import that instead "
              "(this alias will be removed)", DeprecationWarning, stacklevel=2)

__all__ = list(_moved.__all__)


def __getattr__(name: str):
    if name in _moved.__all__:
        return getattr(_moved, name)
    raise AttributeError(f"module 'formation.fast' has no attribute {name!r} "
                         f"(it moved to formation.engine.fast)")
