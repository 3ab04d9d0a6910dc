"""Response statistics: PDFs, PSDs (time and space), ride and safety indices, comparisons.

Inputs are plain arrays in SI units (N, m, m/s²); PSDs are one-sided densities, unit²/Hz for
time histories sampled at ``fs`` (Hz) and unit²/(cycles/m) for profiles sampled every ``dx``
(m), so that ∫P df is the mean square of the (mean-removed) signal (MODEL.md §7).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

# scipy.signal and scipy.stats are imported in the functions that use them: the plots use this
# module without them (scipy.signal's package import costs ≈ 24 MB and 0.3–0.5 s).

__all__ = [
    "StatisticsError", "pdf", "welch_psd", "hann_periodogram", "fractional_octave_psd", "spatial_psd", "ensemble_average_psd",
    "percentiles", "extremes", "wheel_load_reduction", "sperling_weighting", "sperling_index",
    "ks_distance", "RatioStats", "psd_ratio_band",
]


class StatisticsError(ValueError):
    """An input these statistics cannot be computed from."""


def _signal(name: str, values, *, min_size: int = 1) -> np.ndarray:
    a = np.asarray(values, dtype=float)
    if a.ndim != 1:
        raise StatisticsError(f"`{name}` must be 1-D, got shape {a.shape}")
    if a.size < min_size:
        raise StatisticsError(f"`{name}` needs at least {min_size} samples, got {a.size}")
    if not np.all(np.isfinite(a)):
        raise StatisticsError(f"`{name}` has NaN or inf at index {int(np.flatnonzero(~np.isfinite(a))[0])}")
    return a


def _positive(name: str, value) -> float:
    value = float(value)
    if not (math.isfinite(value) and value > 0):
        raise StatisticsError(f"`{name}` must be a finite number > 0, got {value!r}")
    return value


def pdf(samples, bins: int | Sequence[float] = 100, range: tuple[float, float] | None = None):
    """Histogram estimate of the probability density: (bin centres, density), ∫density = 1."""
    x = _signal("samples", samples, min_size=2)
    density, edges = np.histogram(x, bins=bins, range=range, density=True)
    return 0.5 * (edges[:-1] + edges[1:]), density


def _default_nperseg(n: int) -> int:
    """Largest power of two ≤ n/4 (≥ 7 half-overlapping Hann segments), at least 8, at most n."""
    if n < 32:
        return n
    return 1 << int(math.floor(math.log2(n / 4)))


def welch_psd(signal, fs: float, *, nperseg: int | None = None, window: str = "hann",
              detrend: str | bool = "constant"):
    """One-sided Welch PSD (scipy.signal.welch, density scaling) in unit²/Hz: (f, P).

    Default ``nperseg``: the largest power of two ≤ len/4; 50 % overlap.
    """
    import scipy.signal

    x = _signal("signal", signal, min_size=2)
    fs = _positive("fs", fs)
    nperseg = _default_nperseg(x.size) if nperseg is None else int(nperseg)
    if not 2 <= nperseg <= x.size:
        raise StatisticsError(f"`nperseg` must be between 2 and len(signal)={x.size}, got {nperseg}")
    return scipy.signal.welch(x, fs=fs, window=window, nperseg=nperseg, detrend=detrend,
                              scaling="density", return_onesided=True)


def fractional_octave_psd(signal, fs: float, *, fraction: int = 6, f_min: float | None = None,
                          f_max: float | None = None, points_per_octave: int = 24, pad: int = 4):
    """One-sided PSD (unit²/Hz) smoothed over a constant relative bandwidth: (f, P, lines).

    The Hann-windowed periodogram of the whole (mean-removed) record (zero-padded to at least
    ``pad`` times its length, to the next length of fast FFT, :func:`fast_length`) is averaged
    at each centre frequency f over the 1/``fraction``-octave band [f·2^(−1/(2·fraction)),
    f·2^(1/(2·fraction))] (Hz). ``lines`` is the number of independent
    periodogram lines in each band, width × record length T: where it is ≥ 12 (≈ 8
    independent Hann estimates) the average has the variance of a Welch estimate with ≥ 8
    segments, and it is reached at f ≥ 12·fraction/(ln 2·T) (e.g. 1.1 Hz for 1/6 octave over a
    100 s record); below, the record is too short to average, and unlike Welch's the band
    keeps a resolution of max(11.6 % of f, 1/T) instead of 8/T at every f. The usual
    fractional-octave smoothing of acoustics. Centres run log-spaced, ``points_per_octave``,
    from ``f_min`` (default 1/T) to ``f_max`` (default fs/2); ∫P df keeps the mean square.
    """
    x = _signal("signal", signal, min_size=8)
    fs = _positive("fs", fs)
    if not (isinstance(fraction, int) and fraction >= 1):
        raise StatisticsError(f"`fraction` must be a whole number >= 1 (1/fraction octave), got {fraction!r}")
    duration = x.size / fs
    f_lo = _positive("f_min", f_min) if f_min is not None else 1.0 / duration
    f_hi = _positive("f_max", f_max) if f_max is not None else fs / 2
    if not f_lo < f_hi:
        raise StatisticsError(f"need f_min < f_max, got {f_lo!r} and {f_hi!r} Hz")
    freq, p = hann_periodogram(x, fs, fast_length(pad * x.size))
    centres = f_lo * 2.0 ** (np.arange(int(np.floor(np.log2(f_hi / f_lo) * points_per_octave)) + 1) / points_per_octave)
    half = 2.0 ** (0.5 / fraction)
    cumulative = np.concatenate([[0.0], np.cumsum(p)])
    lo = np.searchsorted(freq, centres / half, side="left")
    hi = np.searchsorted(freq, centres * half, side="right")
    nearest = np.clip(np.searchsorted(freq, centres), 0, freq.size - 1)
    empty = hi <= lo   # narrower than the padded line spacing: the nearest line
    lo = np.where(empty, nearest, lo)
    hi = np.where(empty, nearest + 1, hi)
    mean = (cumulative[hi] - cumulative[lo]) / (hi - lo)
    lines = centres * (half - 1.0 / half) * duration
    return centres, mean, lines


def fast_length(n: int) -> int:
    """The least 2^a·3^b·5^c ≥ n: ``scipy.fft.next_fast_len(n, real=True)``
    (tests/test_statistics.py), without scipy.fft's import (≈ 0.15 s of every ``vtim run`` that plots). A record's
    length times the padding can have a large prime factor (1 km at 350 km/h: 4 × 90,859 =
    2² · 43 · 2113), for which the FFT takes 15 times as long."""
    best = 1 << max(0, n - 1).bit_length()  # the least power of two ≥ n
    power5 = 1
    while power5 < best:
        power35 = power5
        while power35 < best:  # power35·2^a ≥ n for the least 2^a ≥ ⌈n / power35⌉
            best = min(best, power35 << (-(-n // power35) - 1).bit_length())
            power35 *= 3
        power5 *= 5
    return best


def hann_periodogram(x: np.ndarray, fs: float, nfft: int) -> tuple[np.ndarray, np.ndarray]:
    """One-sided periodogram (unit²/Hz) of the mean-removed record x under a periodic Hann
    window, zero-padded to ``nfft`` ≥ len(x): (f, P), P = c·|FFT((x − x̄)·w)|²/(fs Σw²), c = 2
    but at 0 and Nyquist. What ``scipy.signal.periodogram(x, fs, window="hann", nfft=nfft,
    detrend="constant", scaling="density")`` returns (to round-off; tests/test_statistics.py),
    in numpy alone: scipy.signal's package import would cost every ``vtim run`` that plots
    0.3–0.5 s and ≈ 24 MB."""
    n = x.size
    window = 0.5 - 0.5 * np.cos(2.0 * np.pi * np.arange(n) / n)
    spectrum = np.fft.rfft((x - x.mean()) * window, n=nfft)
    p = (spectrum.real**2 + spectrum.imag**2) / (fs * np.sum(window**2))
    p[1:nfft // 2 + nfft % 2] *= 2.0  # the lines below Nyquist count their negative frequencies too
    return np.fft.rfftfreq(nfft, d=1.0 / fs), p


def spatial_psd(profile_r, dx: float, *, nperseg: int | None = None, window: str = "hann",
                detrend: str | bool = "constant"):
    """One-sided spatial PSD of a profile sampled every ``dx`` m: (n in cycles/m, G in unit²/(cycles/m))."""
    dx = _positive("dx", dx)
    return welch_psd(profile_r, 1.0 / dx, nperseg=nperseg, window=window, detrend=detrend)


def ensemble_average_psd(signals: Sequence, fs: float, *, nperseg: int | None = None,
                         window: str = "hann", detrend: str | bool = "constant"):
    """Mean of the Welch PSDs of several signals on one frequency grid: (f, P_mean).

    Signals may differ in length; all use the same ``nperseg`` (default from the shortest).
    """
    arrays = [_signal(f"signals[{i}]", s, min_size=2) for i, s in enumerate(signals)]
    if not arrays:
        raise StatisticsError("`signals` is empty")
    shortest = min(a.size for a in arrays)
    nperseg = _default_nperseg(shortest) if nperseg is None else int(nperseg)
    if not 2 <= nperseg <= shortest:
        raise StatisticsError(
            f"`nperseg` must be between 2 and the shortest signal length {shortest}, got {nperseg}")
    f = None
    total = 0.0
    for a in arrays:
        f, p = welch_psd(a, fs, nperseg=nperseg, window=window, detrend=detrend)
        total = total + p
    return f, total / len(arrays)


def percentiles(samples, q=(50.0, 95.0, 99.0, 99.9)) -> np.ndarray:
    """Percentiles ``q`` (0–100) of the samples."""
    x = _signal("samples", samples)
    q = np.asarray(q, dtype=float)
    if np.any((q < 0) | (q > 100)):
        raise StatisticsError(f"`q` must lie in [0, 100], got {q.tolist()}")
    return np.percentile(x, q)


def extremes(samples) -> tuple[float, float]:
    """(min, max) of the samples."""
    x = _signal("samples", samples)
    return float(x.min()), float(x.max())


def wheel_load_reduction(force, static_load) -> float:
    """Wheel-load reduction ratio ΔP/P₀ = max over time of (P₀ − F)/P₀.

    ``force`` and ``static_load`` on the same basis (per wheel or per wheelset, N, compression
    positive); ``force`` may be 2-D (wheelsets × time) with ``static_load`` broadcastable.
    """
    f = np.asarray(force, dtype=float)
    p0 = np.asarray(static_load, dtype=float)
    if f.size == 0:
        raise StatisticsError("`force` is empty")
    if not np.all(np.isfinite(f)):
        raise StatisticsError("`force` has NaN or inf")
    if not (np.all(np.isfinite(p0)) and np.all(p0 > 0)):
        raise StatisticsError(f"`static_load` must be finite and > 0, got {static_load!r}")
    if p0.ndim == 1 and f.ndim == 2 and p0.size == f.shape[0]:
        p0 = p0[:, None]
    return float(np.max((p0 - f) / p0))


def sperling_weighting(f) -> np.ndarray:
    """Vertical Sperling frequency weighting F(f), f in Hz.

    F = 0.325 f² (f < 5.9 Hz; the standard range starts at 0.5 Hz), 400/f² (5.9–20 Hz),
    1 (> 20 Hz).
    """
    f = np.asarray(f, dtype=float)
    return np.where(f < 5.9, 0.325 * f**2, np.where(f <= 20.0, 400.0 / f**2, 1.0))


def sperling_index(acc, fs: float, *, band: tuple[float, float] = (0.5, 40.0)) -> float:
    """Vertical Sperling ride index Wz of a car-body acceleration record (m/s²).

    For a sinusoid of peak amplitude a (cm/s²) and frequency f (Hz),
    Wz = 0.896·(a³·F(f)/f)^(1/10) (Sperling; GB 5599). For a random record the index is summed
    over the FFT lines f_i in ``band`` (Hz): Wz = (Σ Wz_i¹⁰)^(1/10) = 0.896·(Σ a_i³F(f_i)/f_i)^(1/10),
    with a_i the one-sided peak amplitude of line i (2|X_i|/N) of the mean-removed record, no
    window. The spectral sum depends on the record length (lines are 1/T apart) and on leakage;
    compare indices of records of equal duration.
    """
    a = _signal("acc", acc, min_size=4) * 100.0   # m/s² → cm/s²
    fs = _positive("fs", fs)
    f_lo, f_hi = (float(b) for b in band)
    if not 0 < f_lo < f_hi:
        raise StatisticsError(f"`band` must satisfy 0 < f_min < f_max (Hz), got {band!r}")
    n = a.size
    spec = np.fft.rfft(a - a.mean())
    amp = 2.0 * np.abs(spec) / n
    if n % 2 == 0:
        amp[-1] *= 0.5   # the Nyquist line is not doubled
    freq = np.fft.rfftfreq(n, d=1.0 / fs)
    sel = (freq >= f_lo) & (freq <= f_hi) & (freq > 0)
    if not np.any(sel):
        raise StatisticsError(
            f"no FFT line of a {n / fs:g} s record at fs={fs:g} Hz lies in the band "
            f"{f_lo:g}-{f_hi:g} Hz; use a longer record")
    total = np.sum(amp[sel] ** 3 * sperling_weighting(freq[sel]) / freq[sel])
    return float(0.896 * total ** 0.1)


def ks_distance(a, b) -> float:
    """Two-sample Kolmogorov–Smirnov distance sup|F_a − F_b| (scipy.stats.ks_2samp statistic)."""
    import scipy.stats

    return float(scipy.stats.ks_2samp(_signal("a", a), _signal("b", b)).statistic)


@dataclass(frozen=True)
class RatioStats:
    """min, median and max of a ratio over a frequency band, and the number of lines used."""

    min: float
    median: float
    max: float
    lines: int


def psd_ratio_band(f, p, p_ref, band: tuple[float, float]) -> RatioStats:
    """Statistics of p/p_ref over the lines f_min ≤ f ≤ f_max of a common frequency grid ``f``."""
    f = _signal("f", f)
    p = _signal("p", p)
    p_ref = _signal("p_ref", p_ref)
    if not (p.shape == f.shape == p_ref.shape):
        raise StatisticsError(
            f"`f`, `p`, `p_ref` must have one shape, got {f.shape}, {p.shape}, {p_ref.shape}")
    f_lo, f_hi = (float(b) for b in band)
    if not f_lo < f_hi:
        raise StatisticsError(f"`band` must satisfy f_min < f_max, got {band!r}")
    sel = (f >= f_lo) & (f <= f_hi)
    if not np.any(sel):
        raise StatisticsError(f"no frequency line in the band {f_lo:g}-{f_hi:g}")
    if np.any(p_ref[sel] <= 0):
        raise StatisticsError("`p_ref` must be > 0 in the band")
    ratio = p[sel] / p_ref[sel]
    return RatioStats(float(ratio.min()), float(np.median(ratio)), float(ratio.max()), int(sel.sum()))
