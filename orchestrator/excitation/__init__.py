"""Rail irregularities, the excitation of a run: spectra, random profiles, measured records,
deterministic shapes, and the random rail made in blocks as the wheels reach it.

Conventions (MODEL.md §1, §6): the profile r(x) is in metres, positive downward (a dip);
the spatial frequency n is in cycles/m, Ω = 2πn in rad/m; the public PSDs are one-sided
G(n) in m²/(cycles/m), with G(n) = 2π·S(Ω) for spectra the standards give in Ω. Wavelength
bands are written (λ_min, λ_max) in metres.

Everything the coupling needs from an irregularity is ``at(x)``: a vectorised evaluation at
track positions x (m). :class:`IrregularityProfile` (sampled or measured), :class:`BlockProfile`,
:class:`Harmonic`, :class:`CosineDip` and :class:`NoIrregularity` all provide it.

===================  ===========================================================
``spectra``          the standard PSDs G(n) and their band variance
``profiles``         sampled profiles; random profiles drawn whole; band-limited reconstruction
``blocks``           the random rail generated in blocks (any distance, memory bounded)
``records``          measured records: reading and writing profile files
``shapes``           harmonic, cosine dip, perfect rail
``resolution``       what a speed and time step resolve; the low-pass that cuts the rest
``checks``           the warnings and number checks (the errors are in orchestrator/errors.py)
===================  ===========================================================
"""
from ..errors import IrregularityError, OutOfRangeError, ProfileFormatError, UnresolvableBandError
from .blocks import BlockProfile
from .checks import BandCutWarning, ShortProfileWarning
from .profiles import (POINTS_PER_WAVELENGTH, IrregularityProfile, band_limited, generate_components, generate_profile,
                       interpolate, synthetic_record)
from .records import read_profile, write_profile
from .resolution import DEFAULT_STEPS_PER_WAVELENGTH, check_resolvable, lowpass, resolvable_wavelength
from .shapes import CosineDip, Harmonic, Irregularity, NoIrregularity, cosine_dip, harmonic, none
from .spectra import PSDS, Psd, band_rms, band_variance, psd

__all__ = [
    "IrregularityError", "ProfileFormatError", "OutOfRangeError", "UnresolvableBandError",
    "BandCutWarning", "ShortProfileWarning",
    "Psd", "PSDS", "psd", "band_variance", "band_rms",
    "IrregularityProfile", "generate_profile", "generate_components", "synthetic_record", "BlockProfile",
    "read_profile", "write_profile", "interpolate", "band_limited", "POINTS_PER_WAVELENGTH", "lowpass",
    "DEFAULT_STEPS_PER_WAVELENGTH", "resolvable_wavelength", "check_resolvable",
    "Irregularity", "Harmonic", "CosineDip", "NoIrregularity", "harmonic", "cosine_dip", "none",
]
