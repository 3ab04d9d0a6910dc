"""Sampled profiles r(x) (:class:`IrregularityProfile`) and the random ones drawn whole from a
spectrum: cosine sums or FFT-filtered noise (:func:`generate_profile`, :func:`generate_components`),
a synthetic measured record, and band-limited reconstruction between samples."""
from __future__ import annotations

import functools
import math
import warnings
from dataclasses import dataclass

import numpy as np

from ..errors import IrregularityError, OutOfRangeError
from .checks import ShortProfileWarning, _positive
from .spectra import Psd, _cell_integrals, _check_band, band_variance, psd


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
