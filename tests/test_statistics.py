"""Response statistics against closed forms (sinusoids, white noise, known distributions)."""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.stats import norm

from orchestrator.results import statistics as st
from orchestrator.results.statistics import StatisticsError


def sine(amplitude, freq, fs, duration, phase=0.3):
    t = np.arange(int(round(duration * fs))) / fs
    return t, amplitude * np.sin(2 * np.pi * freq * t + phase)


# ---------------------------------------------------------------- PDF


def test_pdf_integrates_to_one_and_matches_a_normal_density():
    x = np.random.default_rng(0).normal(2.0, 0.5, 200_000)
    centres, density = st.pdf(x, bins=60, range=(0.0, 4.0))
    width = centres[1] - centres[0]
    assert np.sum(density) * width == pytest.approx(1.0, rel=1e-12)   # normalised over the range
    # histogram density = mean of the pdf over a bin; bin of 0.067σ → pdf at the centre to 1e-3
    np.testing.assert_allclose(density, norm.pdf(centres, 2.0, 0.5), atol=0.02)


# ---------------------------------------------------------------- PSDs


@pytest.mark.parametrize("freq", [1.3, 12.0, 40.0])
def test_welch_psd_of_a_sinusoid_integrates_to_a2_over_2_and_peaks_at_f(freq):
    amplitude, fs = 0.7, 1000.0
    _, x = sine(amplitude, freq, fs, 60.0)
    f, p = st.welch_psd(x, fs, nperseg=8192)
    df = f[1] - f[0]
    assert np.sum(p) * df == pytest.approx(amplitude**2 / 2, rel=2e-3)
    assert abs(f[np.argmax(p)] - freq) <= df


def test_spatial_psd_of_white_noise_is_flat_at_2_sigma2_dx():
    sigma, dx = 2e-3, 0.25
    r = np.random.default_rng(1).normal(0.0, sigma, 400_000)
    n, g = st.spatial_psd(r, dx, nperseg=1024)
    assert n[-1] == pytest.approx(1 / (2 * dx))
    # one-sided white-noise density σ²/(f_s/2) = 2σ²dx; 780 averaged segments → ~4 % per line
    assert np.mean(g[1:-1]) == pytest.approx(2 * sigma**2 * dx, rel=0.01)


def test_fractional_octave_psd_of_white_noise_is_flat_with_the_variance_of_its_lines():
    """White noise of σ: level 2σ²/fs; where a band holds L ≥ 12 independent lines the spread
    of the average is ~1/√L (the claim of Welch-like variance)."""
    fs, sigma = 1000.0, 0.5
    x = np.random.default_rng(4).normal(0.0, sigma, 100_000)   # T = 100 s
    f, p, lines = st.fractional_octave_psd(x, fs, f_min=0.5, f_max=400.0)
    assert f[0] == pytest.approx(0.5) and f[-1] <= 400.0 and f.size == int(np.log2(800) * 24) + 1
    np.testing.assert_allclose(lines, f * (2 ** (1 / 12) - 2 ** (-1 / 12)) * 100.0, rtol=1e-12)
    level = p / (2 * sigma**2 / fs)
    many = lines >= 12
    assert f[many][0] == pytest.approx(12 * 6 / (np.log(2) * 100.0), rel=0.03)   # the documented threshold
    assert np.median(level[many]) == pytest.approx(1.0, rel=0.03)
    assert np.all(np.abs(level[many] - 1) < 4.5 / np.sqrt(lines[many]))   # ≈ 4.5 σ of the average


@pytest.mark.parametrize("freq", [1.07, 70.0])
def test_fractional_octave_psd_keeps_a_sinusoid_power_and_resolves_it_to_its_band(freq):
    """A sinusoid of amplitude a: ∫P df = a²/2 and the peak within the 1/6-octave half-band of
    f (or 1/T), from a record of 3 s: a resolution Welch with 8 segments (2.7 Hz) lacks."""
    fs, amplitude = 2000.0, 0.3
    _, x = sine(amplitude, freq, fs, 3.0)
    f, p, _ = st.fractional_octave_psd(x, fs, f_min=0.3, f_max=500.0, points_per_octave=48)
    assert np.trapezoid(p, f) == pytest.approx(amplitude**2 / 2, rel=0.03)
    assert abs(f[np.argmax(p)] - freq) <= max(freq * (2 ** (1 / 12) - 1), 1 / 3.0)


