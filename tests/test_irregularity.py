"""Irregularity spectra, samples, files and checks against the formulas of MODEL.md §6.

Reference spectra are transcribed here from MODEL.md, independently of the module, and
integrated with scipy.integrate.quad; samples are analysed with a Welch estimate.
"""
from __future__ import annotations

import math
import re
import warnings

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.signal import welch

from orchestrator import excitation as irr
from orchestrator.errors import IrregularityError, OutOfRangeError, ProfileFormatError, UnresolvableBandError
from orchestrator.excitation import BandCutWarning, ShortProfileWarning

# ---------------------------------------------------------------- reference spectra (MODEL.md §6)

CHINA = [(0.005, 0.0187, 1.0544e-5, 3.3891), (0.0187, 0.0474, 3.5588e-3, 1.9271),
         (0.0474, 0.1533, 1.9784e-2, 1.3643), (0.1533, 0.5, 3.9488e-4, 3.4516)]


def china_ref(n):
    """G(n) = A/n^k mm²/(1/m) → m²/(1/m)."""
    n = np.atleast_1d(np.asarray(n, float))
    out = np.empty_like(n)
    for i, v in enumerate(n):
        for lo, hi, a, k in CHINA:
            if v < hi or hi == 0.5:
                out[i] = a / v**k * 1e-6
                break
    return out


def german_ref(a_v):
    def g(n):
        om = 2 * np.pi * np.asarray(n, float)
        return 2 * np.pi * a_v * 0.8246**2 / ((om**2 + 0.0206**2) * (om**2 + 0.8246**2))
    return g


def fra_ref(a_v):
    def g(n):
        om = 2 * np.pi * np.asarray(n, float)
        return 2 * np.pi * 1e-4 * 0.25 * a_v * 0.8245**2 / (om**2 * (om**2 + 0.8245**2))
    return g


# Sato (1977), as tabulated by Zhai (Vehicle-Track Coupled Dynamics, 2020, §2.4): S(Ω) = A/Ω³
# m²/(rad/m), roughness coefficient A = 4.15e-8 (good rail) to 5.0e-7 m·rad (poor rail).
SATO_TABLE = {"good": 4.15e-8, "poor": 5.0e-7}


def sato_ref(a):
    def g(n):
        om = 2 * np.pi * np.asarray(n, float)
        return 2 * np.pi * a / om**3
    return g


REFERENCE = {
    "china-ballastless": (china_ref, (2.0, 200.0)),
    "german-low": (german_ref(4.032e-7), (1.0, 200.0)),
    "german-high": (german_ref(1.080e-6), (1.0, 200.0)),
    **{f"fra-{c}": (fra_ref(a), (1.524, 304.8))
       for c, a in enumerate((1.2107, 1.0181, 0.6816, 0.5376, 0.2095, 0.0339), start=1)},
    **{f"sato-{level}": (sato_ref(a), (0.05, 2.0)) for level, a in SATO_TABLE.items()},
}
LONG_WAVE = sorted(name for name in REFERENCE if not name.startswith("sato"))


def integral(g, n_lo, n_hi):
    """∫G dn by quad in ln n (the spectra are power laws), split at the Chinese breakpoints."""
    pts = [n_lo] + [p for p in (0.0187, 0.0474, 0.1533) if n_lo < p < n_hi] + [n_hi]
    return sum(quad(lambda u: float(np.squeeze(g(np.exp(u)))) * np.exp(u),
                    np.log(a), np.log(b), epsrel=1e-10, limit=200)[0]
               for a, b in zip(pts[:-1], pts[1:]))


# ---------------------------------------------------------------- spectra


def test_registry_holds_all_families_with_their_bands():
    assert set(irr.PSDS) == set(REFERENCE)
    for name, (_, band) in REFERENCE.items():
        spec = irr.psd(name)
        assert spec.name == name
        assert spec.band == pytest.approx(band, rel=1e-12)


@pytest.mark.parametrize("name", sorted(REFERENCE))
def test_psd_function_matches_the_standard_formula(name):
    ref, (lam_min, lam_max) = REFERENCE[name]
    n = np.geomspace(1 / lam_max, 1 / lam_min, 57)
    np.testing.assert_allclose(irr.psd(name)(n), ref(n), rtol=1e-12)


def test_china_rms_over_2_200_m_is_1_22_mm():
    # closed form of ∫ A n^-k dn over each piece
    var_mm2 = sum(a * (hi ** (1 - k) - lo ** (1 - k)) / (1 - k) for lo, hi, a, k in CHINA)
    assert math.sqrt(var_mm2) == pytest.approx(1.22, rel=0.02)
    assert irr.band_rms("china-ballastless") == pytest.approx(math.sqrt(var_mm2) * 1e-3, rel=1e-8)
    assert irr.band_variance("china-ballastless", (2.0, 200.0)) == pytest.approx(var_mm2 * 1e-6, rel=1e-8)


