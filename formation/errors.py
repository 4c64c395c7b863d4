"""Error types the toolkit raises for bad input.

Every user-facing error carries where the problem is (a file and line, or a
command-line option) and a dotted path to the field, so the CLI can print it as
one line: ``file:line: dotted.path: what was expected``.
"""

from __future__ import annotations


class FormationError(Exception):
    """Base class of every error the toolkit reports to a user."""


class ScenarioError(FormationError):
    """A scenario file, field or override is invalid.

    Parameters
    ----------
    message : str
        What was expected, in words.
    path : str, optional
        Dotted path of the offending field (``time.dt``, ``design[0].upper``).
    source : str, optional
        The file name, or ``--set`` for a command-line override.
    line : int, optional
        1-based line in ``source``.
    """

    def __init__(self, message: str, path: str = "", source: str = "", line: int | None = None):
        self.message = message
        self.path = path
        self.source = source
        self.line = line
        super().__init__(str(self))

    def __str__(self) -> str:
        where = self.source or "<scenario>"
        if self.line is not None:
            where = f"{where}:{self.line}"
        if self.path:
            return f"{where}: {self.path}: {self.message}"
        return f"{where}: {self.message}"


class PluginError(FormationError):
    """A plug-in is unknown, broken, claimed twice, or its parameters are invalid."""


class DesignError(FormationError):
    """A design vector has the wrong size or lies outside its bounds."""
