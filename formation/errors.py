"""Error types the toolkit raises for bad input.

Every user-facing error carries where the problem is (a file and line, or a
command-line option) and a dotted path to the field, so the CLI can print it as
one line: ``file:line: dotted.path: what was expected``.
"""

from __future__ import annotations

import signal


class FormationError(Exception):
    """Base class of every error the toolkit reports to a user.

    Each concrete error also derives from ``ValueError`` (bad values) or
    ``RuntimeError`` (a plug-in's failure), so ``except ValueError`` catches
    bad input given through the API.
    """


class ScenarioError(FormationError, ValueError):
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

    def __reduce__(self):   # pickled whole (a process-pool or Dask worker's error)
        return type(self), (self.message, self.path, self.source, self.line), self.__dict__

    def __str__(self) -> str:
        where = self.source or "<scenario>"
        if self.line is not None:
            where = f"{where}:{self.line}"
        if self.path:
            return f"{where}: {self.path}: {self.message}"
        return f"{where}: {self.message}"


class FormationTypeError(FormationError, TypeError):
    """A value of the wrong type given through the Python API (``load_scenario(123)``)."""


class OutputError(FormationError, OSError):
    """An output path that is not, and does not lead to, a regular file (or nothing yet):
    a device, FIFO, socket, directory or dangling link is refused, never replaced."""


class RunFileError(FormationError, ValueError):
    """A file of a run directory that is not what formation wrote there: not a regular file,
    too large, not JSON, or of another shape."""


class PluginError(FormationError, ValueError):
    """A plug-in is unknown, broken, claimed twice, or its parameters are invalid."""


class DesignError(FormationError, ValueError):
    """A design vector has the wrong size or lies outside its bounds."""


UNREGISTERED = "an unregistered class"
"""What :class:`PluginFailure` names as the distribution of a class no entry point registered."""

_distribution_namer = None


def set_distribution_namer(namer) -> None:
    """Install ``namer(group, plugin) -> distribution``, used by :class:`PluginFailure`.

    The plug-in registry installs its own when it is imported: the engine,
    which raises the failure, never imports the registry (a higher layer,
    docs/architecture.md "Layers"); the registry names the distribution.
    """
    global _distribution_namer
    _distribution_namer = namer


def name_distribution(group: str, plugin: str) -> str:
    """The distribution that registered ``plugin`` in ``group``, or :data:`UNREGISTERED`."""
    namer = _distribution_namer
    return UNREGISTERED if namer is None else namer(group, plugin)


class AnimationError(FormationError):
    """The animation cannot be written (unknown format, ffmpeg missing)."""


class DesignTypeError(DesignError, FormationTypeError):
    """A design that is not an array of real numbers."""


class MetricNameError(FormationError, ValueError):
    """A metric name (or alias) that the scenario does not compute."""


class RobustError(FormationError, ValueError):
    """A robust option or section is invalid, or the scenario has no uncertainty."""


class ExtremesError(FormationError):
    """Start designs or extreme searches a study cannot use (``--init-from``, ``--extreme-share``)."""


class ParetoError(FormationError):
    """Objectives that the scenario does not compute, or too few of them."""


class RefinementError(FormationError):
    """A refinement a study cannot use (``--refine-share``)."""


class ReportError(FormationError):
    """The directory is not a run directory formation wrote."""


class RunError(FormationError, ValueError):
    """A directory that is not a run directory, or whose files cannot be read."""


class StudyError(FormationError, ValueError):
    """A run directory holds a different run, is in use, or its records cannot be read."""


class AnalysisError(FormationError):
    """The analysis cannot be done: no equilibrium, a bad option, an unusable scenario."""


class ExecutorError(FormationError, ValueError):
    """An executor cannot be set up (a bad --workers or --scheduler, Dask missing)."""


class ClusterFailure(FormationError, RuntimeError):
    """A cluster that joined but cannot run the work: no worker within ``--wait-workers``, or a
    worker without the toolkit (named by its address). Not bad input: the CLI exits 1."""


