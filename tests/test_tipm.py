"""TIPM (orchestrator/tipm/) against closed forms, independent computations and statistics
with tolerances derived from the number of segments or draws.

The end-to-end `vtim tipm` runs in a subprocess (a process that ran pythonfmu FMUs may abort
at exit); everything else is in process and needs no FMU.
"""
from __future__ import annotations

import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest
import scipy.signal
import scipy.stats
from scipy.signal import welch

from orchestrator import excitation as irr, tipm

DX = 0.25
BAND = (2.0, 200.0)
CHINA = irr.psd("china-ballastless")


def expected_welch(g, band, dx, nperseg, n):
    """E[Welch estimate] at lines n for a stationary process of one-sided PSD g on ``band``.

    E P(f) = dx/Σw² ∫ G(|ν|)·|W(f − ν)|² dν over one period (W: DTFT of the periodic Hann
    window that scipy's welch uses), evaluated on a grid 64× finer than the Welch lines.
    Accounts for the window's smearing, which matters where G is steep and at the band edges.
    """
    w = scipy.signal.get_window("hann", nperseg)
    pad = 64
    size = nperseg * pad
    w2 = np.abs(np.fft.fft(w, size)) ** 2
    nu = np.abs(np.fft.fftfreq(size, d=dx))
    inside = (nu >= 1 / band[1]) & (nu <= 1 / band[0])
    gb = np.zeros(size)
    gb[inside] = g(nu[inside])
    dnu = 1.0 / (size * dx)
    out = []
    for f in n:
        j = int(round(f * nperseg * dx))
        idx = (j * pad - np.arange(size)) % size
        out.append(dx / np.sum(w**2) * np.sum(gb * w2[idx]) * dnu)
    return np.array(out)


# ---------------------------------------------------------------- segments and PSD estimates


def gaussian_record(g, band, length, dx, seed):
    """A Gaussian sample of the one-sided PSD g: independent N(0, G·Δn) cosine and sine
    amplitudes on the FFT lines (unlike generate_profile, whose amplitudes are fixed)."""
    m = int(round(length / dx))
    n = np.fft.rfftfreq(m, d=dx)
    power = np.where((n >= 1 / band[1]) & (n <= 1 / band[0]), g(np.maximum(n, 1e-9)), 0.0) / (m * dx)
    rng = np.random.default_rng(seed)
    a, b = rng.standard_normal((2, n.size)) * np.sqrt(power)
    r = np.fft.irfft(0.5 * m * (a - 1j * b), n=m)
    return irr.IrregularityProfile(x=np.arange(m) * dx, r=r, band=band)


@pytest.mark.parametrize("kind", ["gaussian", "random-phase"])
def test_segment_psd_mean_matches_the_target_within_the_chi_square_scatter(kind):
    # constant track quality: a Gaussian process, or generate_profile (the demo record's base)
    record = (gaussian_record(CHINA, BAND, 20_000.0, DX, seed=5) if kind == "gaussian"
              else irr.generate_profile(CHINA, 20_000.0, DX, seed=5))
    n_seg = 40
    segs = tipm.segment_psds(record, n_seg, band=BAND, smoothing=0)
    m = int(round(segs.segment_length / DX))
    assert segs.psd.shape == (n_seg, segs.n.size)
    assert segs.segment_length == pytest.approx(500.0)
    # default resolution: the smallest power of two covering 200 m (1024 points = 256 m)
    assert segs.nperseg == 1024
    # Hann windows with 50 % overlap: K windows per segment; for a Gaussian process one
    # segment's estimate at a line is ~ G·χ²_ν/ν with 2/ν = (1/K)(1 + 2(K−1)/K·ρ²), ρ = 0.167
    # (Welch 1967); the mean of N independent segments has relative std sqrt(2/(ν N)).
    k = 1 + (m - segs.nperseg) // (segs.nperseg // 2)
    rel_sd = math.sqrt((1 + 2 * (k - 1) / k * 0.167**2) / k / n_seg)
    # the expectation includes the Hann window's smearing (steep G, band edges)
    target = expected_welch(CHINA, BAND, DX, segs.nperseg, segs.n)
    z = (segs.psd.mean(axis=0) / target - 1) / rel_sd
    assert segs.n.size > 100
    assert np.max(np.abs(z)) < 4.5          # ~127 lines: 4.5σ is exceeded with p < 1e-3
    if kind == "gaussian":
        # the scatter is the chi-square one: E[z²] = 1; ~60 effectively independent lines
        assert 0.5 < np.mean(z**2) < 1.6
    else:
        # fixed amplitudes: the segments share the record's deterministic power per band, so the
        # mean over segments scatters less than chi-square; the chi-square bound is an upper one
        assert np.mean(z**2) < 1.6
    # away from the band edges the estimate is the PSD itself to within the same scatter
    mid = (segs.n > 0.02) & (segs.n < 0.4)
    assert np.all(np.abs(segs.psd.mean(axis=0)[mid] / CHINA(segs.n[mid]) - 1) < 4.5 * rel_sd + 0.03)


