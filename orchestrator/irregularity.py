"""Rail irregularities: spectra, random samples, measured records, deterministic shapes.

Conventions (MODEL.md §1, §6): the profile r(x) is in metres, positive downward (a dip);
the spatial frequency n is in cycles/m, Ω = 2πn in rad/m; the public PSDs are one-sided
G(n) in m²/(cycles/m), with G(n) = 2π·S(Ω) for spectra the standards give in Ω. Wavelength
bands are written (λ_min, λ_max) in metres.

Everything the coupling needs from an irregularity is ``at(x)``: a vectorised evaluation at
track positions x (m). :class:`IrregularityProfile` (sampled or measured), :class:`Harmonic`,
:class:`CosineDip` and :class:`NoIrregularity` all provide it.
"""
from __future__ import annotations

import functools
import math
import re
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Protocol

import numpy as np

try:  # np.interp's compiled core, without its Python wrapper's checks (≈ 0.5 µs a call; real data only)
    from numpy._core.multiarray import interp as _interp
except ImportError:  # numpy < 2
    from numpy.core.multiarray import interp as _interp
# scipy.fft (whole-profile generation, lowpass), scipy.interpolate and scipy.ndimage
# (synthetic_record) and scipy.signal (band_limited) are imported where they are used: a run on
# a PSD rail needs none of them (≈ 0.2 s and ≈ 21 MB resident).

__all__ = [
    "IrregularityError", "ProfileFormatError", "OutOfRangeError", "UnresolvableBandError",
    "BandCutWarning", "ShortProfileWarning",
    "Psd", "PSDS", "psd", "band_variance", "band_rms",
    "IrregularityProfile", "generate_profile", "generate_components", "synthetic_record",
    "read_profile", "write_profile", "interpolate", "band_limited", "POINTS_PER_WAVELENGTH", "lowpass",
    "DEFAULT_STEPS_PER_WAVELENGTH", "resolvable_wavelength", "check_resolvable",
    "Irregularity", "Harmonic", "CosineDip", "NoIrregularity", "harmonic", "cosine_dip", "none",
]


# --------------------------------------------------------------------------- errors


class IrregularityError(ValueError):
    """An irregularity input that cannot be used (bad parameter, band, file)."""


class ProfileFormatError(IrregularityError):
    """A profile file that cannot be read; the message names the file and the line."""


class OutOfRangeError(IrregularityError):
    """A track position outside the range where an irregularity profile is defined."""


class UnresolvableBandError(IrregularityError):
    """Wavelengths too short for the time step of a run (see :func:`check_resolvable`)."""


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


# --------------------------------------------------------------------------- spectra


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


# --------------------------------------------------------------------------- profiles


def _readonly(a: np.ndarray) -> np.ndarray:
    """A read-only view of a private copy of ``a``. Only the view is read-only: np.interp
    copies a read-only array on every call (0.2 ms for 10 km of profile), so
    :func:`interpolate` works on the base, which nobody else holds."""
    view = np.array(a, dtype=float).view()
    view.setflags(write=False)
    return view


@dataclass(frozen=True, eq=False)
class IrregularityProfile:
    """A sampled profile r(x): x in m (strictly increasing), r in m, positive downward.

    Metadata: ``psd`` (name of the spectrum it was drawn from, or None for a measured record),
    ``seed``, ``band`` (λ_min, λ_max) in m of the wavelengths it contains (None if unknown),
    and a free-text ``source``.
    """

    x: np.ndarray
    r: np.ndarray
    psd: str | None = None
    seed: int | None = None
    band: tuple[float, float] | None = None
    source: str = ""

    def __post_init__(self):
        x = np.asarray(self.x, dtype=float)
        r = np.asarray(self.r, dtype=float)
        if x.ndim != 1 or x.size < 2:
            raise IrregularityError(f"`x` must be 1-D with at least 2 points, got shape {x.shape}")
        if r.shape != x.shape:
            raise IrregularityError(f"`r` must have the shape of `x` {x.shape}, got {r.shape}")
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(r))):
            bad = int(np.flatnonzero(~(np.isfinite(x) & np.isfinite(r)))[0])
            raise IrregularityError(f"profile has a non-finite value at index {bad}")
        steps = np.diff(x)
        if np.any(steps <= 0):
            bad = int(np.flatnonzero(steps <= 0)[0]) + 1
            raise IrregularityError(
                f"`x` must be strictly increasing; x[{bad}]={x[bad]!r} <= x[{bad - 1}]={x[bad - 1]!r}")
        if self.band is not None:
            lo, hi = (float(b) for b in self.band)
            if not 0 < lo < hi:
                raise IrregularityError(f"`band` must satisfy 0 < lambda_min < lambda_max, got {self.band!r}")
            object.__setattr__(self, "band", (lo, hi))
        object.__setattr__(self, "x", _readonly(x))
        object.__setattr__(self, "r", _readonly(r))

    @property
    def length(self) -> float:
        """x[-1] − x[0] in m."""
        return float(self.x[-1] - self.x[0])

    @property
    def dx(self) -> float:
        """Mean sample spacing in m."""
        return self.length / (self.x.size - 1)

    @property
    def is_uniform(self) -> bool:
        """True if the samples are equally spaced (to 1e-6 of the spacing)."""
        steps = np.diff(self.x)
        return bool(np.all(np.abs(steps - self.dx) <= 1e-6 * self.dx))

    @property
    def shortest_wavelength(self) -> float:
        """Shortest wavelength (m) the samples hold: the band's λ_min if known, else the
        record's own Nyquist wavelength 2·(largest spacing)."""
        return self.band[0] if self.band is not None else 2.0 * float(np.max(np.diff(self.x)))

    @functools.cached_property
    def dense(self) -> tuple[np.ndarray, np.ndarray]:
        """(x, r) that :meth:`at` interpolates linearly (writeable private arrays).

        A uniform profile with fewer than :data:`POINTS_PER_WAVELENGTH` samples per shortest
        wavelength is first reconstructed band-limited (see :func:`band_limited`) on a grid q
        times finer, the smallest whole q that gives that many: linear interpolation of the
        raw samples would put images of every wave at k/dx ± n (for a record at dx = 0.25 m
        run at 97 m/s a comb at 389 Hz and its harmonics); on the fine grid they sit at
        k·q/dx ± n with a relative amplitude ≤ (dx/(q λ_min))² ≈ 1e-3. Otherwise (and for a
        non-uniform record) the samples themselves.
        """
        q = refinement(self.dx, self.shortest_wavelength)
        if q <= 1 or not self.is_uniform:
            return self.x.base, self.r.base  # writeable: no copy in np.interp (see _readonly)
        return band_limited(self.x, self.r, q)

    def at(self, x) -> np.ndarray | float:
        """r at track positions x (m): linear interpolation of :attr:`dense` (the band-limited
        reconstruction of a coarse record); error outside [x[0], x[-1]]."""
        return interpolate(self, x)


