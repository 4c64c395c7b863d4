"""What one conformance check found: :class:`ConformanceReport`."""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass
class ConformanceReport:
    """What :func:`~formation.testing.check_plugin` checked (it raises on the first failure).

    Attributes
    ----------
    cls : type
    group : str
    configurations : list of dict
        Parameter sets the class was built with.
    checks : list of str
        Names of the checks that passed, in order.
    kernels : KernelReport or None
        The kernel comparisons :func:`~formation.testing.check_plugin` ran (a class with
        ``kernels``), else ``None``.
    """

    cls: type
    group: str
    configurations: list = field(default_factory=list)
    checks: list = field(default_factory=list)
    kernels: object = None

    def __str__(self) -> str:
        return (f"{self.cls.__name__} ({self.group}): {len(self.checks)} checks passed over "
                f"{len(self.configurations)} configuration(s)")