def test_unknown_psd_name_lists_the_known_ones():
    with pytest.raises(IrregularityError, match=r"unknown PSD 'chinese'.*china-ballastless.*fra-1"):
        irr.psd("chinese")


# ---------------------------------------------------------------- random samples

# Ensemble: 20 seeds × 20 km at dx = 0.25 m (Nyquist 2 cycles/m, above every band's top).
# Welch segments of 10 km give a resolution 1e-4 cycles/m, i.e. ≥ 30 lines in the lowest
# octave (n from 1/304.8 or 1/200 m), so Hann-window smearing at the band edges costs ~1 %
# of an octave's power. The generator draws random phases with fixed amplitudes (MODEL.md
# §6), so the spread across seeds is small; 60 averaged segments make the estimate stable.
ENSEMBLE_SEEDS = range(20)
ENSEMBLE_LENGTH = 20_000.0
ENSEMBLE_DX = 0.25
WELCH_SEGMENT = 10_000.0


def octaves(lam_min, lam_max):
    edges = [1.0 / lam_max]
    while edges[-1] * 2 < (1.0 / lam_min) * 0.999:
        edges.append(edges[-1] * 2)
    return list(zip(edges, edges[1:] + [1.0 / lam_min]))


@pytest.mark.parametrize("name", LONG_WAVE)
def test_ensemble_reproduces_the_psd_in_every_octave_and_the_rms(name):
    ref, (lam_min, lam_max) = REFERENCE[name]
    nperseg = int(WELCH_SEGMENT / ENSEMBLE_DX)
    acc = 0.0
    mean_square = []
    for seed in ENSEMBLE_SEEDS:
        p = irr.generate_profile(name, ENSEMBLE_LENGTH, ENSEMBLE_DX, seed=seed)
        n, g = welch(p.r, fs=1 / ENSEMBLE_DX, nperseg=nperseg)
        acc = acc + g
        mean_square.append(np.mean(p.r**2))
    g = acc / len(ENSEMBLE_SEEDS)
    dn = n[1] - n[0]
    for lo, hi in octaves(lam_min, lam_max):
        sel = (n >= lo) & (n < hi)
        estimate = g[sel].sum() * dn
        target = integral(ref, lo, hi)
        assert estimate == pytest.approx(target, rel=0.15), f"{name}: octave {lo:.4g}-{hi:.4g} 1/m"
    # RMS: each 20 km sample spans ~100 of the longest (200-300 m) waves, and the amplitudes
    # are fixed, so the mean square over a sample equals Σ a_k²/2 = ∫G dn up to cross terms of
    # order λ_max/L; the ensemble mean over 20 samples removes what is left.
    target_rms = math.sqrt(integral(ref, 1 / lam_max, 1 / lam_min))
    assert math.sqrt(np.mean(mean_square)) == pytest.approx(target_rms, rel=0.02)


def test_same_seed_same_sample_and_different_seeds_differ():
    a = irr.generate_profile("china-ballastless", 1000.0, 0.25, seed=7)
    b = irr.generate_profile("china-ballastless", 1000.0, 0.25, seed=7)
    c = irr.generate_profile("china-ballastless", 1000.0, 0.25, seed=8)
    np.testing.assert_array_equal(a.r, b.r)
    assert np.max(np.abs(a.r - c.r)) > 0.1 * np.std(a.r)
    assert (a.psd, a.seed, a.band) == ("china-ballastless", 7, (2.0, 200.0))
    np.testing.assert_array_equal(a.x, np.arange(4001) * 0.25)


def test_ifft_and_direct_cosine_sum_agree():
    a = irr.generate_profile("german-high", 600.0, 0.2, seed=3, band=(1.0, 100.0))
    b = irr.generate_profile("german-high", 600.0, 0.2, seed=3, band=(1.0, 100.0), method="cosine")
    np.testing.assert_allclose(a.r, b.r, rtol=0, atol=1e-12 * np.max(np.abs(a.r)))


def test_sub_band_has_the_sub_band_variance():
    p = irr.generate_profile("fra-5", 10_000.0, 0.25, seed=1, band=(5.0, 50.0))
    target = integral(REFERENCE["fra-5"][0], 1 / 50.0, 1 / 5.0)
    assert np.mean(p.r**2) == pytest.approx(target, rel=0.02)
    assert p.band == (5.0, 50.0)


def test_band_outside_the_valid_range_is_refused():
    with pytest.raises(IrregularityError, match=r"band 0\.5-200 m is outside the valid band.*2-200 m"):
        irr.generate_profile("china-ballastless", 1000.0, 0.1, seed=0, band=(0.5, 200.0))
    with pytest.raises(IrregularityError, match=r"band 2-400 m .*1\.524-304\.8 m"):
        irr.generate_profile("fra-4", 1000.0, 0.1, seed=0, band=(2.0, 400.0))
    with pytest.raises(IrregularityError, match=r"lambda_min < lambda_max"):
        irr.generate_profile("fra-4", 1000.0, 0.1, seed=0, band=(20.0, 10.0))