@pytest.mark.parametrize("family", ["lognormal", "gamma"])
def test_fitted_distribution_has_the_sample_mean_and_variance(family):
    record = irr.synthetic_record(10.0, DX, seed=2, quality_length=500.0)
    segs = tipm.segment_psds(record, 40, band=BAND)
    dist = tipm.fit_distribution(segs, family)
    mean = segs.psd.mean(axis=0)
    var = segs.psd.var(axis=0, ddof=1)
    for j in range(segs.n.size):
        frozen = dist.frozen(j)           # scipy's own moments of the fitted distribution
        assert frozen.mean() == pytest.approx(mean[j], rel=1e-9)
        assert frozen.var() == pytest.approx(var[j], rel=1e-7)
    np.testing.assert_allclose(dist.std, np.sqrt(var), rtol=1e-12)
    # the normal scores used for the copula are standardised per frequency
    np.testing.assert_allclose(dist.scores.mean(axis=0), 0, atol=1e-12)
    np.testing.assert_allclose(dist.scores.std(axis=0, ddof=1), 1, rtol=1e-12)


def test_varying_track_quality_gives_a_real_spread_that_matches_the_segment_scatter():
    sigma, n_seg = 0.4, 40
    varying = irr.synthetic_record(20.0, DX, seed=3, quality_sigma=sigma, quality_length=2000.0)
    constant = irr.synthetic_record(20.0, DX, seed=3, quality_sigma=0.0)   # same phases, q ≡ 1
    d_var = tipm.fit_distribution(tipm.segment_psds(varying, n_seg, band=BAND))
    d_con = tipm.fit_distribution(tipm.segment_psds(constant, n_seg, band=BAND))
    # the quality factor q(x) = r_varying/r_constant (synthetic_record: r = q·r0), independently
    # of tipm; the PSD of segment k is scaled by Q_k = mean of q² over the segment
    q2 = (varying.r / np.where(constant.r == 0, np.nan, constant.r)) ** 2
    m = varying.r.size // n_seg
    big = np.abs(constant.r[: m * n_seg]) > 0.2 * np.std(constant.r)   # avoid 0/0
    Q = np.array([np.mean(seg[b]) for seg, b in zip(q2[: m * n_seg].reshape(n_seg, m),
                                                       big.reshape(n_seg, m))])
    cv_q2 = np.var(Q, ddof=1) / np.mean(Q) ** 2
    assert cv_q2 > 0.2   # the record really has a quality distribution (σ = 0.4 nominal → ~0.9)
    cv_var = d_var.std / d_var.mean
    cv_con = d_con.std / d_con.mean
    assert np.all(cv_var > 0.4)   # clearly > 0 at every frequency
    # P = Q·P0 with Q independent of the estimator scatter P0: 1 + CV² = (1 + CV_Q²)(1 + CV_0²).
    # Finite-N cross terms are O(1/√N) ≈ 16 % per line and independent between octaves, so the
    # median over the ~30 frequencies is within 20 %.
    ratio = (1 + cv_var**2) / (1 + cv_con**2)
    assert np.median(ratio) == pytest.approx(1 + cv_q2, rel=0.2)


def test_segments_shorter_than_the_longest_wavelength_are_refused():
    record = irr.generate_profile(CHINA, 2000.0, DX, seed=1)
    with pytest.raises(tipm.TipmError, match=r"shorter than the longest wavelength of interest 200 m; use at most 10"):
        tipm.segment_psds(record, 11, band=BAND)
    with pytest.raises(tipm.TipmError, match="at least 2|>= 2"):
        tipm.segment_psds(record, 1, band=BAND)