POINTS_PER_WAVELENGTH = 32
"""Samples per shortest wavelength below which a uniform profile is reconstructed band-limited
before it is interpolated linearly (:attr:`IrregularityProfile.dense`): images left at
(1/32)² ≈ 1e-3 (−60 dB) of the shortest wave's amplitude, less for longer ones."""


def _mirrored(r: np.ndarray) -> np.ndarray:
    """Even extension of samples r: period 2(N−1), even about both ends (no jump to ring)."""
    return np.concatenate([r, r[-2:0:-1]])


def band_limited(x: np.ndarray, r: np.ndarray, q: int) -> tuple[np.ndarray, np.ndarray]:
    """Band-limited (trigonometric) interpolation of uniform samples r(x) onto x[0] + j·dx/q.

    The record is mirrored (even extension, period 2(N−1) samples, so its ends are not jumps)
    and resampled by zero-padding its spectrum (``scipy.signal.resample``, the Nyquist line
    split evenly): nothing is added above the record's own Nyquist wavenumber 1/(2dx), and the
    original samples are kept exactly. Returns new writeable arrays (x_fine, r_fine).
    """
    import scipy.signal

    n = r.size
    fine = scipy.signal.resample(_mirrored(r), 2 * (n - 1) * q)[: (n - 1) * q + 1]
    fine[::q] = r  # the samples themselves, exactly (resample keeps them to rounding)
    dx = (x[-1] - x[0]) / (n - 1)
    return x[0] + np.arange(fine.size) * (dx / q), fine


def interpolate(profile: IrregularityProfile, x) -> np.ndarray | float:
    """Linear interpolation of ``profile.dense`` at positions x (m), vectorised.

    Raises :class:`OutOfRangeError` naming the offending position and the profile's range if
    any x lies outside [x[0], x[-1]] (1 nm of slack for rounding).
    """
    xq = np.asarray(x, dtype=float)
    px, pr = profile.dense
    out = np.interp(xq, px, pr, left=np.nan, right=np.nan)
    if not math.isfinite(sum(out.ravel().tolist())):  # (a Python sum of a few floats beats numpy's)  # rare: find out why, with the slack for rounding
        lo, hi = profile.x[0], profile.x[-1]
        slack = 1e-9
        if not np.all(np.isfinite(xq)):
            raise OutOfRangeError("track position x contains NaN or inf")
        q_min, q_max = float(xq.min()), float(xq.max())
        if q_min < lo - slack or q_max > hi + slack:
            worst = q_min if q_min < lo - slack else q_max
            raise OutOfRangeError(
                f"track position x={worst:.6g} m is outside the profile range "
                f"[{lo:.6g}, {hi:.6g}] m ({profile.source or profile.psd or 'profile'})")
        out = np.interp(np.clip(xq, lo, hi), px, pr)
    return float(out) if out.ndim == 0 else out