def test_bad_generator_parameters_are_named():
    with pytest.raises(IrregularityError, match=r"dx=1.5 m cannot represent .* 2 m"):
        irr.generate_profile("china-ballastless", 1000.0, 1.5, seed=0)
    with pytest.raises(IrregularityError, match=r"`length` must be a finite number > 0, got -1"):
        irr.generate_profile("china-ballastless", -1.0, 0.25, seed=0)
    with pytest.raises(IrregularityError, match=r"`seed` must be an integer >= 0, got 1.5"):
        irr.generate_profile("china-ballastless", 100.0, 0.25, seed=1.5)
    with pytest.raises(IrregularityError, match=r"`method` must be 'ifft' or 'cosine'"):
        irr.generate_profile("china-ballastless", 100.0, 0.25, seed=1, method="fft")


def test_short_profile_warns_that_long_waves_are_missing():
    with pytest.warns(ShortProfileWarning, match=r"shorter than the longest wavelength.*200 m"):
        irr.generate_profile("china-ballastless", 100.0, 0.25, seed=0)


# ---------------------------------------------------------------- synthetic record


def test_synthetic_record_keeps_the_spectrum_and_scatters_segment_power():
    spec = REFERENCE["china-ballastless"][0]
    sigma, seeds, segment = 0.3, range(5), 1000.0
    nperseg = int(WELCH_SEGMENT / 0.25)
    acc, excess = 0.0, []
    for seed in seeds:
        rec = irr.synthetic_record(50.0, 0.25, seed, quality_sigma=sigma)
        flat = irr.synthetic_record(50.0, 0.25, seed, quality_sigma=0.0)
        assert rec.x[-1] == pytest.approx(50_000.0)
        n, g = welch(rec.r, fs=4.0, nperseg=nperseg)
        acc = acc + g
        k = int(segment / 0.25)
        log_var = [np.log(np.var(rec.r[i:i + k])) for i in range(0, rec.r.size - k + 1, k)]
        log_var0 = [np.log(np.var(flat.r[i:i + k])) for i in range(0, flat.r.size - k + 1, k)]
        excess.append(np.var(log_var) - np.var(log_var0))
    g = acc / len(seeds)
    dn = n[1] - n[0]
    # modulation over ~2 km barely moves power between frequencies of 1/200-1/2 cycles/m
    for lo, hi in octaves(2.0, 200.0):
        sel = (n >= lo) & (n < hi)
        assert g[sel].sum() * dn == pytest.approx(integral(spec, lo, hi), rel=0.15)
    # log of a segment's variance gains 2σ·g (g ~ N(0,1), nearly constant over 1 km with
    # ℓ = 2 km, so a little less than (2σ)² is expected): the segment PSDs have a distribution
    assert 0.6 * (2 * sigma) ** 2 < np.mean(excess) < 1.25 * (2 * sigma) ** 2


# ---------------------------------------------------------------- files


def test_write_then_read_round_trip(tmp_path):
    p = irr.generate_profile("china-ballastless", 500.0, 0.25, seed=11, band=(2.0, 100.0))
    path = irr.write_profile(p, tmp_path / "profile.txt")
    header = [line for line in path.read_text().splitlines() if line.startswith("#")]
    assert any("r [mm]" in line for line in header)
    q = irr.read_profile(path)
    np.testing.assert_array_equal(q.x, p.x)
    np.testing.assert_allclose(q.r, p.r, rtol=1e-15, atol=0)
    assert (q.psd, q.seed, q.band) == (p.psd, p.seed, p.band)
    # in metres too, and the header's unit wins over a contradicting argument
    irr.write_profile(p, tmp_path / "m.txt", r_unit="m")
    np.testing.assert_array_equal(irr.read_profile(tmp_path / "m.txt").r, p.r)
    with pytest.raises(ProfileFormatError, match=r"r_unit.*'mm'.*contradicts.*'m'"):
        irr.read_profile(tmp_path / "m.txt", r_unit="mm")


def test_read_measured_record_comma_whitespace_comments_units(tmp_path):
    path = tmp_path / "measured.csv"
    path.write_text("# inspection car, km 12\n\n0.0, 1.5\n0.25 ,-2.0  # spike\n"
                    "   0.5\t0.25\n0.75,0\n")
    p = irr.read_profile(path)
    np.testing.assert_array_equal(p.x, [0.0, 0.25, 0.5, 0.75])
    np.testing.assert_allclose(p.r, [1.5e-3, -2.0e-3, 0.25e-3, 0.0])
    assert p.psd is None and p.band is None
    q = irr.read_profile(path, x_unit="km", r_unit="m")
    np.testing.assert_allclose(q.x, [0.0, 250.0, 500.0, 750.0])
    np.testing.assert_allclose(q.r, [1.5, -2.0, 0.25, 0.0])


