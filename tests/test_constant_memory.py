"""Memory that does not grow with a run's length (issue 15): the results writer and the
irregularity's blocks hold one fixed set of arrays, however many rows or blocks they made,
and give the same figures as the computations they replace."""
from __future__ import annotations

import gc
import tracemalloc

import h5py
import numpy as np
import pytest
import scipy.fft
import scipy.signal

from orchestrator import excitation as irr
from orchestrator.excitation import blocks, spectra
from orchestrator.results.record import RECORD_FIELDS, StepData
from orchestrator.results.writer import SCALARS, ResultWriter, RunningStats

N = 4  # wheelsets
CHUNK = 256


def _row(k: int, rng) -> StepData:
    """A recorded step with random values; every 7th car-body acceleration NaN (as a vehicle
    without a car body gives), so that the statistics' NaN filter is exercised."""
    a = {name: rng.standard_normal(N) for name in RECORD_FIELDS}
    a["force"] = 1.1e5 + 2e4 * a["force"]
    return StepData(t=(k + 1) * 1e-3, carbody_az=np.nan if k % 7 == 0 else float(rng.standard_normal()),
                    carbody_z=float(rng.standard_normal()), iterations=int(rng.integers(1, 4)), **a)


def _traced_while_writing(tmp_path, marks: list[int]) -> dict[int, int]:
    """Bytes traced (Python and numpy allocations) after writing ``m`` rows, m in ``marks``;
    each row made just before it is added, as a run makes it (what the writer keeps of it
    stays alive, the rest goes)."""
    rng = np.random.default_rng(0)
    writer = ResultWriter(tmp_path / "r.h5", N, {}, chunk=CHUNK, statistics_from_s=0.05)
    out = {}
    tracemalloc.start()
    try:
        for k in range(1, max(marks) + 1):
            writer.add(_row(k - 1, rng))
            if k in marks:
                gc.collect()  # h5py's selections are freed by the collector, not at once
                out[k] = tracemalloc.get_traced_memory()[0]
    finally:
        tracemalloc.stop()
        writer.close(True)
    return out


def test_the_writer_holds_as_much_after_ten_rows_as_after_sixty_chunks(tmp_path):
    """Rows go into a buffer made (and filled) when the writer is: what it holds after 10 rows
    and after a chunk less one row is the same, and so after 20 and after 60 chunks written
    (the first writes add h5py's first-use state, ≈ 15 kB, within 20 chunks). A list of rows (the writer
    before) held ≈ 1.9 kB more per row buffered, ≈ 480 kB at CHUNK − 1 rows: the bound of
    4 kB is > 100 times smaller than that, and than 2.4 kB per chunk written would add."""
    traced = _traced_while_writing(tmp_path, [10, CHUNK - 1, 20 * CHUNK + 10, 60 * CHUNK + 10])
    assert abs(traced[CHUNK - 1] - traced[10]) < 4 * 1024, traced
    assert abs(traced[60 * CHUNK + 10] - traced[20 * CHUNK + 10]) < 4 * 1024, traced


def test_the_writer_gives_the_file_and_the_statistics_of_the_list_of_rows_it_replaces(tmp_path):
    """The datasets are the rows as written, and the running statistics equal bit for bit
    those of the writer before (the rows of each chunk stacked from a list, then
    RunningStats.update), for 5.5 chunks and a statistics start inside the first one; and
    they equal the figures of the whole record at once (max/min exactly, the rms to round-off)."""
    rng = np.random.default_rng(1)
    rows = [_row(k, rng) for k in range(int(5.5 * CHUNK))]
    from_s = 0.1  # after row 99
    writer = ResultWriter(tmp_path / "r.h5", N, {}, chunk=CHUNK, statistics_from_s=from_s)
    for row in rows:
        writer.add(row)
    writer.close(True)
    before = RunningStats(from_s)
    for i in range(0, len(rows), CHUNK):
        part = rows[i:i + CHUNK]
        before.update({name: np.array([getattr(d, name) for d in part], dtype=float)
                       for name in {**RECORD_FIELDS, **SCALARS}})
    assert vars(writer.stats) == vars(before)
    with h5py.File(tmp_path / "r.h5") as f:
        for name in {**RECORD_FIELDS, **SCALARS}:
            assert np.array_equal(f[name][:], np.array([getattr(d, name) for d in rows], dtype=float),
                                  equal_nan=True), name
        kept = f["t"][:] >= from_s * (1 - 1e-12)
        force, az = f["force"][kept], f["carbody_az"][kept]
    az = az[np.isfinite(az)]
    assert (writer.stats.f_max, writer.stats.f_min) == (force.max(), force.min())
    assert writer.stats.az_count == az.size and writer.stats.az_max == np.abs(az).max()
    assert np.sqrt(writer.stats.az_sq / writer.stats.az_count) == pytest.approx(np.sqrt(np.mean(az**2)), rel=1e-13)


