"""What a run resolves: the shortest wavelength a speed and time step can carry, the check of a
profile's band against it, and the low-pass that cuts what it cannot."""
from __future__ import annotations

import warnings

from ..errors import IrregularityError, UnresolvableBandError
from .checks import BandCutWarning, _positive
from .profiles import IrregularityProfile, _mirrored
from .shapes import NoIrregularity
from .spectra import Psd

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