def _band_lines(spec: Psd, band, length: float, dx: float, n_points: int):
    """Frequency lines k/(M dx), their cell powers P_k = ∫_cell∩band G dn and the FFT size M."""
    import scipy.fft

    lam_min, lam_max = band
    n_lo, n_hi = 1.0 / lam_max, 1.0 / lam_min
    m = scipy.fft.next_fast_len(n_points, real=True)
    dn = 1.0 / (m * dx)
    k_lo = max(1, int(math.floor(n_lo / dn - 0.5)))
    k_hi = min((m - 1) // 2, int(math.ceil(n_hi / dn + 0.5)))   # strictly below Nyquist
    k = np.arange(k_lo, k_hi + 1)
    lo = np.clip((k - 0.5) * dn, n_lo, n_hi)
    hi = np.clip((k + 0.5) * dn, n_lo, n_hi)
    power = _cell_integrals(spec.function, lo, hi)
    keep = power > 0
    return k[keep], power[keep], m, dn


def generate_profile(spec: str | Psd, length: float, dx: float, *, seed: int,
                     band: tuple[float, float] | None = None,
                     method: str = "ifft", stream: int = 0, oversample: int = 1) -> IrregularityProfile:
    """A random sample of the spectrum ``spec`` on x = 0, dx, …, ≤ length (m).

    Random-phase cosine sum (MODEL.md §6), r(x) = Σ_k √(2 P_k) cos(2π n_k x + φ_k),
    φ_k ~ U(0, 2π) from ``numpy.random.default_rng(seed)``, on the lines n_k = k/(M·dx) of an
    FFT of size M ≥ N (the number of points). P_k = ∫ G dn over line k's cell [n_k ± Δn/2] ∩
    band, i.e. G(n_k)·Δn integrated exactly rather than by the midpoint value, so the variance
    is ∫G dn over the band even where G is steep and Δn coarse. ``method="ifft"`` evaluates the
    sum with one inverse real FFT (5·10⁶ points in about a second); ``method="cosine"`` sums
    the cosines directly (O(N·lines), for checking) and gives the same sample for the same seed.

    ``band`` = (λ_min, λ_max) in m, default the PSD's valid band; it must lie inside it and
    λ_min ≥ 2·dx. A profile shorter than λ_max cannot hold the longest waves, which is reported
    by a :class:`ShortProfileWarning`: their power goes onto the longest line the profile has
    (wavelength ≈ its length) or, below half that line's frequency, is lost.

    ``stream`` k > 0 draws the phases from ``default_rng([seed, k])`` instead: an independent
    sample for the k-th component of a sum (:func:`generate_components`). ``oversample`` q
    evaluates the same cosine sum (same lines, same phases) on the q times finer grid dx/q,
    one IFFT of size q·M: the sample of (spec, length, dx, seed) seen at more points.
    """
    spec = psd(spec)
    length = _positive("length", length)
    dx = _positive("dx", dx)
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise IrregularityError(f"`seed` must be an integer >= 0, got {seed!r}")
    if method not in ("ifft", "cosine"):
        raise IrregularityError(f"`method` must be 'ifft' or 'cosine', got {method!r}")
    for name, value, least in (("stream", stream, 0), ("oversample", oversample, 1)):
        if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)) or value < least:
            raise IrregularityError(f"`{name}` must be an integer >= {least}, got {value!r}")
    lam_min, lam_max = _check_band(spec, band)
    if lam_min < 2.0 * dx * (1 - 1e-12):
        raise IrregularityError(
            f"dx={dx:g} m cannot represent the shortest wavelength {lam_min:g} m of the band; "
            f"need dx <= lambda_min/2 = {lam_min / 2:g} m")
    n_points = int(math.floor(length / dx + 1e-9)) + 1
    if n_points < 2:
        raise IrregularityError(f"`length`={length:g} m must be at least `dx`={dx:g} m")

    k, power, m, dn = _band_lines(spec, (lam_min, lam_max), length, dx, n_points)
    if 1.0 / dn < lam_max:
        total = band_variance(spec, (lam_min, lam_max))
        lost = max(0.0, 1.0 - power.sum() / total)
        warnings.warn(
            f"profile length {n_points * dx:g} m is shorter than the longest wavelength of the "
            f"band ({lam_max:g} m): its longest line is {1 / dn:g} m, the power of longer waves "
            f"is lumped onto it or lost ({100 * lost:.1f} % of the band variance lost)",
            ShortProfileWarning, stacklevel=2)
    if k.size == 0:
        raise IrregularityError(
            f"no frequency line of a {n_points * dx:g} m profile falls in the band "
            f"{lam_min:g}-{lam_max:g} m; make the profile longer")
    rng = np.random.default_rng(int(seed) if stream == 0 else [int(seed), int(stream)])
    phase = rng.uniform(0.0, 2.0 * np.pi, size=k.size)
    amp = np.sqrt(2.0 * power)
    q = int(oversample)
    n_out = (n_points - 1) * q + 1
    x = np.arange(n_out) * (dx / q)

    if method == "ifft":
        import scipy.fft

        coef = np.zeros(m * q // 2 + 1, dtype=complex)
        coef[k] = 0.5 * m * q * amp * np.exp(1j * phase)
        r = scipy.fft.irfft(coef, n=m * q)[:n_out]
    else:
        r = np.empty(n_out)
        w = 2.0 * np.pi * k * dn
        chunk = max(1, 2_000_000 // k.size)
        for s in range(0, n_out, chunk):
            xs = x[s:s + chunk]
            r[s:s + chunk] = np.cos(np.outer(xs, w) + phase) @ amp
    extra = (f", stream={stream}" if stream else "") + (f", oversample={q}" if q > 1 else "")
    return IrregularityProfile(
        x=x, r=r, psd=spec.name, seed=int(seed), band=(lam_min, lam_max),
        source=f"generate_profile({spec.name!r}, method={method!r}{extra})")


def refinement(dx: float, shortest_wavelength: float) -> int:
    """The smallest whole factor q for which dx/q gives :data:`POINTS_PER_WAVELENGTH` points per
    ``shortest_wavelength`` (1 where dx already does)."""
    return math.ceil(POINTS_PER_WAVELENGTH * dx / shortest_wavelength - 1e-9)


def _default_dx(band: tuple[float, float]) -> float:
    """Sample spacing (m) of a generated profile whose shortest wavelength is band[0]:
    10 points per shortest wavelength, at most 0.05 m."""
    return min(0.05, band[0] / 10)


def _component_bands(specs, bands) -> tuple[list[Psd], list[tuple[float, float]]]:
    """The spectra of a sum and their bands, checked: one band per spectrum (default each one's
    valid band), inside its valid band, no two overlapping (they may touch)."""
    specs = [psd(s) for s in ([specs] if isinstance(specs, (str, Psd)) else list(specs))]
    if not specs:
        raise IrregularityError("`psd` needs at least one spectrum name")
    bands = [None] * len(specs) if bands is None else list(bands)
    if len(bands) != len(specs):
        raise IrregularityError(f"`band_m` needs one band per spectrum ({len(specs)}), got {len(bands)}")
    bands = [_check_band(spec, band) for spec, band in zip(specs, bands)]
    order = sorted(range(len(bands)), key=lambda i: bands[i][0])
    for a, b in zip(order[:-1], order[1:]):
        if bands[b][0] < bands[a][1] * (1 - 1e-9):
            raise IrregularityError(
                f"bands overlap: {specs[a].name} {bands[a][0]:g}-{bands[a][1]:g} m and {specs[b].name} "
                f"{bands[b][0]:g}-{bands[b][1]:g} m; each spectrum needs its own band")
    return specs, bands


def generate_components(specs, length: float, *, seed: int, bands=None,
                        dx: float | None = None, dense: bool = True) -> IrregularityProfile:
    """The sum of independent samples of several spectra, each over its own band (MODEL.md §6).

    ``specs``: PSD names (or :class:`Psd`); ``bands``: one (λ_min, λ_max) per spectrum (default
    each one's valid band); bands may touch but not overlap, so the sum's PSD is each
    component's PSD on its band. Seeds: component 0 is drawn exactly as
    ``generate_profile(specs[0], seed=seed)`` (a one-spectrum scenario keeps its rail), component
    k ≥ 1 from ``default_rng([seed, k])``: one seed defines the whole rail, and adding a component
    leaves the others unchanged. Each component is drawn at its own spacing (``dx`` if given,
    else 10 points per its shortest wavelength, at most 0.05 m) and evaluated exactly on the finest of them (the same
    cosine sum, ``oversample``), so the long waves are the same sample as on their own.
    With ``dense`` that grid is refined further, by the smallest whole factor that gives
    :data:`POINTS_PER_WAVELENGTH` points per shortest wavelength, so that the profile is
    interpolated linearly without a band-limited reconstruction (exact, and cheaper).
    """
    specs, bands = _component_bands(specs, bands)
    spacings = [_positive("dx", dx) if dx is not None else _default_dx(band) for band in bands]
    fine = min(spacings)
    if dense:
        fine /= refinement(fine, min(b[0] for b in bands))
    parts = []
    for k, (spec, band, own) in enumerate(zip(specs, bands, spacings)):
        q = max(1, int(round(own / fine)))
        if abs(q * fine - own) > 1e-9 * own:   # not a whole multiple: draw it on the fine grid
            own, q = fine, 1
        parts.append(generate_profile(spec, length, own, seed=seed, band=band, stream=k, oversample=q))
    if len(parts) == 1:
        return parts[0]
    n = min(p.x.size for p in parts)   # (the grids agree up to a point at the far end)
    return IrregularityProfile(
        x=parts[0].x[:n], r=sum(p.r[:n] for p in parts), psd="+".join(s.name for s in specs), seed=int(seed),
        band=(min(b[0] for b in bands), max(b[1] for b in bands)),
        source="generate_components(" + ", ".join(
            f"{s.name!r} {b[0]:g}-{b[1]:g} m" for s, b in zip(specs, bands)) + f", seed={seed})")


def synthetic_record(length_km: float = 50.0, dx: float = 0.25, seed: int = 0, *,
                     quality_sigma: float = 0.3,
                     quality_length: float = 2000.0) -> IrregularityProfile:
    """A long non-stationary record for the TIPM demo (MODEL.md §6 items 1–5).

    r(x) = q(x)·r₀(x): r₀ is a sample of the Chinese ballastless spectrum (2–200 m) and q a
    track-quality factor varying slowly along the line, q = exp(σ·g(x)) with g a smooth
    Gaussian process (unit variance, Gaussian correlation exp(−Δx²/(2ℓ²)), ℓ =
    ``quality_length`` m), so q is lognormal (σ = ``quality_sigma``) on the km scale. q is
    scaled so that mean(q²) = 1 over the record: the whole record keeps the spectrum's
    variance, while the PSDs of segments of ~ℓ length scatter by factors of about e^{±2σ},
    i.e. really have a distribution. Because q varies over ≫ 200 m, multiplying by it barely
    moves power across frequencies. Set quality_sigma=0 for a stationary record.
    """
    length = _positive("length_km", length_km) * 1e3
    sigma = float(quality_sigma)
    if not (math.isfinite(sigma) and sigma >= 0.0):
        raise IrregularityError(f"`quality_sigma` must be a finite number >= 0, got {quality_sigma!r}")
    ell = _positive("quality_length", quality_length)
    base = generate_profile("china-ballastless", length, dx, seed=seed)
    # g on a coarse grid (ℓ/10): white noise smoothed by a Gaussian kernel of std ℓ/√2 gives
    # correlation exp(−Δx²/(2ℓ²)); then a cubic spline to the fine grid.
    rng = np.random.default_rng([int(seed), 1])   # independent of the phases of r₀
    h = ell / 10.0
    pad = 5 * ell
    xc = np.arange(-pad, base.x[-1] + pad + h, h)
    import scipy.interpolate
    import scipy.ndimage

    g = scipy.ndimage.gaussian_filter1d(rng.standard_normal(xc.size), sigma=ell / math.sqrt(2) / h,
                                        mode="wrap", truncate=5.0)
    inside = (xc >= 0) & (xc <= base.x[-1])
    g = (g - g[inside].mean()) / g[inside].std()
    gx = scipy.interpolate.CubicSpline(xc, g)(base.x)
    q = np.exp(sigma * gx)
    q /= math.sqrt(np.mean(q**2))
    return IrregularityProfile(
        x=base.x, r=q * base.r, psd="china-ballastless", seed=int(seed), band=base.band,
        source=(f"synthetic_record(length_km={length_km:g}, dx={dx:g}, seed={seed}, "
                f"quality_sigma={sigma:g}, quality_length={ell:g})"))


# --------------------------------------------------------------------------- files

_X_UNITS = {"m": 1.0, "km": 1e3, "mm": 1e-3}
_R_UNITS = {"mm": 1e-3, "m": 1.0}
_HEADER_TAG = "vtim irregularity profile"
_SPLIT = re.compile(r"\s*,\s*|\s+")


def _unit(kind: str, given: str | None, from_header: str | None, table: dict, default: str,
          path: Path) -> float:
    if given is not None and given not in table:
        raise IrregularityError(f"`{kind}` must be one of {', '.join(table)}, got {given!r}")
    if given is not None and from_header is not None and given != from_header:
        raise ProfileFormatError(
            f"{path}: `{kind}`={given!r} contradicts the file header, which says {from_header!r}")
    return table[given or from_header or default]


def read_profile(path, *, x_unit: str | None = None, r_unit: str | None = None) -> IrregularityProfile:
    """Read a measured (or written) profile: two columns x, r per line.

    Columns are separated by whitespace or a comma; '#' starts a comment; blank lines are
    skipped. Units: x in ``x_unit`` (m, km, mm; default m), r in ``r_unit`` (mm or m; default
    mm), unless the file has a header written by :func:`write_profile`, whose units and
    metadata are used (an explicit unit that contradicts it is an error). Errors
    (:class:`ProfileFormatError`) name the file and line: a non-numeric field, NaN/inf, a
    wrong number of columns, x not strictly increasing, fewer than two points.
    """
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise ProfileFormatError(f"{path}: cannot read the profile file ({exc.strerror})") from None
    header: dict[str, tuple[str, int]] = {}
    is_vtim = False
    xs, rs = [], []
    last_x, last_line = -math.inf, 0
    for lineno, raw in enumerate(text.splitlines(), start=1):
        body, _, comment = raw.partition("#")
        if comment and not xs:
            c = comment.strip()
            if c == _HEADER_TAG:
                is_vtim = True
            elif is_vtim and ":" in c:
                key, _, value = c.partition(":")
                header[key.strip()] = (value.strip(), lineno)
        body = body.strip()
        if not body:
            continue
        fields = _SPLIT.split(body)
        if len(fields) != 2 or any(f == "" for f in fields):
            raise ProfileFormatError(
                f"{path}, line {lineno}: expected 2 columns (x, r), found {len(fields)}: {raw.strip()!r}")
        try:
            x, r = float(fields[0]), float(fields[1])
        except ValueError:
            raise ProfileFormatError(
                f"{path}, line {lineno}: non-numeric value in {raw.strip()!r}") from None
        if not (math.isfinite(x) and math.isfinite(r)):
            raise ProfileFormatError(f"{path}, line {lineno}: NaN or inf in {raw.strip()!r}")
        if x <= last_x:
            raise ProfileFormatError(
                f"{path}, line {lineno}: x={x!r} is not greater than x={last_x!r} on line "
                f"{last_line}; x must be strictly increasing")
        last_x, last_line = x, lineno
        xs.append(x)
        rs.append(r)
    if len(xs) < 2:
        raise ProfileFormatError(f"{path}: need at least 2 data lines, found {len(xs)}")

    def meta(key, convert):
        if key not in header or header[key][0] in ("", "None"):
            return None
        value, lineno = header[key]
        try:
            return convert(value)
        except ValueError:
            raise ProfileFormatError(f"{path}, line {lineno}: bad header value {key}: {value!r}") from None

    fx = _unit("x_unit", x_unit, meta("x_unit", str), _X_UNITS, "m", path)
    fr = _unit("r_unit", r_unit, meta("r_unit", str), _R_UNITS, "mm", path)
    band = meta("band_m", lambda v: tuple(float(b) for b in v.split()))
    if band is not None and len(band) != 2:
        raise ProfileFormatError(f"{path}, line {header['band_m'][1]}: band_m needs 2 values")
    return IrregularityProfile(
        x=np.array(xs) * fx, r=np.array(rs) * fr, psd=meta("psd", str), seed=meta("seed", int),
        band=band, source=meta("source", str) or str(path))


def write_profile(profile: IrregularityProfile, path, *, r_unit: str = "mm") -> Path:
    """Write ``profile`` as text that :func:`read_profile` reads back (x in m, r in ``r_unit``).

    The header comment states the units (r in mm by default), the sign convention and the
    metadata; values are written with 17 significant digits, so a round trip is exact up to the
    unit conversion.
    """
    if r_unit not in _R_UNITS:
        raise IrregularityError(f"`r_unit` must be one of {', '.join(_R_UNITS)}, got {r_unit!r}")
    path = Path(path)
    band = "None" if profile.band is None else f"{profile.band[0]!r} {profile.band[1]!r}"
    header = "\n".join([
        _HEADER_TAG,
        f"columns: x [m], r [{r_unit}] (r positive downward, a dip)",
        "x_unit: m",
        f"r_unit: {r_unit}",
        f"psd: {profile.psd}",
        f"seed: {profile.seed}",
        f"band_m: {band}",
        f"source: {profile.source}".replace("\n", " "),
    ])
    data = np.column_stack([profile.x, profile.r / _R_UNITS[r_unit]])
    np.savetxt(path, data, fmt="%.17g", header=header, comments="# ")
    return path


# --------------------------------------------------------------------------- resolvability

DEFAULT_STEPS_PER_WAVELENGTH = 10
"""Time steps per shortest wavelength. At 10 steps per period the average-acceleration
Newmark scheme's period error is (ωΔt)²/12 ≈ 3 % and linear interpolation of the excitation
between steps keeps ≈ 97 % of its amplitude; fewer steps distort the short waves visibly."""


def resolvable_wavelength(speed: float, dt: float,
                          steps_per_wavelength: float = DEFAULT_STEPS_PER_WAVELENGTH) -> float:
    """Shortest wavelength (m) a run at ``speed`` (m/s) with step ``dt`` (s) resolves: s·v·Δt."""
    speed = _positive("speed", speed)
    dt = _positive("dt", dt)
    steps = _positive("steps_per_wavelength", steps_per_wavelength)
    return steps * speed * dt


def _band_of(source) -> tuple[float, float] | None:
    if source is None or isinstance(source, NoIrregularity):
        return None
    if isinstance(source, Psd):
        return source.band
    if isinstance(source, IrregularityProfile):
        if source.band is not None:
            return source.band
        return (source.shortest_wavelength, max(source.length, source.shortest_wavelength))
    if hasattr(source, "band"):
        return source.band
    try:
        lo, hi = (float(b) for b in source)
    except (TypeError, ValueError):
        raise IrregularityError(
            f"cannot find a wavelength band in {source!r}; pass (lambda_min, lambda_max) in m, "
            "a Psd, a profile or an irregularity") from None
    if not 0 < lo <= hi:
        raise IrregularityError(f"band must satisfy 0 < lambda_min <= lambda_max, got {source!r}")
    return (lo, hi)


def check_resolvable(source, speed: float, dt: float, *,
                     steps_per_wavelength: float = DEFAULT_STEPS_PER_WAVELENGTH,
                     mode: str = "refuse") -> tuple[float, float] | None:
    """Check that a run at ``speed`` (m/s), step ``dt`` (s) resolves the band of ``source``.

    ``source``: a band (λ_min, λ_max) in m, a :class:`Psd`, a profile (its band; a measured
    record's shortest wavelength is 2× its largest spacing) or a deterministic irregularity.
    The limit is λ_lim = steps_per_wavelength·v·Δt (default 10 steps, see
    :data:`DEFAULT_STEPS_PER_WAVELENGTH`). If λ_min ≥ λ_lim the band is returned unchanged.
    Otherwise ``mode="refuse"`` raises :class:`UnresolvableBandError`; ``mode="cut"`` returns
    (λ_lim, λ_max) with a :class:`BandCutWarning` saying what was cut and why (use
    :func:`lowpass` to cut an existing profile); if nothing is left it raises too.
    Returns None for :func:`none`.
    """
    if mode not in ("refuse", "cut"):
        raise IrregularityError(f"`mode` must be 'refuse' or 'cut', got {mode!r}")
    limit = resolvable_wavelength(speed, dt, steps_per_wavelength)
    band = _band_of(source)
    if band is None:
        return None
    lam_min, lam_max = band
    if lam_min >= limit * (1 - 1e-12):
        return band
    why = (f"at v={speed:g} m/s and dt={dt:g} s a wavelength needs >= {steps_per_wavelength:g} "
           f"steps, so wavelengths below {limit:.4g} m are not resolved")
    if mode == "refuse" or limit >= lam_max:
        raise UnresolvableBandError(
            f"band {lam_min:.4g}-{lam_max:.4g} m cannot be run: {why}; reduce dt to "
            f"<= {lam_min / (steps_per_wavelength * speed):.3g} s, or cut the band "
            "(mode='cut')" + ("" if mode == "refuse" else "; nothing of the band would remain"))
    warnings.warn(f"cut wavelengths {lam_min:.4g}-{limit:.4g} m from the band "
                  f"{lam_min:.4g}-{lam_max:.4g} m: {why}", BandCutWarning, stacklevel=2)
    return (limit, lam_max)


def lowpass(profile: IrregularityProfile, lambda_min: float) -> IrregularityProfile:
    """Remove wavelengths shorter than ``lambda_min`` (m) from a uniformly sampled profile.

    FFT filter with a sharp cut at n = 1/λ_min; the record is mirrored (even extension) first
    so that its ends do not act as jumps and ring. Returns a new profile whose band's λ_min is
    ``lambda_min``.
    """
    lambda_min = _positive("lambda_min", lambda_min)
    if not profile.is_uniform:
        raise IrregularityError("lowpass needs a uniformly sampled profile; resample it first")
    if profile.band is None and lambda_min >= profile.length:
        raise IrregularityError(
            f"`lambda_min`={lambda_min:g} m is not shorter than the profile ({profile.length:g} m); "
            "nothing would remain")
    if profile.band is not None and lambda_min >= profile.band[1]:
        raise IrregularityError(
            f"`lambda_min`={lambda_min:g} m removes the whole band {profile.band[0]:g}-"
            f"{profile.band[1]:g} m of the profile")
    import scipy.fft

    n = profile.r.size
    ext = _mirrored(profile.r)
    spec = scipy.fft.rfft(ext)
    freq = scipy.fft.rfftfreq(ext.size, d=profile.dx)
    spec[freq > 1.0 / lambda_min] = 0.0
    r = scipy.fft.irfft(spec, n=ext.size)[:n]
    lam_max = profile.band[1] if profile.band is not None else profile.length
    lam_lo = lambda_min if profile.band is None else max(lambda_min, profile.band[0])
    return IrregularityProfile(
        x=profile.x, r=r, psd=profile.psd, seed=profile.seed, band=(lam_lo, max(lam_max, lam_lo)),
        source=f"lowpass({profile.source or 'profile'}, lambda_min={lambda_min:g})")


# --------------------------------------------------------------------------- deterministic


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


# --------------------------------------------------------------------------- block generation

BLOCK_FILTER_WAVELENGTHS = 16
"""Length of a component's shaping filter in longest wavelengths of its band: its spectrum is
the band's √G sampled every 1/(16 λ_max), so the lowest octave holds ≥ 16 lines."""


def _tukey(m: int, alpha: float) -> np.ndarray:
    """The symmetric Tukey (tapered cosine) window of m ≥ 2 points, 0 < alpha < 1: the
    expression of ``scipy.signal.windows.tukey(m, alpha)``, operation for operation, so the
    same values bit for bit (tests/test_constant_memory.py checks it). Written out because
    ``scipy.signal.windows`` cannot be imported without the whole of ``scipy.signal``, which
    costs a run ≈ 24 MB resident and 0.3–0.5 s, for this one window."""
    n = np.arange(0, m, dtype=np.float64)
    width = int(math.floor(alpha * (m - 1) / 2.0))
    w = np.ones(m)
    w[:width + 1] = 0.5 * (1 + np.cos(np.pi * (-1 + 2.0 * n[:width + 1] / alpha / (m - 1))))
    w[m - width - 1:] = 0.5 * (1 + np.cos(np.pi * (-2.0 / alpha + 1 + 2.0 * n[m - width - 1:] / alpha / (m - 1))))
    return w


@functools.lru_cache(maxsize=8)
def _shaping_filter(spec: Psd, band: tuple[float, float], dx: float) -> np.ndarray:
    """FIR h whose response to unit white noise at spacing dx has the one-sided PSD G on
    ``band`` and nothing outside: |H(n_k)|² = (∫_cell∩band G dn / Δn) / (2 dx) on the lines
    n_k = k/(M dx) (frequency sampling, the cell integrals of :func:`_band_lines`), zero phase,
    centred, and tapered (Tukey, 20 %) so that its truncation does not ripple the spectrum.

    Cached (read-only): the scenario's checks and the run make the same rail two or three
    times in one ``vtim run``, and this is the costly part of making it (≈ 12 ms and ≈ 10 MB
    of temporaries for M = 65,536)."""
    m = 1 << math.ceil(math.log2(BLOCK_FILTER_WAVELENGTHS * band[1] / dx))
    dn = 1.0 / (m * dx)
    k = np.arange(m // 2 + 1)
    lo = np.clip((k - 0.5) * dn, 1.0 / band[1], 1.0 / band[0])
    hi = np.clip((k + 0.5) * dn, 1.0 / band[1], 1.0 / band[0])
    gain = np.sqrt(_cell_integrals(spec.function, lo, hi) / dn / (2.0 * dx))
    h = np.roll(np.fft.irfft(gain, n=m), m // 2)  # (scipy.fft.irfft's floats, bit for bit: the same pocketfft)
    h *= _tukey(m, 0.2)
    h.setflags(write=False)
    return h


@functools.lru_cache(maxsize=8)
def _filter_spectrum(spec: Psd, band: tuple[float, float], dx: float) -> np.ndarray:
    """H, the spectrum of :func:`_shaping_filter` on the 2M-point FFT grid of the blocks'
    overlap-save (cached and read-only, like the filter: shared by every profile of it)."""
    h = _shaping_filter(spec, band, dx)
    spectrum = np.fft.rfft(h, 2 * h.size)
    spectrum.setflags(write=False)
    return spectrum


class _BlockComponent:
    """One spectrum of a :class:`BlockProfile`: unit white noise w_i at x_i = i·dx, drawn per
    block of ``noise_block`` samples from ``default_rng([seed, k, b])`` (b folded to ≥ 0),
    filtered by :func:`_shaping_filter` (M taps) in blocks of ``block`` = 2M samples, each by
    overlap-save with FFTs of 2M points (two segments of M + 1 outputs).

    Memory (M = 65,536: 6 MB, and 1.5 MB of filter and its spectrum, cached and shared): one
    FFT segment (2M floats), its spectrum (M + 1 complex) and the kept blocks' (x, r) of
    2M + 1 floats each. They are made, and made resident, at the first block (a profile that is only
    checked costs nothing), then refilled in place (numpy.fft and Generator ``out=``), so that
    making a block far along allocates nothing large: allocating afresh
    (scipy.signal.fftconvolve, ≈ 8 MB of temporaries) left the allocator holding ≈ 13 MB more
    from the first block made after the start on. The noise is drawn straight into the
    segment (the samples of a seeding unit before the ones needed are drawn into the spectrum's
    buffer, free at that moment, and dropped: a Generator's draws in pieces are its draws at
    once), and a block's x is rewritten from the x of the block its slot held before.
    ``slots`` blocks are kept, at least :attr:`BlockProfile.CACHED_BLOCKS`, more (up to
    :attr:`BlockProfile.MAX_CACHED_BLOCKS`) when one lookup needs more (wheels spread over
    more than a block): a fixed number, whatever the distance.
    """

    def __init__(self, spec: Psd, band, dx: float, seed: int, k: int, slots: int):
        self.spec, self.band, self.dx, self.seed, self.k, self.slots = spec, band, dx, seed, k, slots
        self.filter = _shaping_filter(spec, band, dx)
        m = self.filter.size
        self.noise_block = 4 * m  # the noise's seeding unit (defines the rail)
        self.block = 2 * m  # the unit generated and kept (small: a small transient)
        self._segment = self._product = None  # made at the first block, with the first slots
        self._free: list[tuple[np.ndarray, np.ndarray]] = []  # slots made and not holding a block
        self._cache: dict[int, tuple[np.ndarray, np.ndarray]] = {}  # block → its (x, r) slot, oldest first
        self._last = None  # (x_lo, x_hi, x, r) of the block used last: the fast path of at()

    def _noise(self, start: int, out: np.ndarray) -> np.ndarray:
        """White noise w_i, i = start … start + out.size − 1, written into ``out``."""
        size, count = self.noise_block, out.size
        first, last = start // size, (start + count - 1) // size
        scratch = self._product.view(float)  # free while the noise is drawn
        for b in range(first, last + 1):
            key = 2 * b if b >= 0 else -2 * b - 1  # ℤ → ℕ for the seed sequence
            rng = np.random.default_rng([self.seed, self.k, key])
            lo, hi = max(start, b * size), min(start + count, (b + 1) * size)
            skip = lo - b * size
            while skip:  # the unit's samples before lo: drawn and dropped
                n = min(skip, scratch.size)
                rng.standard_normal(out=scratch[:n])
                skip -= n
            rng.standard_normal(out=out[lo - start:hi - start])
        return out

    def _slot(self) -> tuple[np.ndarray, np.ndarray]:
        """A slot for a block: a free one (``slots`` of them are made at the first block), a
        new one if ``slots`` was raised, else the oldest block's."""
        if self._segment is None:
            m = self.filter.size
            self._segment = np.full(2 * m, np.nan)  # the noise one segment reads, then its filtered output
            self._product = np.full(m + 1, np.nan, dtype=complex)
            self._free = [self._new_slot() for _ in range(self.slots)]
        if self._free:
            return self._free.pop()
        if len(self._cache) < self.slots:  # slots added for a wider spread
            return self._new_slot()
        slot = self._cache.pop(next(iter(self._cache)))
        if self._last is not None and self._last[3] is slot[1]:
            self._last = None
        return slot

    def _new_slot(self) -> tuple[np.ndarray, np.ndarray]:
        x = np.arange(self.block + 1, dtype=float)
        x *= self.dx  # block 0's positions (each fill rewrites them for its block)
        return x, np.full(self.block + 1, np.nan)

    def block_samples(self, b: int) -> tuple[np.ndarray, np.ndarray]:
        """(x, r) of block b: samples i = b·B … (b+1)·B (B + 1 of them, the last shared with
        the next block, so that any x inside is interpolated within one block). r_j =
        Σ_m h_m w_{j+c−m}, c = M − 1 − M//2 (h centred)."""
        if b in self._cache:
            return self._cache[b]
        x, r = self._slot()
        m = self.filter.size
        spectrum = _filter_spectrum(self.spec, self.band, self.dx)
        start, count = b * self.block, self.block + 1
        first_noise = start - (m - 1 - m // 2)
        for j0 in range(0, count, m + 1):  # overlap-save: M + 1 outputs per 2M-point segment
            n_out = min(m + 1, count - j0)
            self._noise(first_noise + j0, self._segment)
            np.fft.rfft(self._segment, out=self._product)
            self._product *= spectrum
            np.fft.irfft(self._product, n=2 * m, out=self._segment)
            r[j0:j0 + n_out] = self._segment[m - 1:m - 1 + n_out]
        # x_j = (start + j)·dx, from the slot's x of its last block: x/dx rounded is that
        # block's whole sample numbers (exact: they are < 2⁵³ and x/dx is within 1e-15 of them)
        np.divide(x, self.dx, out=x)
        np.rint(x, out=x)
        x += start - x[0]
        x *= self.dx
        self._cache[b] = (x, r)
        return x, r

    def _block_of(self, x: float) -> int:
        return math.floor(x / self.dx) // self.block

    def at(self, xq: np.ndarray, values: list, lo: float, hi: float) -> np.ndarray:
        last = self._last
        if last is None or not (last[0] <= lo and hi <= last[1]):
            first, final = self._block_of(lo), self._block_of(hi)
            if first != final:  # the wheels straddle blocks: one interpolation per block
                return self._at_blocks(xq)
            bx, br = self.block_samples(first)
            last = self._last = (bx[0], bx[-1], bx, br)
        return _interp(xq, last[2], last[3])

    def _at_blocks(self, xq: np.ndarray) -> np.ndarray:
        """r at positions in several blocks: each block made once and the positions in it
        interpolated in it (the block of x is the one of ⌊x/dx⌋, as in :meth:`at`); as many
        slots kept as this needs (at most MAX_CACHED_BLOCKS), so that the next lookup of the
        same spread makes none again."""
        flat = xq.reshape(-1)
        picked = np.floor_divide(np.floor(flat / self.dx), self.block)
        needed = np.unique(picked)
        self.slots = max(self.slots, min(needed.size, BlockProfile.MAX_CACHED_BLOCKS))
        out = np.empty(flat.shape)
        for b in needed.tolist():
            inside = picked == b
            bx, br = self.block_samples(int(b))
            out[inside] = _interp(flat[inside], bx, br)
        return out.reshape(xq.shape)


def _compiled_interp_sum():
    """fmu_track/_kernels.c ``interp_sum`` (:meth:`BlockProfile.at`), or None where the kernels were
    not built or ``VTIM_KERNELS=numpy`` (numpy.interp is then called per component)."""
    try:
        from fmu_track import kernels
    except ImportError:
        return None
    return kernels._lib.interp_sum if kernels.available() and kernels.choose() == "compiled" else None


class BlockProfile:
    """A random rail of one or more spectra, defined on the whole line and generated in
    blocks as the wheels reach them (memory independent of the run's distance).

    Component k is unit white noise on its own grid x_i = i·dx_k, drawn per block from
    ``default_rng([seed, k, b])``, filtered by :func:`_shaping_filter` (its PSD is G on the
    band; MODEL.md §6): the rail at x depends on the seed and on the noise within half a filter
    of x only, so a seed defines the same rail wherever a run starts or ends. The components'
    bands must not overlap (as in :func:`generate_components`); each is sampled at 10 points
    per its shortest wavelength, at most 0.05 m, refined to :data:`POINTS_PER_WAVELENGTH`
    (``dx_m`` if given) and interpolated linearly there; :meth:`at` sums them. Each keeps its
    last :data:`CACHED_BLOCKS` blocks (more, up to :data:`MAX_CACHED_BLOCKS`, if the positions
    of one lookup span more blocks).
    """

    CACHED_BLOCKS = 2  # wheels within one block's length of each other are in at most two
    MAX_CACHED_BLOCKS = 4

    def __init__(self, specs, *, seed: int, bands=None, dx: float | None = None):
        if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise IrregularityError(f"`seed` must be an integer >= 0, got {seed!r}")
        specs, bands = _component_bands(specs, bands)
        self.components = []
        for k, (spec, band) in enumerate(zip(specs, bands)):
            own = _positive("dx", dx) if dx is not None else _dense_dx(band)
            if band[0] < 2.0 * own * (1 - 1e-12):
                raise IrregularityError(f"dx={own:g} m cannot represent the shortest wavelength {band[0]:g} m; "
                                        f"need dx <= {band[0] / 2:g} m")
            self.components.append(_BlockComponent(spec, band, own, int(seed), k, self.CACHED_BLOCKS))
        self.seed = int(seed)
        self._interp_sum = _compiled_interp_sum() if len(self.components) <= 8 else None  # (its limit: 8 blocks)
        self._blocks = None  # the components' last blocks (x_1, r_1, x_2, r_2, …): at()'s compiled lookup
        self.dx = min(c.dx for c in self.components)
        self.psd = "+".join(s.name for s in specs)
        self.band = (min(b[0] for b in bands), max(b[1] for b in bands))
        self.source = (f"BlockProfile({', '.join(f'{s.name!r} {b[0]:g}-{b[1]:g} m' for s, b in zip(specs, bands))}, "
                       f"seed={seed})")

    def at(self, x) -> np.ndarray | float:
        """r at track positions x (m), any x: the components' linear interpolations summed. A
        vector of positions inside the blocks used last is one compiled call where built
        (fmu_track/_kernels.c ``interp_sum``: numpy.interp's very numbers, summed alike)."""
        xq = np.asarray(x, dtype=float)
        if self._blocks is not None and xq.ndim == 1:
            out = np.empty(xq.size)
            if self._interp_sum(xq, out, self._blocks):
                return out
        out = self._at(xq)
        if self._interp_sum is not None:
            last = [component._last for component in self.components]
            self._blocks = None if None in last else tuple(a for block in last for a in block[2:])
        return out

    def _at(self, xq: np.ndarray) -> np.ndarray | float:
        """:meth:`at` by each component (which makes the blocks needed, and names bad positions)."""
        values = xq.ravel().tolist()
        lo, hi = min(values), max(values)
        if not math.isfinite(sum(values)):  # (min and max alone pass a NaN that is not first)
            raise OutOfRangeError("track position x contains NaN or inf")
        first, *others = self.components
        out = first.at(xq, values, lo, hi)
        for component in others:
            out = out + component.at(xq, values, lo, hi)
        return float(out) if out.ndim == 0 else out

    def sample(self, x0: float, x1: float) -> IrregularityProfile:
        """The rail on [x0, x1] as an :class:`IrregularityProfile` on the finest grid."""
        i = np.arange(math.floor(x0 / self.dx), math.ceil(x1 / self.dx) + 1)
        return IrregularityProfile(i * self.dx, self.at(i * self.dx), psd=self.psd, seed=self.seed,
                                   band=self.band, source=self.source)


def _dense_dx(band: tuple[float, float]) -> float:
    """:func:`_default_dx` refined by the smallest whole factor that gives
    :data:`POINTS_PER_WAVELENGTH` points per shortest wavelength (linear interpolation exact
    to ≈ 1e-3)."""
    own = _default_dx(band)
    return own / refinement(own, band[0])