@pytest.mark.parametrize("n, pad", [(1000, 4), (999, 4), (1001, 3), (64, 1)])
def test_hann_periodogram_is_scipys(n, pad):
    """The numpy periodogram of the plots against scipy.signal.periodogram (Hann, constant
    detrend, density) for even and odd records and FFT lengths: the same lines, values equal
    to 1e-12 of the largest (round-off of two FFT codes and two window formulas)."""
    import scipy.signal

    x = np.random.default_rng(n).standard_normal(n) + 3.0 + np.sin(np.arange(n) * 0.3)
    f, p = st.hann_periodogram(x, 250.0, pad * n)
    f_ref, p_ref = scipy.signal.periodogram(x, fs=250.0, window="hann", nfft=pad * n, detrend="constant",
                                            scaling="density")
    np.testing.assert_array_equal(f, f_ref)
    np.testing.assert_allclose(p, p_ref, rtol=0, atol=1e-12 * p_ref.max())


def test_fractional_octave_psd_checks_its_inputs():
    with pytest.raises(StatisticsError, match=r"`fraction` must be a whole number >= 1"):
        st.fractional_octave_psd(np.ones(100), 10.0, fraction=0)
    with pytest.raises(StatisticsError, match=r"need f_min < f_max"):
        st.fractional_octave_psd(np.ones(100), 10.0, f_min=4.0, f_max=2.0)


def test_ensemble_average_psd_averages_signals_of_different_lengths():
    fs = 200.0
    rng = np.random.default_rng(2)
    signals = [rng.normal(0.0, s, size) for s, size in ((1.0, 40_000), (2.0, 60_000))]
    f, p = st.ensemble_average_psd(signals, fs, nperseg=512)
    assert f.size == 257
    # mean of the two white levels 2σ²/fs
    assert np.mean(p[1:-1]) == pytest.approx((2 * 1.0 / fs + 2 * 4.0 / fs) / 2, rel=0.02)
    with pytest.raises(StatisticsError, match=r"`signals\[1\]` has NaN"):
        st.ensemble_average_psd([np.ones(100), [0.0, np.nan]], fs)
    with pytest.raises(StatisticsError, match=r"shortest signal length 100"):
        st.ensemble_average_psd([np.ones(100), np.ones(1000)], fs, nperseg=512)


def test_psd_ratio_band():
    f = np.linspace(0.0, 100.0, 101)
    ref = 1.0 + f
    ratio = 1.0 + 0.01 * f   # 1.10 … 1.50 on 10–50 Hz
    out = st.psd_ratio_band(f, ratio * ref, ref, (10.0, 50.0))
    assert (out.min, out.median, out.max, out.lines) == pytest.approx((1.1, 1.3, 1.5, 41))
    with pytest.raises(StatisticsError, match="no frequency line in the band 200-300"):
        st.psd_ratio_band(f, ref, ref, (200.0, 300.0))
    with pytest.raises(StatisticsError, match="one shape"):
        st.psd_ratio_band(f, ref[:-1], ref, (10.0, 50.0))


# ---------------------------------------------------------------- indices


def test_wheel_load_reduction():
    p0 = 70e3
    t = np.linspace(0, 1, 1001)
    force = p0 * (1 - 0.3 * np.sin(2 * np.pi * 5 * t))   # minimum 0.7 P0 at t = 0.05
    assert st.wheel_load_reduction(force, p0) == pytest.approx(0.3)
    both = np.vstack([force, 0.5 * force])              # per wheelset, different static loads
    assert st.wheel_load_reduction(both, [p0, 0.25 * p0]) == pytest.approx(0.3)
    with pytest.raises(StatisticsError, match="`static_load` must be finite and > 0"):
        st.wheel_load_reduction(force, 0.0)