# ---------------------------------------------------------------- drawing representative PSDs


@pytest.fixture(scope="module")
def varying_dist():
    record = irr.synthetic_record(10.0, DX, seed=4, quality_length=500.0)
    return tipm.fit_distribution(tipm.segment_psds(record, 40, band=BAND))


@pytest.mark.parametrize("correlation", ["empirical", "independent"])
def test_drawn_psds_have_the_fitted_mean_within_the_sampling_error(varying_dist, correlation):
    dist = varying_dist
    n_draw = 4000
    drawn = tipm.draw_psds(dist, n_draw, seed=11, correlation=correlation)
    assert drawn.shape == (n_draw, dist.n.size)
    assert np.all(drawn > 0)
    # the mean of Ñ draws has standard deviation sd/√Ñ (CLT); 5σ over ~30 frequencies
    z = (drawn.mean(axis=0) - dist.mean) / (dist.std / math.sqrt(n_draw))
    assert np.max(np.abs(z)) < 5
    # the draws are distributed as fitted: KS distance per frequency within the 0.1 % critical
    # value 1.95/√Ñ
    for j in range(0, dist.n.size, 5):
        assert scipy.stats.kstest(drawn[:, j], dist.frozen(j).cdf).statistic < 1.95 / math.sqrt(n_draw)


def test_empirical_copula_reproduces_the_segment_correlation(varying_dist):
    dist = varying_dist
    drawn = tipm.draw_psds(dist, 4000, seed=3, correlation="empirical")
    z = scipy.stats.norm.ppf(dist.cdf(drawn))
    target = np.corrcoef(dist.scores, rowvar=False)
    got = np.corrcoef(z, rowvar=False)
    # standard error of a correlation estimate ≤ 1/√Ñ ≈ 0.016; 6σ over ~450 pairs
    assert np.max(np.abs(got - target)) < 6 / math.sqrt(4000)
    assert np.mean(target[np.triu_indices_from(target, 1)]) > 0.2   # quality couples frequencies
    indep = scipy.stats.norm.ppf(dist.cdf(tipm.draw_psds(dist, 4000, seed=3, correlation="independent")))
    off = np.corrcoef(indep, rowvar=False)[np.triu_indices(dist.n.size, 1)]
    assert np.max(np.abs(off)) < 6 / math.sqrt(4000)


def test_same_seed_same_draw(varying_dist):
    a = tipm.draw_psds(varying_dist, 5, seed=7)
    b = tipm.draw_psds(varying_dist, 5, seed=7)
    c = tipm.draw_psds(varying_dist, 5, seed=8)
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)


# ---------------------------------------------------------------- samples from a tabulated PSD


A_POW, K_POW = 2.0e-9, 2.5          # G(n) = A n^-k m²/(1/m): a power law, so log-log
POW_BAND = (2.0, 100.0)             # interpolation of its table is exact


def power_integral(lo, hi):
    return A_POW / (1 - K_POW) * (hi ** (1 - K_POW) - lo ** (1 - K_POW))


def test_tabulated_psd_interpolates_a_power_law_exactly():
    nodes = np.geomspace(1 / POW_BAND[1], 1 / POW_BAND[0], 25)
    spec = tipm.tabulated_psd(nodes, A_POW * nodes**-K_POW, POW_BAND)
    q = np.geomspace(nodes[0], nodes[-1], 301)
    np.testing.assert_allclose(spec(q), A_POW * q**-K_POW, rtol=1e-10)
    assert spec.band == pytest.approx(POW_BAND)
    assert irr.band_variance(spec) == pytest.approx(power_integral(0.01, 0.5), rel=1e-8)


