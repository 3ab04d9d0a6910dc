"""Deterministic irregularities: a harmonic, a cosine dip, a perfect rail; and the one method
(``at(x)``) that every irregularity gives the coupling."""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from ..errors import IrregularityError
from .checks import _finite, _positive


class Irregularity(Protocol):
    """What the coupling needs: r (m, positive downward) at track positions x (m)."""

    def at(self, x) -> np.ndarray | float: ...


def _shape_like(x, values):
    return float(values) if np.ndim(x) == 0 else values


@dataclass(frozen=True)
class Harmonic:
    """r(x) = amplitude·sin(2πx/wavelength + phase); amplitude ≥ 0 (m), wavelength > 0 (m)."""

    amplitude: float
    wavelength: float
    phase: float = 0.0

    def __post_init__(self):
        a = float(self.amplitude)
        if not (math.isfinite(a) and a >= 0.0):
            raise IrregularityError(f"`amplitude` must be a finite number >= 0 (m), got {self.amplitude!r}")
        object.__setattr__(self, "amplitude", a)
        object.__setattr__(self, "wavelength", _positive("wavelength", self.wavelength))
        object.__setattr__(self, "phase", _finite("phase", self.phase))

    @property
    def band(self) -> tuple[float, float]:
        return (self.wavelength, self.wavelength)

    def at(self, x):
        x = np.asarray(x, dtype=float)
        return _shape_like(x, self.amplitude * np.sin(2 * np.pi * x / self.wavelength + self.phase))


@dataclass(frozen=True)
class CosineDip:
    """r = depth/2·(1 − cos(2π(x − x0)/length)) on [x0, x0 + length], 0 elsewhere.

    depth (m) > 0 is a dip (downward); a negative depth gives a hump. ``band`` reports
    (length, length): the dip's content is concentrated around that wavelength.
    """

    depth: float
    length: float
    position: float = 0.0

    def __post_init__(self):
        object.__setattr__(self, "depth", _finite("depth", self.depth))
        object.__setattr__(self, "length", _positive("length", self.length))
        object.__setattr__(self, "position", _finite("position", self.position))

    @property
    def band(self) -> tuple[float, float]:
        return (self.length, self.length)

    def at(self, x):
        x = np.asarray(x, dtype=float)
        s = x - self.position
        inside = (s >= 0.0) & (s <= self.length)
        r = np.where(inside, 0.5 * self.depth * (1.0 - np.cos(2 * np.pi * s / self.length)), 0.0)
        return _shape_like(x, r)


@dataclass(frozen=True)
class NoIrregularity:
    """A perfectly smooth rail: r = 0 everywhere."""

    @property
    def band(self) -> None:
        return None

    def at(self, x):
        x = np.asarray(x, dtype=float)
        return _shape_like(x, np.zeros_like(x))


def harmonic(amplitude: float, wavelength: float, phase: float = 0.0) -> Harmonic:
    """A harmonic irregularity amplitude·sin(2πx/wavelength + phase) (m)."""
    return Harmonic(amplitude, wavelength, phase)


def cosine_dip(depth: float, length: float, position: float = 0.0) -> CosineDip:
    """A single cosine dip of ``depth`` (m) and ``length`` (m) starting at ``position`` (m)."""
    return CosineDip(depth, length, position)


def none() -> NoIrregularity:
    """No irregularity (r = 0)."""
    return NoIrregularity()