class PluginFailure(FormationError, RuntimeError):
    """A plug-in raised, or returned an array of the wrong shape, while simulating.

    Not bad input: the CLI reports it as one line and exits 1 (``--debug``
    shows the traceback, which is chained from the plug-in's exception).

    Parameters
    ----------
    place : str
        Where the component sits in the scenario (``controller.terms.swirl``).
    plugin : str
        Its ``kind:``.
    distribution : str or None
        The installed distribution that registered it; ``None``: named by
        :func:`name_distribution` from ``group`` and ``plugin``.
    what : str
        ``ExceptionType: message`` of what went wrong.
    group : str
        The plug-in's registry group (``terms``), when known.
    """

    def __init__(self, place: str, plugin: str, distribution: str | None, what: str, group: str = ""):
        if distribution is None:
            distribution = name_distribution(group, plugin)
        self.place, self.plugin, self.distribution, self.what = place, plugin, distribution, what
        self.group = group
        super().__init__(f"{place} ({plugin} from {distribution}): {what}")

    def __reduce__(self):   # pickled whole: a worker process's failure reaches the caller as itself
        return (type(self), (self.place, self.plugin, self.distribution, self.what, self.group),
                self.__dict__)


SIGNAL_NAMES = {signal.SIGINT: "SIGINT", signal.SIGTERM: "SIGTERM"}


class FlightError(FormationError, ValueError):
    """Flying cannot start: RotorPy (or a model it needs) missing, or a bad flight setting."""


class BudgetExhausted(Exception):
    """Raised by a problem's ``evaluate`` once the evaluation budget is spent (a signal between
    the problem and the optimiser that drives it, not an error: not a FormationError)."""


class NoKernel(Exception):
    """A component (or one of its options) that has no kernel; the message says which (raised
    by ``kernel_pack`` and the kernel resolution: the model then runs on numpy)."""


class StudyInterrupted(BaseException):
    """SIGINT or SIGTERM stopped a study at a batch boundary.

    A ``BaseException``, like ``KeyboardInterrupt``, so that no optimiser's
    ``except Exception`` swallows it. The CLI exits ``128 + signum``.

    Attributes
    ----------
    signum : int
    result : OptimisationResult or None
        The best so far (set once the study has stopped).
    out : Path or None
        The run directory, where result.json and best.yaml were written.
    """

    def __init__(self, signum: int):
        super().__init__(SIGNAL_NAMES.get(signum, f"signal {signum}"))
        self.signum = signum
        self.result = None
        self.out = None

    def __reduce__(self):
        return type(self), (self.signum,), self.__dict__    # with result and out

    @property
    def name(self) -> str:
        return SIGNAL_NAMES.get(self.signum, f"signal {self.signum}")

    @property
    def exit_code(self) -> int:
        return 128 + self.signum

    @property
    def what(self) -> str:
        """What stopped the study, as the CLI's line begins."""
        return f"interrupted by {self.name}"


class ExecutorLost(StudyInterrupted):
    """The executor went away mid-run: the Dask scheduler lost, no worker left, a local worker
    process killed (``BrokenProcessPool``).

    Handled as an interruption (a ``StudyInterrupted``): the batch in flight is dropped, the
    batches recorded so far are kept, result.json (``"interrupted": "executor lost"``) and
    best.yaml are written, and the same command resumes. The CLI exits 1.

    Parameters
    ----------
    reason : str
        What was lost, in one line (``lost the Dask scheduler tcp://...``).
    """

    def __init__(self, reason: str):
        BaseException.__init__(self, reason)
        self.signum = None
        self.reason = reason
        self.result = None
        self.out = None

    def __reduce__(self):
        return type(self), (self.reason,), self.__dict__

    @property
    def name(self) -> str:
        return "executor lost"

    @property
    def exit_code(self) -> int:
        return 1

    @property
    def what(self) -> str:
        return self.reason