@pytest.mark.parametrize("text, line, what", [
    ("0 1\n1 2\n0.5 3\n", 3, r"x=0\.5 is not greater than x=1\.0 on line 2"),
    ("0 1\n1 2\n1 3\n", 3, r"not greater than"),
    ("# c\n0 1\n1 nan\n", 3, r"NaN or inf"),
    ("0 1\n1 inf\n", 2, r"NaN or inf"),
    ("0 1\n1 2\nx r\n", 3, r"non-numeric"),
    ("0 1\n1 2 3\n", 2, r"expected 2 columns .*found 3"),
    ("0 1\n2\n", 2, r"expected 2 columns .*found 1"),
    ("0 1\n1,,2\n", 2, r"expected 2 columns"),
])
def test_bad_records_name_file_and_line(tmp_path, text, line, what):
    path = tmp_path / "bad.txt"
    path.write_text(text)
    with pytest.raises(ProfileFormatError) as info:
        irr.read_profile(path)
    message = str(info.value)
    assert str(path) in message
    assert f"line {line}:" in message
    assert re.search(what, message), message


def test_too_few_points_and_missing_file(tmp_path):
    path = tmp_path / "one.txt"
    path.write_text("# only one\n0 1\n")
    with pytest.raises(ProfileFormatError, match=r"at least 2 data lines, found 1"):
        irr.read_profile(path)
    with pytest.raises(ProfileFormatError, match=r"missing\.txt: cannot read"):
        irr.read_profile(tmp_path / "missing.txt")


def test_profile_from_arrays_is_validated():
    with pytest.raises(IrregularityError, match=r"strictly increasing; x\[2\]"):
        irr.IrregularityProfile(np.array([0.0, 1.0, 0.5]), np.zeros(3))
    with pytest.raises(IrregularityError, match=r"non-finite value at index 1"):
        irr.IrregularityProfile(np.array([0.0, 1.0, 2.0]), np.array([0.0, np.nan, 0.0]))


# ---------------------------------------------------------------- interpolation


def test_interpolation_is_linear_and_vectorised():
    x = np.array([0.0, 1.0, 3.0])
    p = irr.IrregularityProfile(x, np.array([0.0, 2.0, -2.0]))
    np.testing.assert_allclose(p.at([0.0, 0.5, 1.0, 2.0, 3.0]), [0.0, 1.0, 2.0, 0.0, -2.0])
    assert isinstance(p.at(0.25), float) and p.at(0.25) == pytest.approx(0.5)
    assert irr.interpolate(p, np.array([[0.5], [2.0]])).shape == (2, 1)


def test_interpolation_outside_the_profile_is_an_error():
    p = irr.generate_profile("china-ballastless", 300.0, 0.25, seed=0)
    with pytest.raises(OutOfRangeError, match=r"x=300\.5 m is outside the profile range \[0, 300\] m"):
        p.at([10.0, 300.5])
    with pytest.raises(OutOfRangeError, match=r"x=-1 m is outside"):
        p.at(-1.0)


# ---------------------------------------------------------------- resolvability and low-pass

V, DT = 97.2, 1e-4   # 350 km/h, the paper's step: limit 10·v·Δt = 0.0972 m


def test_resolvable_band_passes_unchanged():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert irr.check_resolvable((2.0, 200.0), V, DT) == (2.0, 200.0)
        assert irr.check_resolvable(irr.psd("fra-6"), V, DT) == irr.psd("fra-6").band
        assert irr.check_resolvable(irr.none(), V, DT) is None


def test_unresolvable_band_is_refused():
    limit = 10 * V * DT
    with pytest.raises(UnresolvableBandError,
                       match=r"band 0\.05-200 m cannot be run.*below 0\.0972 m.*dt to <= 5\.14e-05 s"):
        irr.check_resolvable((0.05, 200.0), V, DT, mode="refuse")
    assert irr.resolvable_wavelength(V, DT) == pytest.approx(limit)


def test_unresolvable_band_is_cut_with_a_warning():
    limit = 10 * V * DT
    with pytest.warns(BandCutWarning, match=r"cut wavelengths 0\.05-0\.0972 m .*v=97\.2 m/s and dt=0\.0001 s"):
        band = irr.check_resolvable((0.05, 200.0), V, DT, mode="cut")
    assert band == pytest.approx((limit, 200.0))
    with pytest.raises(UnresolvableBandError, match="nothing of the band would remain"):
        irr.check_resolvable(irr.harmonic(1e-3, 0.05), V, DT, mode="cut")


def test_measured_record_band_comes_from_its_spacing():
    x = np.arange(0, 100.001, 0.04)   # shortest representable wave 0.08 m < 0.0972 m
    p = irr.IrregularityProfile(x, np.zeros_like(x))
    with pytest.raises(UnresolvableBandError):
        irr.check_resolvable(p, V, DT)