def test_a_checkpoint_of_the_writer_carries_its_buffered_rows(tmp_path):
    """state() mid-chunk, then a writer resumed from it: the file holds every row once, in
    order, as an uninterrupted writer's (the resume path copies the rows into its buffer)."""
    rng = np.random.default_rng(2)
    rows = [_row(k, rng) for k in range(3 * CHUNK + 17)]
    whole = ResultWriter(tmp_path / "whole.h5", N, {}, chunk=CHUNK)
    for row in rows:
        whole.add(row)
    whole.close(True)
    first = ResultWriter(tmp_path / "cut.h5", N, {}, chunk=CHUNK)
    cut = CHUNK + 40
    for row in rows[:cut]:
        first.add(row)
    state = first.state()
    first.add(rows[cut])  # a row after the checkpoint: the resumed file must drop it
    first.flush()
    first.file.close()
    resumed = ResultWriter(tmp_path / "cut.h5", N, {}, chunk=CHUNK, resume=state)
    for row in rows[cut:]:
        resumed.add(row)
    resumed.close(True)
    assert vars(resumed.stats) == vars(whole.stats)
    with h5py.File(tmp_path / "whole.h5") as a, h5py.File(tmp_path / "cut.h5") as b:
        for name in {**RECORD_FIELDS, **SCALARS}:
            assert np.array_equal(a[name][:], b[name][:], equal_nan=True), name