def test_sample_of_a_tabulated_psd_reproduces_it_per_octave_and_its_rms():
    nodes = np.geomspace(1 / POW_BAND[1], 1 / POW_BAND[0], 25)
    g = A_POW * nodes**-K_POW
    seeds, length = range(10), 20_000.0
    acc, mean_square = 0.0, []
    for seed in seeds:
        p = tipm.sample_profile(nodes, g, length, DX, seed=seed, band=POW_BAND)
        n, psd = welch(p.r, fs=1 / DX, nperseg=int(5_000 / DX))
        acc = acc + psd
        mean_square.append(np.mean(p.r**2))
    psd = acc / len(seeds)
    dn = n[1] - n[0]
    edges = [1 / POW_BAND[1]]
    while edges[-1] * 2 < 1 / POW_BAND[0] * 0.999:
        edges.append(edges[-1] * 2)
    for lo, hi in zip(edges, edges[1:] + [1 / POW_BAND[0]]):
        sel = (n >= lo) & (n < hi)
        assert psd[sel].sum() * dn == pytest.approx(power_integral(lo, hi), rel=0.15), f"octave {lo:.4g}-{hi:.4g}"
    assert math.sqrt(np.mean(mean_square)) == pytest.approx(math.sqrt(power_integral(0.01, 0.5)), rel=0.02)
    a = tipm.sample_profile(nodes, g, 500.0, DX, seed=3, band=POW_BAND)
    b = tipm.sample_profile(nodes, g, 500.0, DX, seed=3, band=POW_BAND)
    np.testing.assert_array_equal(a.r, b.r)


def test_run_profile_is_flat_then_faded_in():
    values = np.ones(400)
    p = tipm.run_profile(values, 0.25, x_start=21.0, ramp=10.0, band=(2.0, 50.0))
    assert np.all(p.at(np.array([0.0, 10.0, 21.0])) == 0.0)
    assert p.at(26.0) == pytest.approx(0.5)                  # half-way up the raised cosine
    assert np.all(p.r[p.x >= 31.0] == 1.0)
    assert p.x[-1] == pytest.approx(21.0 + 399 * 0.25)


# ---------------------------------------------------------------- `vtim tipm` end to end


def vtim(*args, cwd):
    return subprocess.run([sys.executable, "-m", "orchestrator.cli", "tipm", *args], capture_output=True,
                          text=True, cwd=cwd, env=os.environ.copy(), timeout=300)


@pytest.fixture
def tiny_record(tmp_path):
    p = irr.generate_profile(CHINA, 40.0, DX, seed=3, band=(2.0, 10.0))
    return irr.write_profile(p, tmp_path / "tiny.txt")


TINY = ["--segments", "2", "--samples", "2", "--dt", "2e-4", "--lead-in-m", "25", "--ramp-m", "2"]


