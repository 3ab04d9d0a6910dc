"""What an irregularity input may be: its errors and warnings, and the number checks that raise them."""
from __future__ import annotations

import math

from ..errors import IrregularityError


class BandCutWarning(UserWarning):
    """Part of a wavelength band was cut because the run cannot resolve it."""


class ShortProfileWarning(UserWarning):
    """A generated profile is too short to contain the longest wavelengths of its band."""


def _positive(name: str, value: float) -> float:
    value = float(value)
    if not (math.isfinite(value) and value > 0.0):
        raise IrregularityError(f"`{name}` must be a finite number > 0, got {value!r}")
    return value


def _finite(name: str, value: float) -> float:
    value = float(value)
    if not math.isfinite(value):
        raise IrregularityError(f"`{name}` must be a finite number, got {value!r}")
    return value
