"""The orchestrator's errors, one type per cause, so that a caller (and ``vtim``'s exit status,
orchestrator/cli.py) can tell bad input from a run that failed. Each message names the
parameter, file or step, the value and what is allowed.

Two families decide the exit status (docs/reliability.md):

* :class:`InputError` (exit 2): the input or the environment makes the command impossible, found
  before any work was done: a scenario key, a study file, a path that is a file, a folder that
  cannot be written, a corrupt or foreign file. Nothing is written.
* :class:`RunError` (exit 1): a run failed part-way; its files are kept and marked (a ``note``
  in results.h5).
"""
from __future__ import annotations


class InputError(ValueError):
    """Bad input: the message names the file or key, the value and what is allowed (exit 2)."""


class HostEnvironmentError(InputError):
    """A path, permission, free space or file of the machine that the command cannot use
    (exit 2): ``--out`` on a read-only file system, ``VTIM_CACHE`` a file, a truncated results.h5."""


class RunError(RuntimeError):
    """A run failed part-way; the message says where and why (exit 1)."""


class ScenarioError(InputError):
    """The scenario is not valid; the message names the key, the value and what is allowed."""


class IrregularityError(InputError):
    """An irregularity input that cannot be used (bad parameter, band, file)."""


class ProfileFormatError(IrregularityError):
    """A profile file that cannot be read; the message names the file and the line."""


class OutOfRangeError(IrregularityError):
    """A track position outside the range where an irregularity profile is defined."""


class UnresolvableBandError(IrregularityError):
    """Wavelengths too short for the time step of a run (see
    :func:`orchestrator.excitation.check_resolvable`)."""


class BuildError(InputError, RuntimeError):
    """An FMU could not be built (a build option out of its limits, the cache unusable)."""


class FmuError(InputError, RuntimeError):
    """An FMU call failed before the first step; the message carries the FMU's own log lines."""


class InterfaceError(InputError):
    """An FMU lacks what the coupling needs."""


class CouplingError(RunError):
    """A coupled run could not go on; the message says where and why."""


def describe_os_error(exc: OSError) -> str:
    """``exc`` in one line: the file, what went wrong (``strerror``), no exception type."""
    where = " -> ".join(str(name) for name in (exc.filename, exc.filename2) if name)
    what = exc.strerror or " ".join(str(exc).split()) or type(exc).__name__
    return f"{where}: {what}" if where else what


class PlausibilityWarning(UserWarning):
    """Input that runs but is likely not what was meant (orchestrator.plausibility)."""