def test_vtim_tipm_end_to_end_on_a_tiny_record(tmp_path, tiny_record):
    out = tmp_path / "out"
    proc = vtim("--record", str(tiny_record), *TINY, "--out", str(out), cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.count("finished in") == 3          # progress per run: long + 2 samples
    for name in ("tipm_pdf.png", "tipm_psd.png", "tipm_irregularity.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    table = (out / "tipm_table.md").read_text()
    for label in ("car-body acceleration", "wheel–rail force", "rail displacement", "rail acceleration",
                  "ratio TIPM/long"):
        assert label in table
    report = json.loads((out / "tipm.json").read_text())
    assert set(report["comparison"]["responses"]) == set(tipm.RESPONSES)
    # the KS distances and RMS values recomputed from the runs' own histories with scipy
    x_from = report["config"]["x_start_m"] + report["config"]["lead_in_m"]
    long_run = tipm.read_responses(out / "runs" / "long", x_from=x_from)[0]
    sample_runs = [tipm.read_responses(out / "runs" / f"sample-{i:02d}", x_from=x_from)[0] for i in (1, 2)]
    for key, row in report["comparison"]["responses"].items():
        pooled = np.concatenate([s[key] for s in sample_runs])
        assert row["ks"] == pytest.approx(scipy.stats.ks_2samp(long_run[key], pooled).statistic, rel=1e-12), key
        assert row["rms_long"] == pytest.approx(np.std(long_run[key]), rel=1e-12), key
        assert row["rms_tipm"] == pytest.approx(np.std(pooled), rel=1e-12), key
        assert row["psd_ratio"]["lines"] > 0
    cost = report["cost"]
    assert cost["ratio_steps"] == pytest.approx(cost["tipm_steps"] / cost["long_steps"])
    # each sample ran lead-in + segment length (25 + 20 m) at 350 km/h, the long run 40 − 2 m
    v, dt = 350 / 3.6, 2e-4
    assert cost["tipm_steps"] == 2 * math.ceil(45.0 / (v * dt) - 1e-9)
    assert cost["long_steps"] == math.ceil(38.0 / (v * dt) - 1e-9)
    # the sample profiles `vtim run` read are files irregularity.read_profile accepts
    sample = irr.read_profile(out / "profiles" / "sample-01.txt")
    assert sample.band == (2.0, 10.0) and np.all(sample.at(np.array([0.0, 20.0])) == 0)
    # --analyse redoes the statistics from the folder alone, and gets the same numbers
    again = vtim("--analyse", str(out), cwd=tmp_path)
    assert again.returncode == 0, again.stderr
    redone = json.loads((out / "tipm.json").read_text())
    assert redone["comparison"] == report["comparison"] and redone["cost"] == report["cost"]
    # docs/tipm.md's demo section rewritten from the folder (python -m benchmarks.tipm --report):
    # only between its markers, with the folder's tables and its figures copied beside the document
    from orchestrator.tipm import report as tipm_report

    doc = tmp_path / "doc.md"
    doc.write_text(f"# TIPM\n\nbefore\n\n{tipm_report.DEMO_BEGIN}\nold result\n{tipm_report.DEMO_END}\n\nafter\n")
    machine = {"cpu": "a CPU", "cores": 2, "system": "Linux", "python": "CPython 3.11"}
    tipm_report.write_demo_section(doc, out, lambda figures: tipm_report.demo_section(
        redone, command="python -m benchmarks.tipm --report doc.md", vtim_command="vtim tipm --demo",
        commit="abc1234", machine=machine, load=((1.0, 2.0, 3.0), (4.0, 5.0, 6.0)), seconds=12.0, figures=figures))
    text = doc.read_text()
    assert text.startswith(f"# TIPM\n\nbefore\n\n{tipm_report.DEMO_BEGIN}\n") and "old result" not in text
    assert text.endswith(f"{tipm_report.DEMO_END}\n\nafter\n")
    assert tipm_report.markdown_table(redone).strip() in text
    prose = " ".join(text.split())  # (paragraphs are wrapped)
    assert "commit abc1234" in prose and "12 s in all" in prose and "1.0, 2.0, 3.0 at the start" in prose
    assert "2 segments of 20 m" in prose and "2 samples of 20 m" in prose
    for name in tipm_report.FIGURES:
        assert f"](figures/tipm/{name})" in text
        assert (tmp_path / "figures" / "tipm" / name).read_bytes() == (out / name).read_bytes()
    bare = tmp_path / "bare.md"  # no markers: refused, and left as it was
    bare.write_text("no markers\n")
    with pytest.raises(ValueError, match="tipm:demo"):
        tipm_report.write_demo_section(bare, out, lambda figures: "new")
    assert bare.read_text() == "no markers\n"


@pytest.mark.parametrize("args, message", [
    (["--segments", "2", "--samples", "3"], "--samples 3 is more than --segments 2"),
    (["--segments", "8", "--samples", "2"], "shorter than the longest wavelength of interest 10 m"),
    (["--segments", "two"], "invalid int value"),
    (["--segments", "2", "--samples", "2", "--band", "0.1", "10"], "outside|cannot|resolv"),
])
def test_vtim_tipm_bad_input_exits_2_with_one_line(tmp_path, tiny_record, args, message):
    out = tmp_path / "out"
    proc = vtim("--record", str(tiny_record), *args, "--out", str(out), cwd=tmp_path)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "error" in lines[0], proc.stderr
    assert any(m in lines[0] for m in message.split("|")), lines[0]
    assert not out.exists()


def test_vtim_tipm_bad_record_file_names_the_line(tmp_path):
    bad = tmp_path / "bad.txt"
    bad.write_text("0 0.1\n1 0.2\n2 abc\n")
    proc = vtim("--record", str(bad), "--out", str(tmp_path / "out"), cwd=tmp_path)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "line 3" in lines[0] and "non-numeric" in lines[0]
    missing = vtim("--record", str(tmp_path / "nope.txt"), cwd=tmp_path)
    assert missing.returncode == 2 and "cannot read" in missing.stderr