def test_lowpass_removes_short_waves_and_keeps_long_ones():
    x = np.arange(0.0, 400.0 + 1e-9, 0.05)
    long = 1e-3 * np.sin(2 * np.pi * x / 20.0 + 0.3)
    short = 0.5e-3 * np.sin(2 * np.pi * x / 0.5 + 1.0)
    p = irr.IrregularityProfile(x, long + short)
    q = irr.lowpass(p, 1.0)
    interior = (x > 5.0) & (x < 395.0)   # a sharp cut rings within a few λ_min of the ends
    assert np.max(np.abs(q.r - long)[interior]) < 1e-2 * 1e-3
    assert q.band == (1.0, 400.0)
    with pytest.raises(IrregularityError, match="uniformly sampled"):
        irr.lowpass(irr.IrregularityProfile([0.0, 1.0, 3.0], [0.0, 0.0, 0.0]), 1.0)


# ---------------------------------------------------------------- deterministic shapes


def test_cosine_dip_shape():
    dip = irr.cosine_dip(depth=2e-3, length=4.0, position=10.0)
    x = np.array([0.0, 10.0, 11.0, 12.0, 13.0, 14.0, 20.0])
    expected = [0.0, 0.0, 1e-3 * (1 - np.cos(np.pi / 2)), 2e-3, 1e-3, 0.0, 0.0]
    np.testing.assert_allclose(dip.at(x), expected, atol=1e-15)
    assert dip.band == (4.0, 4.0)


def test_harmonic_and_none():
    h = irr.harmonic(1e-3, 8.0)
    x = np.linspace(0, 16, 33)
    np.testing.assert_allclose(h.at(x), 1e-3 * np.sin(2 * np.pi * x / 8.0))
    assert irr.none().at(5.0) == 0.0
    np.testing.assert_array_equal(irr.none().at(x), np.zeros_like(x))


def test_deterministic_shapes_are_validated():
    with pytest.raises(IrregularityError, match=r"`length` must be a finite number > 0, got -1"):
        irr.cosine_dip(1e-3, -1.0, 0.0)
    with pytest.raises(IrregularityError, match=r"`depth` must be a finite number, got nan"):
        irr.cosine_dip(float("nan"), 1.0, 0.0)
    with pytest.raises(IrregularityError, match=r"`wavelength` must be a finite number > 0"):
        irr.harmonic(1e-3, 0.0)
    with pytest.raises(IrregularityError, match=r"`amplitude` must be a finite number >= 0"):
        irr.harmonic(-1e-3, 1.0)


def test_same_seed_gives_the_same_rail_for_any_run_distance_and_speed():
    """A scenario's rail sample depends on its seed and band, not on how far or fast it runs."""
    from orchestrator.scenario import Scenario, make_irregularity

    x = np.linspace(-20.0, 290.0, 5001)
    rails = [make_irregularity(Scenario(distance_m=d, speed_m_s=v, plots=False)).at(x)
             for d, v in ((300.0, 350 / 3.6), (1000.0, 350 / 3.6), (5000.0, 250 / 3.6))]
    assert np.all(rails[0] == rails[1]) and np.all(rails[0] == rails[2])
    other = make_irregularity(Scenario(distance_m=300.0, irregularity={"type": "psd", "seed": 2})).at(x)
    assert np.corrcoef(rails[0], other)[0, 1] < 0.5  # another seed is another rail
    assert 0.8e-3 < np.std(rails[0]) < 2e-3  # and a rail of the Chinese spectrum (1.22 mm RMS)


def test_same_seed_gives_the_same_first_kilometre_for_a_1_km_and_a_20_km_run():
    """The rail is generated in blocks and a seed defines it on the whole line: the first km
    (and the 50 m behind the start) of a 1 km and of a 20 km run are the same numbers; a run
    starting at x_start = 700 m sees the same rail there too."""
    from orchestrator.scenario import Scenario, make_irregularity

    x = np.arange(-50.0, 1000.0, 0.01)
    short, long_ = (make_irregularity(Scenario(distance_m=d, plots=False)) for d in (1000.0, 20_000.0))
    np.testing.assert_array_equal(short.at(x), long_.at(x))
    later = make_irregularity(Scenario(distance_m=300.0, x_start_m=700.0, plots=False))
    np.testing.assert_array_equal(later.at(x[x > 650]), short.at(x[x > 650]))


def _ensemble_octaves(profile_of_seed, seeds, length, band):
    """Welch PSD of ``seeds`` samples over ``length`` m, integrated per octave of ``band``."""
    acc, dx = 0.0, None
    for seed in seeds:
        p = profile_of_seed(seed)
        dx = p.dx
        r = p.at(np.arange(0.0, length, dx))
        n, g = welch(r, fs=1 / dx, nperseg=int(round(1600.0 / dx)))
        acc = acc + g
    g = acc / len(seeds)
    dn = n[1] - n[0]
    return [(lo, hi, g[(n >= lo) & (n < hi)].sum() * dn) for lo, hi in octaves(*band)]


