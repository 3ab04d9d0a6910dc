"""Track irregularity spectra (MODEL.md §6): one-sided G(n) in m²/(cycles/m) of the Chinese
ballastless-track, German, FRA and Sato spectra, and their band variance ∫G dn."""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..errors import IrregularityError


@dataclass(frozen=True)
class Psd:
    """A one-sided spatial PSD G(n) in m²/(cycles/m), valid for n_min ≤ n ≤ n_max (cycles/m).

    ``breakpoints`` are frequencies where G has kinks (piecewise fits); integration honours them.
    """

    name: str
    function: Callable[[np.ndarray], np.ndarray]
    n_min: float
    n_max: float
    description: str
    breakpoints: tuple[float, ...] = ()

    def __post_init__(self):
        if not (0.0 < self.n_min < self.n_max and math.isfinite(self.n_max)):
            raise IrregularityError(
                f"PSD {self.name!r}: need 0 < n_min < n_max, got n_min={self.n_min!r}, "
                f"n_max={self.n_max!r}")

    def __call__(self, n) -> np.ndarray:
        """G(n) in m²/(cycles/m); n in cycles/m (no range check: see ``band``)."""
        return self.function(np.asarray(n, dtype=float))

    @property
    def band(self) -> tuple[float, float]:
        """Valid wavelength band (λ_min, λ_max) in m."""
        return (1.0 / self.n_max, 1.0 / self.n_min)


_MM2 = 1e-6   # mm² → m²
_CM2 = 1e-4   # cm² → m²

# TB/T 3352-2014, vertical profile of ballastless high-speed track: G(n) = A / n**k in
# mm²/(1/m), n in 1/m (MODEL.md §6). Rows: (n_from, n_to, A, k).
_CHINA_PIECES = (
    (0.005, 0.0187, 1.0544e-5, 3.3891),
    (0.0187, 0.0474, 3.5588e-3, 1.9271),
    (0.0474, 0.1533, 1.9784e-2, 1.3643),
    (0.1533, 0.5, 3.9488e-4, 3.4516),
)


def china_ballastless(n: np.ndarray) -> np.ndarray:
    """TB/T 3352-2014 vertical profile, G(n) = A/nᵏ (4 pieces), converted to m²/(cycles/m).

    Valid for 0.005 ≤ n ≤ 0.5 cycles/m (wavelengths 2–200 m); the end pieces are extended
    outside, so check the band before relying on values there.
    """
    n = np.asarray(n, dtype=float)
    edges = [p[1] for p in _CHINA_PIECES[:-1]]
    i = np.searchsorted(edges, n, side="right")
    A = np.array([p[2] for p in _CHINA_PIECES])[i]
    k = np.array([p[3] for p in _CHINA_PIECES])[i]
    return _MM2 * A / n ** k


_GERMAN_OMEGA_C = 0.8246   # rad/m
_GERMAN_OMEGA_R = 0.0206   # rad/m
_GERMAN_A_V = {"low": 4.032e-7, "high": 1.080e-6}   # m·rad


def _german(a_v: float) -> Callable[[np.ndarray], np.ndarray]:
    def g(n):
        om = 2.0 * np.pi * np.asarray(n, dtype=float)
        s = a_v * _GERMAN_OMEGA_C**2 / ((om**2 + _GERMAN_OMEGA_R**2) * (om**2 + _GERMAN_OMEGA_C**2))
        return 2.0 * np.pi * s
    g.__doc__ = (f"German high-speed vertical spectrum, A_v = {a_v:g} m·rad: "
                 "S(Ω) = A_v Ω_c²/((Ω²+Ω_r²)(Ω²+Ω_c²)) m²/(rad/m), G(n) = 2π S(2πn).")
    return g


_FRA_K = 0.25
_FRA_OMEGA_C = 0.8245   # rad/m
_FRA_A_V = (1.2107, 1.0181, 0.6816, 0.5376, 0.2095, 0.0339)   # cm²·rad/m, classes 1..6


def _fra(a_v: float) -> Callable[[np.ndarray], np.ndarray]:
    def g(n):
        om = 2.0 * np.pi * np.asarray(n, dtype=float)
        s = _FRA_K * a_v * _FRA_OMEGA_C**2 / (om**2 * (om**2 + _FRA_OMEGA_C**2))   # cm²/(rad/m)
        return 2.0 * np.pi * _CM2 * s
    g.__doc__ = (f"US FRA vertical profile, A_v = {a_v:g} cm²·rad/m: "
                 "S(Ω) = k A_v Ω_c²/(Ω²(Ω²+Ω_c²)) cm²/(rad/m), G(n) = 2π S(2πn) in m².")
    return g


# Sato's short-wave spectrum of the rail running surface (Sato 1977, "Study on high-frequency
# vibrations in track operated with high-speed trains", Quarterly Reports of RTRI 18(3),
# 109-114; as tabulated in Zhai, "Vehicle-Track Coupled Dynamics", Springer 2020, §2.4):
# S(Ω) = A/Ω³ in m²/(rad/m), Ω in rad/m, with the roughness coefficient A from
# 4.15e-8 m·rad (a good rail) to 5.0e-7 m·rad (a poor one).
_SATO_A = {"good": 4.15e-8, "poor": 5.0e-7}   # m·rad


def _sato(a: float) -> Callable[[np.ndarray], np.ndarray]:
    def g(n):
        om = 2.0 * np.pi * np.asarray(n, dtype=float)
        return 2.0 * np.pi * a / om**3
    g.__doc__ = (f"Sato short-wave vertical spectrum, A = {a:g} m·rad: S(Ω) = A/Ω³ m²/(rad/m), "
                 "G(n) = 2π S(2πn).")
    return g


