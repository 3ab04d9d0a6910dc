"""TIPM statistics: segment PSDs of a record, their per-frequency distribution (TIPM steps 1–3),
and the comparison of the responses, long run against the TIPM ensemble (paper Figs. 7–8).

Units: x, wavelengths in m; n in cycles/m; spatial PSDs in m²/(cycles/m); time PSDs in unit²/Hz.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np
import scipy.stats as _stats

from .. import excitation as irr
from ..results import statistics as st
from .common import FAMILIES, TipmError

# --------------------------------------------------------------------------- segments, PSDs


@dataclass(frozen=True)
class SegmentPsds:
    """PSD estimates of N record segments on one grid.

    ``n`` (cycles/m, increasing, inside ``band``), ``psd`` (N × len(n), m²/(cycles/m)),
    ``lines`` (Welch lines averaged into each grid point; 1 without smoothing).
    """

    n: np.ndarray
    psd: np.ndarray
    lines: np.ndarray
    segment_length: float
    dx: float
    band: tuple[float, float]
    nperseg: int

    @property
    def n_segments(self) -> int:
        return int(self.psd.shape[0])


def _uniform(record: irr.IrregularityProfile) -> irr.IrregularityProfile:
    if record.is_uniform:
        return record
    x = record.x[0] + np.arange(record.x.size) * record.dx
    return irr.IrregularityProfile(x=x, r=np.interp(x, record.x, record.r), psd=record.psd,
                                   seed=record.seed, band=record.band,
                                   source=f"resampled({record.source or 'record'}, dx={record.dx:g})")


def split_record(record: irr.IrregularityProfile, n_segments: int) -> tuple[np.ndarray, float]:
    """The record's values cut into ``n_segments`` equal pieces: (array N × m, length m·dx in m).

    A non-uniformly sampled record is first interpolated (linearly) onto its mean spacing.
    Trailing points that do not fill a segment (fewer than N) are dropped.
    """
    if isinstance(n_segments, bool) or not isinstance(n_segments, (int, np.integer)) or n_segments < 2:
        raise TipmError(f"the number of segments must be a whole number >= 2, got {n_segments!r}")
    record = _uniform(record)
    m = record.r.size // int(n_segments)
    if m < 8:
        raise TipmError(f"{n_segments} segments of a {record.r.size}-point record would have {m} "
                        "points each; use fewer segments or a longer record")
    pieces = record.r[: m * n_segments].reshape(n_segments, m)
    return pieces, m * record.dx


def _octave_bands(n_lo: float, n_hi: float, fraction: float) -> np.ndarray:
    count = max(1, math.ceil(math.log2(n_hi / n_lo) / fraction - 1e-9))
    return n_lo * (n_hi / n_lo) ** (np.arange(count + 1) / count)


def segment_psds(record: irr.IrregularityProfile, n_segments: int, *, band: tuple[float, float],
                 nperseg: int | None = None, smoothing: float | None = 1 / 6) -> SegmentPsds:
    """Welch PSD of each of ``n_segments`` equal segments on a common grid (TIPM steps 1–2).

    ``band`` (λ_min, λ_max) in m: the wavelengths of interest; every segment must be at least
    λ_max long. ``nperseg`` (default: the smallest power of two covering λ_max, at most the
    segment) sets the Welch resolution 1/(nperseg·dx); Hann windows, 50 % overlap. Lines with
    1/λ_max ≤ n ≤ 1/λ_min are kept. ``smoothing`` (a fraction of an octave, e.g. 1/6; None or
    0 for the raw lines) averages the lines in each fractional-octave band; the grid point is
    the geometric mean of the band's lines, and empty bands are dropped.
    """
    lam_min, lam_max = (float(b) for b in band)
    if not 0 < lam_min < lam_max:
        raise TipmError(f"band must satisfy 0 < lambda_min < lambda_max, got {band!r}")
    pieces, seg_len = split_record(record, n_segments)
    dx = _uniform(record).dx
    if seg_len < lam_max * (1 - 1e-9):
        most = int(math.floor(record.length / lam_max))
        raise TipmError(
            f"segment length {seg_len:.4g} m (record {record.length:.4g} m / {n_segments} segments) "
            f"is shorter than the longest wavelength of interest {lam_max:g} m; use at most "
            f"{most} segments or a band with a smaller lambda_max")
    if lam_min < 2 * dx * (1 - 1e-9):
        raise TipmError(f"the record spacing dx={dx:g} m cannot hold wavelengths below {2 * dx:g} m; "
                        f"lambda_min={lam_min:g} m is too short")
    m = pieces.shape[1]
    if nperseg is None:
        nperseg = min(m, 1 << math.ceil(math.log2(lam_max / dx)))
    nperseg = int(nperseg)
    if not 8 <= nperseg <= m:
        raise TipmError(f"nperseg must lie between 8 and the segment's {m} points, got {nperseg}")
    n_lo, n_hi = 1.0 / lam_max, 1.0 / lam_min
    rows = []
    for piece in pieces:
        n, g = st.spatial_psd(piece, dx, nperseg=nperseg)
        rows.append(g)
    n = np.asarray(n)
    keep = (n >= n_lo * (1 - 1e-9)) & (n <= n_hi * (1 + 1e-9))
    if not np.any(keep):
        raise TipmError(f"no Welch line of resolution {1 / (nperseg * dx):.3g} 1/m falls in the band "
                        f"{lam_min:g}-{lam_max:g} m")
    n, g = n[keep], np.array(rows)[:, keep]
    lines = np.ones(n.size, dtype=int)
    if smoothing:
        fraction = float(smoothing)
        if not (math.isfinite(fraction) and 0 < fraction <= 4):
            raise TipmError(f"smoothing must be a fraction of an octave in (0, 4], got {smoothing!r}")
        edges = _octave_bands(n_lo, n_hi, fraction)
        which = np.clip(np.searchsorted(edges, n, side="right") - 1, 0, edges.size - 2)
        centres, values, counts = [], [], []
        for b in np.unique(which):
            sel = which == b
            centres.append(math.exp(np.mean(np.log(n[sel]))))
            values.append(g[:, sel].mean(axis=1))
            counts.append(int(sel.sum()))
        n, g, lines = np.array(centres), np.column_stack(values), np.array(counts)
    return SegmentPsds(n=n, psd=g, lines=lines, segment_length=seg_len, dx=dx,
                       band=(lam_min, lam_max), nperseg=nperseg)


# --------------------------------------------------------------------------- distributions

@dataclass(frozen=True)
class PsdDistribution:
    """Per-frequency distributions of the segment PSDs (TIPM step 3).

    ``mean``/``var``: sample mean and variance (ddof=1) of the N segment values at each
    frequency; the fitted distribution has exactly these moments. Lognormal: ln P ~ N(mu, s²)
    with s² = ln(1 + var/mean²), mu = ln(mean) − s²/2. Gamma: shape = mean²/var,
    scale = var/mean. ``scores`` (N × lines) are the segments' normal scores
    Φ⁻¹(F(P)), standardised per frequency, for the copula of :func:`draw_psds`. ``ks`` is the
    KS distance of the segment values from the fitted distribution at each frequency.
    """

    n: np.ndarray
    family: str
    mean: np.ndarray
    var: np.ndarray
    params: tuple[np.ndarray, np.ndarray]
    scores: np.ndarray
    ks: np.ndarray
    band: tuple[float, float]

    @property
    def std(self) -> np.ndarray:
        return np.sqrt(self.var)

    @property
    def n_segments(self) -> int:
        return int(self.scores.shape[0])

    def frozen(self, j: int):
        """scipy.stats frozen distribution at grid frequency index ``j``."""
        a, b = self.params
        if self.family == "lognormal":
            return _stats.lognorm(s=max(b[j], 1e-300), scale=math.exp(a[j]))
        return _stats.gamma(a=a[j], scale=b[j])

    def cdf(self, values: np.ndarray) -> np.ndarray:
        """F_j(values[..., j]) for every frequency j."""
        a, b = self.params
        values = np.asarray(values, dtype=float)
        if self.family == "lognormal":
            with np.errstate(divide="ignore", invalid="ignore"):
                z = (np.log(values) - a) / np.where(b > 0, b, np.inf)
            return _stats.norm.cdf(z)
        return _stats.gamma.cdf(values, a=a, scale=b)

    def ppf(self, u: np.ndarray) -> np.ndarray:
        """F_j⁻¹(u[..., j]) for every frequency j."""
        a, b = self.params
        if self.family == "lognormal":
            return np.exp(a + b * _stats.norm.ppf(u))
        return _stats.gamma.ppf(u, a=a, scale=b)

    @property
    def ks_critical(self) -> float:
        """Approximate 5 % critical KS distance with fitted parameters (Lilliefors, 0.886/√N)."""
        return 0.886 / math.sqrt(self.n_segments)


def fit_distribution(segments: SegmentPsds, family: str = "lognormal") -> PsdDistribution:
    """Fit ``family`` (lognormal or gamma) at each frequency by the method of moments."""
    if family not in FAMILIES:
        raise TipmError(f"distribution family must be one of {', '.join(FAMILIES)}, got {family!r}")
    p = np.asarray(segments.psd, dtype=float)
    if p.ndim != 2 or p.shape[0] < 2:
        raise TipmError("fitting needs the PSDs of at least 2 segments")
    if not np.all(np.isfinite(p)) or np.any(p <= 0):
        raise TipmError("segment PSDs must be finite and > 0 in the band (is the record flat there?)")
    mean = p.mean(axis=0)
    var = p.var(axis=0, ddof=1)
    if family == "lognormal":
        s2 = np.log1p(var / mean**2)
        params = (np.log(mean) - s2 / 2, np.sqrt(s2))
    else:
        tiny = np.maximum(var, 1e-30 * mean**2)
        params = (mean**2 / tiny, tiny / mean)
    dist = PsdDistribution(n=np.array(segments.n), family=family, mean=mean, var=var, params=params,
                           scores=np.zeros_like(p), ks=np.zeros(mean.size), band=segments.band)
    u = np.clip(dist.cdf(p), 1e-12, 1 - 1e-12)
    z = _stats.norm.ppf(u)
    z = z - z.mean(axis=0)
    sd = z.std(axis=0, ddof=1)
    scores = np.where(sd > 0, z / np.where(sd > 0, sd, 1.0), 0.0)
    ks = np.array([_stats.kstest(p[:, j], dist.frozen(j).cdf).statistic for j in range(mean.size)])
    return dataclasses.replace(dist, scores=scores, ks=ks)


# --------------------------------------------------------------------------- responses

RESPONSES = {
    # key: (dataset, column or None, label, plot unit, factor SI → plot unit)
    "carbody_acceleration": ("carbody_az", None, "car-body acceleration", "m/s²", 1.0),
    "wheel_rail_force": ("force", 0, "wheel–rail force, wheelset 1", "kN", 1e-3),
    "rail_displacement": ("rail_z", 0, "rail displacement under wheelset 1", "mm", 1e3),
    "rail_acceleration": ("rail_az", 0, "rail acceleration under wheelset 1", "m/s²", 1.0),
}


def read_responses(folder: Path, *, x_from: float, x_to: float | None = None) -> tuple[dict, float]:
    """The four responses (SI) of a finished run while wheelset 1 is in [x_from, x_to] (m),
    and the sampling rate (Hz)."""
    import h5py

    path = Path(folder) / "results.h5"
    try:
        f = h5py.File(path, "r")
    except OSError as exc:
        raise TipmError(f"cannot read {path}: {exc}") from None
    with f:
        if not bool(f.attrs.get("complete", False)):
            raise TipmError(f"{path} is incomplete: {f.attrs.get('note', 'the run did not finish')}")
        t = f["t"][:]
        x = f["x"][:, 0]
        sel = (x >= x_from) & (x <= (np.inf if x_to is None else x_to))
        out = {}
        for key, (name, col, *_rest) in RESPONSES.items():
            data = f[name][:] if col is None else f[name][:, col]
            out[key] = data[sel]
    if sel.sum() < 16:
        raise TipmError(f"{path}: only {int(sel.sum())} samples after the lead-in; run longer")
    fs = 1.0 / float(np.median(np.diff(t)))
    return out, fs


def _pow2_floor(n: int) -> int:
    return 1 << int(math.floor(math.log2(max(n, 2))))


def compare(long: dict, samples: Sequence[dict], fs: float, *, band_hz=(1.0, 200.0),
            sample_points: int | None = None, reference_draws: int = 40, seed: int = 0,
            bins: int = 80) -> dict:
    """Long run against the TIPM ensemble for each response (finite ones only).

    KS distance between the long run's values and the pooled TIPM values; PSD ratio
    TIPM/long over ``band_hz`` (min/median/max over the lines) with Welch PSDs on a common
    grid (nperseg: a power of two ≤ half the shortest record), TIPM as the ensemble average.
    As a yardstick, ``reference`` gives the same numbers for Ñ random windows of the long run
    itself, each as long as a TIPM sample (median over ``reference_draws`` draws): what Ñ
    genuine stretches of the record achieve, with the 10–90 % range over the draws of the KS
    distance, of the median PSD ratio and of the RMS ratio. Also RMS (about the mean) and mean.
    """
    rng = np.random.default_rng(seed)
    shortest = min(min(len(s[k]) for s in samples) for k in RESPONSES)
    n_long = min(len(long[k]) for k in RESPONSES)
    nperseg = _pow2_floor(min(shortest, n_long) // 2)
    win = int(sample_points or shortest)
    table, curves = {}, {}
    for key in RESPONSES:
        a = np.asarray(long[key])
        parts = [np.asarray(s[key]) for s in samples]
        if not (np.all(np.isfinite(a)) and all(np.all(np.isfinite(p)) for p in parts)):
            continue
        pooled = np.concatenate(parts)
        f, p_long = st.welch_psd(a, fs, nperseg=nperseg)
        _, p_tipm = st.ensemble_average_psd(parts, fs, nperseg=nperseg)
        ratio = st.psd_ratio_band(f, p_tipm, p_long, band_hz)
        ref_ks, ref_ratio, ref_rms = [], [], []
        if a.size > win:
            for _ in range(reference_draws):
                starts = rng.integers(0, a.size - win + 1, size=len(parts))
                windows = [a[s0:s0 + win] for s0 in starts]
                ref_ks.append(st.ks_distance(a, np.concatenate(windows)))
                _, p_ref = st.ensemble_average_psd(windows, fs, nperseg=nperseg)
                r = st.psd_ratio_band(f, p_ref, p_long, band_hz)
                ref_ratio.append((r.min, r.median, r.max))
                ref_rms.append(float(np.std(np.concatenate(windows)) / np.std(a)))
        q = lambda v: [float(np.percentile(v, 10)), float(np.percentile(v, 90))]  # noqa: E731
        table[key] = {
            "ks": st.ks_distance(a, pooled),
            "psd_ratio": dataclasses.asdict(ratio),
            "rms_long": float(np.std(a)), "rms_tipm": float(np.std(pooled)),
            "mean_long": float(np.mean(a)), "mean_tipm": float(np.mean(pooled)),
            "reference": ({"ks": float(np.median(ref_ks)),
                           "psd_ratio_min": float(np.median([r[0] for r in ref_ratio])),
                           "psd_ratio_median": float(np.median([r[1] for r in ref_ratio])),
                           "psd_ratio_max": float(np.median([r[2] for r in ref_ratio])),
                           "ks_p10_p90": q(ref_ks), "psd_ratio_median_p10_p90": q([r[1] for r in ref_ratio]),
                           "rms_ratio_p10_p90": q(ref_rms), "draws": len(ref_ks)}
                          if ref_ks else None),
        }
        lo = min(a.min(), pooled.min())
        hi = max(a.max(), pooled.max())
        x_l, d_l = st.pdf(a, bins=bins, range=(lo, hi))
        x_t, d_t = st.pdf(pooled, bins=bins, range=(lo, hi))
        curves[key] = {"pdf_x": x_l, "pdf_long": d_l, "pdf_tipm": d_t, "f": f, "psd_long": p_long,
                       "psd_tipm": p_tipm}
    return {"nperseg": nperseg, "band_hz": list(band_hz), "responses": table, "curves": curves}


def _cell_widths(n: np.ndarray, band) -> np.ndarray:
    """Widths of the cells around grid points n (midpoints in log n), clipped to the band."""
    lo, hi = 1.0 / band[1], 1.0 / band[0]
    if n.size == 1:
        return np.array([hi - lo])
    mids = np.sqrt(n[:-1] * n[1:])
    edges = np.concatenate([[lo], mids, [hi]])
    return np.diff(edges)
