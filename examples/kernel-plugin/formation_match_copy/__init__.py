"""formation-match-copy: the built-in ``leader-velocity-match`` term, re-written as a plug-in.

The term (:mod:`formation_match_copy.term`) and its compiled kernel
(:mod:`formation_match_copy.kernels`) use only the toolkit's public
contracts: :mod:`formation.interfaces`, :mod:`formation.params` and
:mod:`formation.kernels`. Importing this package does not import numba; the
kernel module is imported only when the compiled backend builds a loop.
"""

from .term import MatchCopy

__all__ = ["MatchCopy"]