# Sato's formula comes without a band either. We use wavelengths 0.05–2 m: 2 m is where the
# Chinese spectrum (2–200 m) ends, so the two compose without overlap; 0.05 m is about three
# contact-patch lengths (the patch, ~15 mm long, averages shorter waves out, which a point
# contact does not model) and 1.9 kHz at 350 km/h. A choice, not the source's.
_SATO_BAND = (0.05, 2.0)

# The German spectra come without a band in the standard's formula. We use wavelengths
# 1–200 m: 200 m is the upper limit of the Chinese spectrum (so the two are compared over the
# same long waves; at 350 km/h it is 0.49 Hz, below the car-body bounce mode), and 1 m is the
# usual short-wave limit of track-geometry measurement from which these fits come (shorter
# waves are rail roughness/corrugation, described by other spectra). A choice, not the standard.
_GERMAN_BAND = (1.0, 200.0)
_FRA_BAND = (1.524, 304.8)   # 5–1000 ft, the standard's validity

PSDS: dict[str, Psd] = {
    "china-ballastless": Psd(
        "china-ballastless", china_ballastless, 1 / 200.0, 1 / 2.0,
        "TB/T 3352-2014 ballastless high-speed track, vertical profile, G(n)=A/n^k "
        "(4 pieces), wavelengths 2-200 m",
        breakpoints=tuple(p[1] for p in _CHINA_PIECES[:-1])),
    **{
        f"german-{level}": Psd(
            f"german-{level}", _german(a_v), 1 / _GERMAN_BAND[1], 1 / _GERMAN_BAND[0],
            f"German high-speed, {level} interference, vertical profile (A_v={a_v:g} m rad), "
            "wavelengths 1-200 m (band chosen by vtim, see irregularity.py)")
        for level, a_v in _GERMAN_A_V.items()
    },
    **{
        f"fra-{cls}": Psd(
            f"fra-{cls}", _fra(a_v), 1 / _FRA_BAND[1], 1 / _FRA_BAND[0],
            f"US FRA class {cls}, vertical profile (A_v={a_v:g} cm^2 rad/m), "
            "wavelengths 1.524-304.8 m")
        for cls, a_v in enumerate(_FRA_A_V, start=1)
    },
    **{
        f"sato-{level}": Psd(
            f"sato-{level}", _sato(a), 1 / _SATO_BAND[1], 1 / _SATO_BAND[0],
            f"Sato (1977) short-wave vertical irregularity, {level} rail (A={a:g} m rad), "
            "S=A/Omega^3, wavelengths 0.05-2 m (band chosen by vtim, see irregularity.py)")
        for level, a in _SATO_A.items()
    },
}


def psd(name: str | Psd) -> Psd:
    """The registered PSD called ``name`` (a :class:`Psd` is returned unchanged)."""
    if isinstance(name, Psd):
        return name
    try:
        return PSDS[name]
    except (KeyError, TypeError):
        raise IrregularityError(
            f"unknown PSD {name!r}; known names: {', '.join(sorted(PSDS))}") from None


def _check_band(spec: Psd, band) -> tuple[float, float]:
    """Validate a wavelength band (λ_min, λ_max) against the PSD's valid band."""
    if band is None:
        return spec.band
    try:
        lam_min, lam_max = (float(b) for b in band)
    except (TypeError, ValueError):
        raise IrregularityError(
            f"`band` must be (lambda_min, lambda_max) in m, got {band!r}") from None
    if not (math.isfinite(lam_min) and math.isfinite(lam_max) and 0.0 < lam_min < lam_max):
        raise IrregularityError(
            f"`band` must satisfy 0 < lambda_min < lambda_max (m), got {band!r}")
    valid_min, valid_max = spec.band
    tol = 1e-9
    if lam_min < valid_min * (1 - tol) or lam_max > valid_max * (1 + tol):
        raise IrregularityError(
            f"band {lam_min:g}-{lam_max:g} m is outside the valid band of PSD {spec.name!r}: "
            f"wavelengths {valid_min:g}-{valid_max:g} m")
    return (max(lam_min, valid_min), min(lam_max, valid_max))


# Gauss–Legendre nodes for integrating G over frequency cells.
_GL_X, _GL_W = np.polynomial.legendre.leggauss(6)


def _cell_integrals(g: Callable, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """∫_lo^hi G dn for each cell (6-point Gauss–Legendre); cells with hi ≤ lo give 0."""
    width = np.clip(hi - lo, 0.0, None)
    mid = 0.5 * (lo + hi)
    nodes = mid[:, None] + 0.5 * width[:, None] * _GL_X[None, :]
    safe = np.where(width[:, None] > 0, nodes, 1.0)
    return 0.5 * width * (g(safe) @ _GL_W)


def band_variance(spec: str | Psd, band=None) -> float:
    """Variance ∫G dn (m²) over a wavelength band (default: the valid band), MODEL.md §6."""
    from scipy.integrate import quad

    spec = psd(spec)
    lam_min, lam_max = _check_band(spec, band)
    a, b = 1.0 / lam_max, 1.0 / lam_min
    edges = [a, *[p for p in spec.breakpoints if a < p < b], b]
    total = 0.0
    for lo, hi in zip(edges[:-1], edges[1:]):
        # integrate in u = ln n: G(n) dn = G(e^u) e^u du, smooth for power laws
        val, _ = quad(lambda u: float(spec(np.exp(u))) * math.exp(u), math.log(lo), math.log(hi),
                      epsabs=0.0, epsrel=1e-10, limit=200)
        total += val
    return total


def band_rms(spec: str | Psd, band=None) -> float:
    """RMS sqrt(∫G dn) in m over a wavelength band (default: the valid band)."""
    return math.sqrt(band_variance(spec, band))
