"""The orchestrator's errors, one type per cause, so that a caller (and ``vtim``'s exit status,
orchestrator/cli.py) can tell bad input from a run that failed. Each message names the
parameter, file or step, the value and what is allowed."""
from __future__ import annotations


class ScenarioError(ValueError):
    """The scenario is not valid; the message names the key, the value and what is allowed."""


class IrregularityError(ValueError):
    """An irregularity input that cannot be used (bad parameter, band, file)."""


class ProfileFormatError(IrregularityError):
    """A profile file that cannot be read; the message names the file and the line."""


class OutOfRangeError(IrregularityError):
    """A track position outside the range where an irregularity profile is defined."""


class UnresolvableBandError(IrregularityError):
    """Wavelengths too short for the time step of a run (see
    :func:`orchestrator.excitation.check_resolvable`)."""


class BuildError(RuntimeError):
    """An FMU could not be built."""


class FmuError(RuntimeError):
    """An FMU call failed; the message carries the FMU's own log lines."""


class InterfaceError(ValueError):
    """An FMU lacks what the coupling needs."""


class CouplingError(RuntimeError):
    """A coupled run could not go on; the message says where and why."""


class PlausibilityWarning(UserWarning):
    """Input that runs but is likely not what was meant (orchestrator.plausibility)."""