def test_block_profile_reproduces_the_spectrum_in_every_octave():
    """White noise per block shaped by the √G filter: 6 seeds × 20 km (several blocks each)
    against ∫G dn in closed form (band_variance) per octave of 2–200 m. Welch segments of
    1.6 km; the lowest octave (100–200 m) has ~ 6·12·(8–16 lines) estimates: ±10 % is 3
    standard errors there, and the filter's Tukey taper leaks < 2 % at the band's edges."""
    band = irr.psd("china-ballastless").band
    rows = _ensemble_octaves(lambda seed: irr.BlockProfile("china-ballastless", seed=seed), range(6), 20_000.0, band)
    for lo, hi, power in rows:
        ref = irr.band_variance("china-ballastless", (1 / hi, 1 / lo))
        assert power == pytest.approx(ref, rel=0.10), f"octave {1 / hi:.3g}-{1 / lo:.3g} m"


def test_block_profile_of_two_spectra_is_their_independent_sum_and_constant_in_memory():
    bands = [(2.0, 200.0), (0.1, 2.0)]
    both = irr.BlockProfile(["china-ballastless", "sato-good"], seed=4, bands=bands)
    assert both.band == (0.1, 200.0) and both.dx == pytest.approx(0.1 / 40)  # 32 points per 0.1 m, as dense
    x = np.arange(0.0, 3000.0, both.dx)
    r = both.at(x)
    # variance of the sum: the two bands' closed-form variances added (independent components)
    total = irr.band_variance("china-ballastless", bands[0]) + irr.band_variance("sato-good", bands[1])
    assert np.var(r) == pytest.approx(total, rel=0.2)  # 3 km: the 200 m waves make the spread
    # continuous across a block boundary (the rail is one filtered noise, not joined pieces)
    for c in both.components:
        edge = c.block * c.dx
        step = np.abs(np.diff(both.at(edge + c.dx * np.arange(-3, 4))))
        assert step.max() < 10 * np.median(np.abs(np.diff(both.at(edge + 50 + c.dx * np.arange(-300, 300)))))
    # far along, the profile holds at most MAX_CACHED_BLOCKS blocks (the 3 km read at once
    # above spans more than that many of the short waves' blocks): memory independent of distance
    for far in (1e5, 1e6):
        both.at(np.array([far, far - 20.0]))
    assert all(len(c._cache) <= c.slots <= irr.BlockProfile.MAX_CACHED_BLOCKS for c in both.components)


# ---------------------------------------------------------------- short waves and sums of spectra


def test_sato_coefficients_are_those_of_the_source_table():
    """G(n) = 2π A/(2πn)³ with A from the table; at λ = 1 m (Ω = 2π) S = A/(2π)³."""
    for level, a in SATO_TABLE.items():
        spec = irr.psd(f"sato-{level}")
        assert float(spec(1.0)) == pytest.approx(2 * np.pi * a / (2 * np.pi) ** 3, rel=1e-12)
        n = np.geomspace(0.5, 20.0, 9)
        np.testing.assert_allclose(spec(n) * n**3, spec(1.0), rtol=1e-12)  # a pure n⁻³ law
    # variance over a band in closed form: ∫ A/Ω³ dΩ = A/2 (Ω_lo⁻² − Ω_hi⁻²)
    om_lo, om_hi = 2 * np.pi / 2.0, 2 * np.pi / 0.1
    assert irr.band_variance("sato-good", (0.1, 2.0)) == pytest.approx(
        4.15e-8 / 2 * (om_lo**-2 - om_hi**-2), rel=1e-9)


@pytest.mark.parametrize("name", ["sato-good", "sato-poor"])
def test_short_wave_ensemble_has_the_variance_of_its_formula_in_every_octave(name):
    """10 seeds × 2 km at dx = 0.02 m (Nyquist 25 cycles/m, above the band's 20); Welch
    segments of 100 m give ≥ 50 lines in the lowest octave (0.5–1 cycles/m)."""
    ref, (lam_min, lam_max) = REFERENCE[name]
    dx, nperseg = 0.02, 5000
    acc = 0.0
    for seed in range(10):
        p = irr.generate_profile(name, 2000.0, dx, seed=seed)
        n, g = welch(p.r, fs=1 / dx, nperseg=nperseg)
        acc = acc + g
    g = acc / 10
    dn = n[1] - n[0]
    for lo, hi in octaves(lam_min, lam_max):
        sel = (n >= lo) & (n < hi)
        assert g[sel].sum() * dn == pytest.approx(integral(ref, lo, hi), rel=0.15), f"octave {lo:.4g}-{hi:.4g} 1/m"


