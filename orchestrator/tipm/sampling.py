"""TIPM sampling: representative PSDs drawn from the fitted distribution (TIPM step 4), their
random-phase samples, and the profiles the runs read (flat start, faded in).
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import scipy.stats as _stats

from .. import excitation as irr
from .common import CORRELATIONS, TipmError
from .statistics import PsdDistribution


def draw_psds(dist: PsdDistribution, n_samples: int, *, seed: int,
              correlation: str = "empirical") -> np.ndarray:
    """Ñ representative PSDs (Ñ × lines) drawn from the fitted distributions (TIPM step 4).

    Each draw is P_j = F_j⁻¹(Φ(z_j)). ``correlation="empirical"``: z = Σ_k w_k a_k / √(N−1)
    with w_k ~ N(0, 1) independent and a_k the N standardised normal scores of the segments,
    so every z_j is N(0, 1) and corr(z_i, z_j) is the segments' sample correlation (a
    Gaussian copula of rank ≤ N−1). ``"independent"``: the z_j are independent N(0, 1).
    Either way each P_j has the fitted distribution, hence the fitted mean and variance.
    ``numpy.random.default_rng(seed)``: the same seed gives the same draw.
    """
    if isinstance(n_samples, bool) or not isinstance(n_samples, (int, np.integer)) or n_samples < 1:
        raise TipmError(f"the number of samples must be a whole number >= 1, got {n_samples!r}")
    if correlation not in CORRELATIONS:
        raise TipmError(f"correlation must be one of {', '.join(CORRELATIONS)}, got {correlation!r}")
    rng = np.random.default_rng(seed)
    lines = dist.mean.size
    if correlation == "empirical":
        n_seg = dist.n_segments
        w = rng.standard_normal((int(n_samples), n_seg))
        z = w @ dist.scores / math.sqrt(n_seg - 1)
    else:
        z = rng.standard_normal((int(n_samples), lines))
    u = np.clip(_stats.norm.cdf(z), 1e-15, 1 - 1e-15)
    return np.maximum(dist.ppf(u), 1e-300)


# --------------------------------------------------------------------------- samples


def tabulated_psd(n, g, band: tuple[float, float], name: str = "tabulated") -> irr.Psd:
    """A :class:`~orchestrator.excitation.Psd` from a table G(n) (m²/(cycles/m)) over ``band``.

    G is interpolated linearly in log n–log G between the table's points (exact for a power
    law between them), held constant from the outermost points to the band edges; the valid
    band is ``band`` (λ_min, λ_max) in m.
    """
    n = np.asarray(n, dtype=float)
    g = np.asarray(g, dtype=float)
    if n.ndim != 1 or n.shape != g.shape or n.size < 1:
        raise TipmError(f"a tabulated PSD needs 1-D n and G of one shape, got {n.shape}, {g.shape}")
    if not (np.all(np.isfinite(n)) and np.all(np.isfinite(g)) and np.all(n > 0) and np.all(g > 0)):
        raise TipmError("a tabulated PSD needs finite n > 0 and G > 0")
    if np.any(np.diff(n) <= 0):
        raise TipmError("a tabulated PSD needs strictly increasing n")
    lam_min, lam_max = (float(b) for b in band)
    ln, lg = np.log(n), np.log(g)

    def function(q):
        q = np.asarray(q, dtype=float)
        return np.exp(np.interp(np.log(np.maximum(q, 1e-300)), ln, lg))

    return irr.Psd(name, function, 1.0 / lam_max, 1.0 / lam_min,
                   f"tabulated PSD, {n.size} points, wavelengths {lam_min:g}-{lam_max:g} m",
                   breakpoints=tuple(float(v) for v in n))


def sample_profile(n, g, length: float, dx: float, *, seed: int,
                   band: tuple[float, float], name: str = "tipm") -> irr.IrregularityProfile:
    """A seeded random-phase sample (IFFT) of the tabulated PSD (n, g) over ``band``, on
    x = 0, dx, …, ≤ length (m): ``irregularity.generate_profile`` of :func:`tabulated_psd`."""
    return irr.generate_profile(tabulated_psd(n, g, band, name), length, dx, seed=seed, band=band)


def run_profile(values: np.ndarray, dx: float, *, x_start: float, ramp: float, band, psd=None,
                seed=None, source: str = "") -> irr.IrregularityProfile:
    """The profile a run reads: flat (r = 0) for x < x_start, where the wheelsets stand at
    t = 0, then ``values`` (sampled every dx from x_start on) faded in by a raised cosine over
    ``ramp`` m, so the run starts in static equilibrium without an impact."""
    values = np.asarray(values, dtype=float)
    k0 = int(math.ceil(x_start / dx - 1e-9))
    x = np.arange(k0 + values.size) * dx
    u = x[k0:] - x[k0]
    w = 0.5 * (1 - np.cos(np.pi * np.clip(u / ramp, 0.0, 1.0))) if ramp > 0 else np.ones(u.size)
    r = np.concatenate([np.zeros(k0), w * values])
    return irr.IrregularityProfile(x=x, r=r, psd=psd, seed=seed, band=band, source=source)


def job_seed(seed: int, i: int) -> int:
    return int(np.random.SeedSequence([int(seed), 7, i]).generate_state(1)[0])


def wheelset_span(scenario) -> float:
    """Distance from the first to the last wheelset of the built-in vehicles (m), else 0."""
    from fmu_vehicle.parameters import CarParams, TrainParams

    names = {f.name for f in dataclasses.fields(CarParams)}
    car_kw = {k: v for k, v in scenario.vehicle_parameters.items() if k in names}
    try:
        car = CarParams(**car_kw)
        if scenario.vehicle == "car":
            return float(car.wheelset_offsets[-1])
        if scenario.vehicle == "train":
            build = {k: v for k, v in scenario.vehicle_build.items() if k in ("n_cars", "car_length")}
            return float(TrainParams(car=car, **build).wheelset_offsets[-1])
    except (TypeError, ValueError) as exc:
        raise TipmError(f"vehicle parameters: {exc}") from None
    return 0.0


def band_limited_stretch(record: irr.IrregularityProfile, band, x0: float, length: float) -> np.ndarray:
    """Record values from x0 over ``length`` m, restricted to ``band`` where the record holds
    other wavelengths (FFT filters of irregularity.lowpass; high-pass = record − low-pass)."""
    profile = record
    lam_min, lam_max = band
    own = record.band
    if own is None or own[0] < lam_min * (1 - 1e-9):
        profile = irr.lowpass(profile, lam_min)
    if (own is None or own[1] > lam_max * (1 + 1e-9)) and lam_max < profile.length:
        long_waves = irr.lowpass(profile, lam_max)
        profile = irr.IrregularityProfile(x=profile.x, r=profile.r - long_waves.r, psd=profile.psd,
                                          seed=profile.seed, band=band, source=profile.source)
    k0 = int(round((x0 - profile.x[0]) / profile.dx))
    k1 = k0 + int(math.ceil(length / profile.dx)) + 1
    return profile.r[k0:k1]
