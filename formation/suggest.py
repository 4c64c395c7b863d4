""""Did you mean" for unknown names: a string helper every layer may use.

It lives at the bottom of the layers (docs/architecture.md, "Layers") so that
the contracts, the scenario layer and the analysis can word an unknown name's
error without importing the plug-in registry.
"""

from __future__ import annotations

import difflib


def suggest(name: str, known) -> str:
    """`` (did you mean 'x'?)`` for the closest known names, or an empty string."""
    close = difflib.get_close_matches(str(name), [str(k) for k in known], n=3, cutoff=0.6)
    if not close:
        return ""
    return " (did you mean " + " or ".join(repr(c) for c in close) + "?)"