def sperling_closed_form(a_m_s2, f):
    """Wz = 0.896 (a³ F(f) / f)^0.1, a peak amplitude in cm/s², vertical weighting F."""
    a = 100.0 * a_m_s2
    weight = 0.325 * f**2 if f < 5.9 else (400.0 / f**2 if f <= 20.0 else 1.0)
    return 0.896 * (a**3 * weight / f) ** 0.1


@pytest.mark.parametrize("freq", [1.0, 4.5, 8.0, 16.0, 30.0])
def test_sperling_index_of_a_sinusoid_matches_the_closed_form(freq):
    fs, duration = 500.0, 20.0   # an integer number of periods: one FFT line carries all of it
    _, acc = sine(0.4, freq, fs, duration)
    assert st.sperling_index(acc, fs) == pytest.approx(sperling_closed_form(0.4, freq), rel=1e-9)


def test_sperling_index_of_two_sinusoids_sums_tenth_powers():
    fs = 500.0
    _, a1 = sine(0.3, 1.2, fs, 20.0)
    _, a2 = sine(0.5, 9.0, fs, 20.0, phase=1.1)
    expected = (sperling_closed_form(0.3, 1.2) ** 10 + sperling_closed_form(0.5, 9.0) ** 10) ** 0.1
    assert st.sperling_index(a1 + a2, fs) == pytest.approx(expected, rel=1e-9)


def test_sperling_weighting_pieces():
    f = np.array([0.5, 2.0, 5.0, 6.0, 10.0, 20.0, 25.0])
    np.testing.assert_allclose(st.sperling_weighting(f),
                               [0.325 * 0.25, 0.325 * 4, 0.325 * 25, 400 / 36, 4.0, 1.0, 1.0])


def test_sperling_needs_lines_in_the_band():
    with pytest.raises(StatisticsError, match=r"no FFT line of a 1 s record"):
        st.sperling_index(np.ones(100), 100.0, band=(0.2, 0.5))


# ---------------------------------------------------------------- comparisons


def test_ks_distance():
    a = np.linspace(0.0, 1.0, 10_001)
    assert st.ks_distance(a, a) == 0.0
    assert st.ks_distance(a, a + 2.0) == 1.0
    # two uniforms shifted by 0.3: sup|F_a − F_b| = 0.3
    assert st.ks_distance(a, a + 0.3) == pytest.approx(0.3, abs=2e-4)


def test_percentiles_and_extremes():
    x = np.arange(101.0)
    np.testing.assert_allclose(st.percentiles(x, [0, 50, 99]), [0.0, 50.0, 99.0])
    assert st.extremes(x) == (0.0, 100.0)
    with pytest.raises(StatisticsError, match=r"`q` must lie in \[0, 100\]"):
        st.percentiles(x, [101])


def test_bad_signals_are_named():
    with pytest.raises(StatisticsError, match=r"`signal` has NaN or inf at index 2"):
        st.welch_psd([0.0, 1.0, math.inf, 0.0], 10.0)
    with pytest.raises(StatisticsError, match=r"`fs` must be a finite number > 0, got -1"):
        st.welch_psd(np.zeros(64), -1.0)
    with pytest.raises(StatisticsError, match=r"`nperseg` must be between 2 and len\(signal\)=64"):
        st.welch_psd(np.zeros(64), 1.0, nperseg=128)


def test_fast_length_is_scipy_next_fast_len_for_real_transforms():
    """statistics.fast_length (the plots' padded periodogram length, without scipy.fft's import)
    is scipy.fft.next_fast_len(n, real=True): the least 2^a·3^b·5^c ≥ n."""
    import scipy.fft

    sizes = list(range(1, 3000)) + [4 * 90_859, 363_437, 2**20 - 1, 2**20 + 1, 10**7 + 3]
    assert [st.fast_length(n) for n in sizes] == [scipy.fft.next_fast_len(n, real=True) for n in sizes]