def test_blocks_far_along_allocate_nothing_large_and_equal_a_direct_filtering():
    """Making blocks of the default rail 100 km and 1,000 km along: the traced peak is < 10 %
    of one block's samples (numpy.fft's 64 kB work space; fftconvolve's temporaries were ≈ 8 times a block), the component
    keeps the same array objects (so the same memory) as after its first blocks, and each
    block's r equals scipy.signal.fftconvolve of the same noise with the filter (an
    independent FFT length and method) to 1e-13 of its largest value (both ≈ 1e-15 apart:
    FFT round-off)."""
    profile = irr.BlockProfile("china-ballastless", seed=3)
    c = profile.components[0]
    profile.at(np.array([0.0, -20.0]))
    held = [id(a) for pair in [*c._free, *c._cache.values()] for a in pair]
    block_bytes = (c.block + 1) * 8
    m = c.filter.size
    for far in (1e5, 1e6, -3e4):
        b = int(far / c.dx) // c.block
        tracemalloc.start()
        x, r = c.block_samples(b)
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        assert peak < 0.1 * block_bytes, (far, peak)  # numpy.fft work space (64 kB) only
        assert sorted(id(a) for pair in [*c._free, *c._cache.values()] for a in pair) == sorted(held)
        start = b * c.block
        noise = c._noise(start - (m - 1 - m // 2), np.empty(c.block + m))
        ref = scipy.signal.fftconvolve(noise, c.filter, mode="valid")
        assert np.max(np.abs(r - ref)) < 1e-13 * np.max(np.abs(ref)), far
        assert np.array_equal(x, (start + np.arange(c.block + 1)) * c.dx)
        # and the rail read through at() is that block, interpolated (xq − x_j is 0.3 dx to
        # the round-off of x ≈ 1e6 m, ≈ 1e-9 of dx)
        xq = x[1000] + 0.3 * c.dx
        assert profile.at(xq) == pytest.approx(r[1000] + 0.3 * (r[1001] - r[1000]), abs=1e-8 * np.abs(r).max())


def test_a_block_made_again_after_its_slot_was_reused_is_bit_identical():
    """The slots are refilled in place: a block evicted and made again (and the fast path of
    at() after its slot went to another block) gives the same samples bit for bit."""
    profile = irr.BlockProfile("china-ballastless", seed=5)
    c = profile.components[0]
    x0 = 100.0
    first = profile.at(np.array([x0, x0 - 2.5]))
    saved = c.block_samples(0)[1].copy()
    for b in range(1, 2 + irr.BlockProfile.CACHED_BLOCKS):  # push block 0 out
        c.block_samples(b)
    assert 0 not in c._cache
    assert np.array_equal(profile.at(np.array([x0, x0 - 2.5])), first)
    assert np.array_equal(c.block_samples(0)[1], saved)


# ---------------------------------------------------------------- the block rail's memory (issue 16)


def _old_filter(spec, band, dx) -> np.ndarray:
    """The shaping filter as issue 15 made it (a122ecc): tapered by scipy.signal.windows.tukey."""
    m = 1 << int(np.ceil(np.log2(blocks.BLOCK_FILTER_WAVELENGTHS * band[1] / dx)))
    dn = 1.0 / (m * dx)
    k = np.arange(m // 2 + 1)
    lo = np.clip((k - 0.5) * dn, 1.0 / band[1], 1.0 / band[0])
    hi = np.clip((k + 0.5) * dn, 1.0 / band[1], 1.0 / band[0])
    gain = np.sqrt(spectra._cell_integrals(spec.function, lo, hi) / dn / (2.0 * dx))
    return np.roll(scipy.fft.irfft(gain, n=m), m // 2) * scipy.signal.windows.tukey(m, 0.2)


def _old_block(c, h: np.ndarray, b: int) -> tuple[np.ndarray, np.ndarray]:
    """(x, r) of block b as issue 15 computed it: each seeding unit of 4M samples drawn whole,
    fresh arrays for every FFT, x from an index array."""
    m = h.size
    spectrum = np.fft.rfft(h, 2 * m)
    start, count = b * 2 * m, 2 * m + 1
    first_noise = start - (m - 1 - m // 2)
    r = np.empty(count)
    for j0 in range(0, count, m + 1):
        s = first_noise + j0
        units = range(s // (4 * m), (s + 2 * m - 1) // (4 * m) + 1)
        draws = np.concatenate([np.random.default_rng([c.seed, c.k, 2 * u if u >= 0 else -2 * u - 1])
                                .standard_normal(4 * m) for u in units])
        segment = draws[s - units[0] * 4 * m:][:2 * m]
        filtered = np.fft.irfft(np.fft.rfft(segment) * spectrum, n=2 * m)
        n_out = min(m + 1, count - j0)
        r[j0:j0 + n_out] = filtered[m - 1:m - 1 + n_out]
    return (np.arange(count) + start) * c.dx, r


def test_the_lean_blocks_are_the_rail_of_issue_15_bit_for_bit():
    """The rail's computation with fewer buffers (the noise drawn into the FFT segment, the
    filter's taper written out, x rewritten in place, two slots) against issue 15's: for the
    default rail and a two-spectrum one (whose short waves have 41 m blocks), the filter,
    blocks near and far (also behind x = 0) and the rail read under four wheels across block
    boundaries are the same floats."""
    for specs, bands, seed in ((["china-ballastless"], None, 1), (["china-ballastless", "sato-good"], [(2.0, 200.0), (0.1, 2.0)], 4)):
        profile = irr.BlockProfile(specs, seed=seed, bands=bands)
        rng = np.random.default_rng(seed)
        for c in profile.components:
            h = _old_filter(c.spec, c.band, c.dx)
            assert np.array_equal(c.filter, h)
            old = {}
            for b in (0, 1, -1, 2, 153, -7):
                old[b] = x_old, r_old = _old_block(c, h, b)
                x, r = c.block_samples(b)
                assert np.array_equal(x, x_old) and np.array_equal(r, r_old), (specs, b)
            # under the wheels of the car: across block boundaries and inside blocks
            length = c.block * c.dx
            for x in np.concatenate([length * 3 + rng.uniform(-25.0, 25.0, 40), rng.uniform(-3 * length, 4 * length, 20)]):
                wheels = x - np.array([0.0, 2.5, 17.5, 20.0])
                got = c.at(wheels, wheels.tolist(), wheels.min(), wheels.max())
                blocks = [int(np.floor(v / c.dx)) // c.block for v in wheels]
                want = [np.interp(v, *(old.get(b) or old.setdefault(b, _old_block(c, h, b)))) for v, b in zip(wheels, blocks)]
                assert np.array_equal(got, want), x


def test_the_shaping_filters_of_every_shipped_spectrum_are_issue_15s_bit_for_bit():
    """Every registered spectrum's default rail component: the filter (numpy's irfft and the
    written-out taper now, scipy's then) is the same floats, for M from 32,768 to 262,144."""
    for name in irr.PSDS:
        c = irr.BlockProfile(name, seed=0).components[0]
        assert np.array_equal(c.filter, _old_filter(c.spec, c.band, c.dx)), name


def test_the_taper_is_scipys_tukey_window_bit_for_bit():
    """irregularity._tukey (written out so that a run need not import scipy.signal) is
    scipy.signal.windows.tukey to the last bit, for the filter lengths of the shipped spectra
    and some odd and tiny ones."""
    for m in (2, 3, 5, 8, 101, 4096, 16384, 65536, 131072, 262144):
        for alpha in (0.2, 0.5):
            assert np.array_equal(blocks._tukey(m, alpha), scipy.signal.windows.tukey(m, alpha)), (m, alpha)


def test_a_block_rail_holds_its_segment_its_spectrum_and_two_blocks_and_a_checked_one_nothing():
    """The resident size of the default rail after its first lookup, traced (numpy's
    allocations): the filter (M floats), its spectrum and the FFT product (M + 1 complex
    each), one segment (2M floats) and two slots of (x, r) of 2M + 1 floats: 7.5 MB for
    M = 65,536, where issue 15's held 13.5 MB (a 4M noise draw, a separate filtered buffer,
    an index array and three slots besides). Within 2 % (small Python objects and numpy.fft's
    work space, 64 kB). A second profile of the same spectrum that is only made (as the
    scenario's check makes one) holds < 20 kB: the filter is cached, the buffers are made at
    its first block."""
    irr.BlockProfile("sato-good", seed=0).at(np.array([1.0]))  # what a first use imports (numpy.fft, …)
    blocks._shaping_filter.cache_clear()
    blocks._filter_spectrum.cache_clear()
    gc.collect()
    tracemalloc.start()
    try:
        base = tracemalloc.get_traced_memory()[0]
        profile = irr.BlockProfile("china-ballastless", seed=1)
        profile.at(np.array([30.0, 27.5, 12.5, 10.0]))
        held = tracemalloc.get_traced_memory()[0] - base
        checked = irr.BlockProfile("china-ballastless", seed=2)
        only_made = tracemalloc.get_traced_memory()[0] - base - held
    finally:
        tracemalloc.stop()
    m = profile.components[0].filter.size
    expected = 8 * m + 2 * 16 * (m + 1) + 8 * 2 * m + 2 * 2 * 8 * (2 * m + 1)
    assert m == 65536 and expected / 2**20 == pytest.approx(7.5, abs=0.01)
    assert expected <= held < 1.02 * expected, (held, expected)
    assert only_made < 20 * 1024, only_made
    assert checked.components[0].filter is profile.components[0].filter