def test_sum_of_spectra_is_the_sum_of_independent_components_with_derived_seeds():
    bands = [(2.0, 200.0), (0.1, 2.0)]
    total = irr.generate_components(["china-ballastless", "sato-good"], 2000.0, seed=4, bands=bands)
    assert total.psd == "china-ballastless+sato-good" and total.band == (0.1, 200.0) and total.seed == 4
    # dense enough to interpolate linearly: 32 points per shortest wavelength, no reconstruction
    assert total.dx == pytest.approx(0.1 / 40) and total.dense[0] is total.x.base
    # component 0 is the one-spectrum sample of the same seed (drawn at its own 0.05 m) ...
    alone = irr.generate_profile("china-ballastless", 2000.0, 0.05, seed=4)
    short = irr.generate_profile("sato-good", 2000.0, 0.01, seed=4, band=bands[1], stream=1, oversample=4)
    n = total.x.size
    np.testing.assert_allclose(total.r[::20], alone.r[: (n - 1) // 20 + 1] + short.r[:n:20], rtol=0, atol=1e-15)
    # ... and component 1 is independent of it, from default_rng([seed, 1])
    assert abs(np.corrcoef(short.r[:n:7], (total.r - short.r[:n])[::7])[0, 1]) < 0.05
    assert np.std(short.r) == pytest.approx(irr.band_rms("sato-good", bands[1]), rel=0.05)


def test_sum_of_spectra_needs_separate_bands_one_per_spectrum():
    with pytest.raises(IrregularityError, match=r"bands overlap: german-low 1-200 m and china-ballastless 2-200 m"):
        irr.generate_components(["china-ballastless", "german-low"], 1000.0, seed=1)
    with pytest.raises(IrregularityError, match=r"one band per spectrum \(2\), got 1"):
        irr.generate_components(["china-ballastless", "sato-good"], 1000.0, seed=1, bands=[(2.0, 200.0)])


def test_scenario_composes_spectra_and_cuts_each_band_to_what_dt_resolves():
    from orchestrator.errors import ScenarioError
    from orchestrator.scenario import Scenario, from_dict, make_irregularity

    both = {"type": "psd", "psd": ["china-ballastless", "sato-good"], "seed": 3}
    with pytest.warns(BandCutWarning, match=r"cut wavelengths 0\.05-0\.09722 m from the band 0\.05-2 m"):
        p = make_irregularity(Scenario(distance_m=100.0, irregularity=both))   # 10 steps per 0.0972 m
    assert p.band == pytest.approx((0.0972222, 200.0), rel=1e-6) and np.isfinite(p.at(-500.0))  # defined everywhere
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        q = make_irregularity(Scenario(distance_m=100.0, dt_s=5e-5, irregularity={**both, "band_m": [[2, 200], [0.1, 2]]}))
    assert q.band == (0.1, 200.0)
    one = make_irregularity(Scenario(distance_m=100.0, irregularity={"type": "psd", "psd": ["china-ballastless"], "seed": 3}))
    same = make_irregularity(Scenario(distance_m=100.0, irregularity={"type": "psd", "seed": 3, "band_m": [2, 200]}))
    x = np.linspace(-60.0, 200.0, 2001)
    np.testing.assert_array_equal(one.at(x), same.at(x))
    for bad, what in (({"psd": []}, r"irregularity\.psd = \[\] is not allowed"),
                      ({"psd": ["china-ballastless", "sato-good"], "band_m": [2, 200]},
                       r"irregularity\.band_m = \[2, 200\] is not allowed: one \[lambda_min, lambda_max\] pair in m per spectrum \(2\)"),
                      ({"psd": ["china-ballastless", "sato"]}, r"unknown PSD 'sato'")):
        with pytest.raises(ScenarioError, match=what):
            from_dict({"irregularity": {"type": "psd", **bad}})


# ---------------------------------------------------------------- band-limited reconstruction


def test_coarse_record_is_reconstructed_band_limited_with_images_at_the_stated_level():
    """A wave of 0.6 m sampled every 0.25 m (just above the record's Nyquist wavelength 0.5 m):
    linear interpolation puts images at k/dx ± n of relative amplitude up to ~(dx n)²·…; the
    reconstruction returns the wave itself, with images on its 0.25/16 m grid at most
    (h n)² ≈ 7e-4 of it (h = 0.015625 m; 32 points per 0.5 m)."""
    lam, dx = 0.6, 0.25
    x = np.arange(0, 600.0 + dx / 2, dx)
    # (a cosine with whole periods: even at both ends, so the mirrored record has no slope kink,
    # whose content above the Nyquist would fold onto a line at 1/(2dx) of relative size ~1/N)
    record = irr.IrregularityProfile(x, 1e-3 * np.cos(2 * np.pi * x / lam))
    xd, rd = record.dense
    assert xd[1] - xd[0] == pytest.approx(dx / 16) and np.all(rd[::16] == record.r)
    xq = np.arange(100.0, 500.0, 0.001)  # away from the mirrored ends
    exact = 1e-3 * np.cos(2 * np.pi * xq / lam)
    error = record.at(xq) - exact
    linear = np.interp(xq, record.x, record.r) - exact
    h = dx / 16
    assert np.max(np.abs(error)) < (np.pi * h / lam) ** 2 / 2 * 1e-3   # linear interpolation of the wave on h
    assert np.max(np.abs(error)) < 0.01 * np.max(np.abs(linear))
    # the images: spectral lines of r(xq) other than 1/λ, against the wave's own line
    spec = np.abs(np.fft.rfft(record.at(xq) * np.hanning(xq.size)))
    freq = np.fft.rfftfreq(xq.size, 0.001)
    main = spec[np.argmin(np.abs(freq - 1 / lam))]
    off = spec[np.abs(freq - 1 / lam) > 0.05]
    assert off.max() / main < 1.2 * (h / lam) ** 2
    lin_spec = np.abs(np.fft.rfft(np.interp(xq, record.x, record.r) * np.hanning(xq.size)))
    assert lin_spec[np.abs(freq - 1 / lam) > 0.05].max() / main > 0.05  # what linear gave: the 1/dx − n image


def test_fine_or_non_uniform_profiles_are_interpolated_as_they_are():
    fine = irr.generate_profile("china-ballastless", 500.0, 0.05, seed=1)   # 40 points per 2 m
    assert fine.dense[0] is fine.x.base
    x = np.array([0.0, 1.0, 3.0, 3.5])
    uneven = irr.IrregularityProfile(x, np.array([0.0, 2.0, -2.0, 0.0]))
    assert uneven.dense[0] is uneven.x.base


def test_record_of_a_band_limited_profile_reproduces_it():
    """Every 25th sample (dx = 0.25 m) of a 2–200 m sample at 0.01 m gives back the sample:
    the record holds all of its band below its Nyquist 2 cycles/m."""
    fine = irr.generate_profile("china-ballastless", 2000.0, 0.01, seed=1)
    record = irr.IrregularityProfile(fine.x[::25], fine.r[::25])
    xq = np.linspace(300.0, 1700.0, 20001)
    err = np.max(np.abs(record.at(xq) - fine.at(xq)))
    assert err < 1e-4 * np.std(fine.r)
    assert np.max(np.abs(np.interp(xq, record.x, record.r) - fine.at(xq))) > 30 * err


def test_block_rail_refuses_a_position_that_is_not_finite_wherever_it_is():
    """NaN or inf in any place of x is refused (min and max alone miss a NaN after the first)."""
    rail = irr.BlockProfile("china-ballastless", seed=1)
    for x in ([10.0, np.nan], [np.nan, 10.0], [10.0, 5.0, np.inf], [-np.inf, 10.0]):
        with pytest.raises(OutOfRangeError, match="NaN or inf"):
            rail.at(np.array(x))
    np.testing.assert_array_equal(rail.at(np.array([10.0, 5.0])), [rail.at(10.0), rail.at(5.0)])


def test_block_rail_compiled_lookup_is_numpy_interp_per_component_summed():
    """BlockProfile.at's compiled lookup (fmu_track/_kernels.c interp_sum) gives the numbers of
    the general path (numpy.interp in each component's block, summed), bit for bit, for wheels
    moving along over block boundaries and nodes; it does the common step (all wheels inside
    the blocks used last) and leaves the rest (wheels on both sides of a block boundary: 20 m
    of every 330 m) to the general path; refuses NaN the same."""
    from fmu_track import kernels

    if not kernels.available():
        pytest.skip("fmu_track._kernels not built")
    bands = [(2.0, 200.0), (0.1, 2.0)]
    fast = irr.BlockProfile(["china-ballastless", "sato-good"], seed=4, bands=bands)
    plain = irr.BlockProfile(["china-ballastless", "sato-good"], seed=4, bands=bands)
    assert fast._interp_sum is not None
    plain._interp_sum = None
    calls = []
    lookup = fast._interp_sum
    fast._interp_sum = lambda *a: calls.append(lookup(*a)) or calls[-1]
    wheels = np.array([0.0, -2.5, -17.5, -20.0])
    short = fast.components[1]
    edge = short.block * short.dx  # the short waves' first block boundary, passed on the way
    steps = np.arange(0.0, edge + 40.0, 0.0272)  # ≈ 350 km/h × 0.28 ms
    steps = np.concatenate([steps, edge + short.dx * np.arange(-3, 4)])  # wheels on the nodes at the edge
    for s in steps:
        x = wheels + 30.0 + s
        assert np.array_equal(fast.at(x), plain.at(x)), s
    # every step but those with wheels on both sides of the boundary (a quarter of this path)
    assert calls.count(True) > 0.75 * steps.size and calls.count(False) >= 1
    with pytest.raises(OutOfRangeError, match="NaN or inf"):
        fast.at(np.array([40.0, np.nan, 30.0, 20.0]))
