"""A random rail generated in blocks as the wheels reach it (:class:`BlockProfile`): memory
independent of the run's distance, the same rail for a seed wherever a run starts."""
from __future__ import annotations

import functools
import math

import numpy as np

from ..errors import IrregularityError, OutOfRangeError
from .checks import _positive
from .profiles import IrregularityProfile, _component_bands, _default_dx, refinement
from .spectra import Psd, _cell_integrals

try:  # np.interp's compiled core, without its Python wrapper's checks (≈ 0.5 µs a call; real data only)
    from numpy._core.multiarray import interp as _interp
except ImportError:  # numpy < 2
    from numpy.core.multiarray import interp as _interp


BLOCK_FILTER_WAVELENGTHS = 16
"""Length of a component's shaping filter in longest wavelengths of its band: its spectrum is
the band's √G sampled every 1/(16 λ_max), so the lowest octave holds ≥ 16 lines."""


def _tukey(m: int, alpha: float) -> np.ndarray:
    """The symmetric Tukey (tapered cosine) window of m ≥ 2 points, 0 < alpha < 1: the
    expression of ``scipy.signal.windows.tukey(m, alpha)``, operation for operation, so the
    same values bit for bit (tests/test_constant_memory.py checks it). Written out because
    ``scipy.signal.windows`` cannot be imported without the whole of ``scipy.signal``, which
    costs a run ≈ 24 MB resident and 0.3–0.5 s, for this one window."""
    n = np.arange(0, m, dtype=np.float64)
    width = int(math.floor(alpha * (m - 1) / 2.0))
    w = np.ones(m)
    w[:width + 1] = 0.5 * (1 + np.cos(np.pi * (-1 + 2.0 * n[:width + 1] / alpha / (m - 1))))
    w[m - width - 1:] = 0.5 * (1 + np.cos(np.pi * (-2.0 / alpha + 1 + 2.0 * n[m - width - 1:] / alpha / (m - 1))))
    return w


@functools.lru_cache(maxsize=8)
def _shaping_filter(spec: Psd, band: tuple[float, float], dx: float) -> np.ndarray:
    """FIR h whose response to unit white noise at spacing dx has the one-sided PSD G on
    ``band`` and nothing outside: |H(n_k)|² = (∫_cell∩band G dn / Δn) / (2 dx) on the lines
    n_k = k/(M dx) (frequency sampling, the cell integrals of :func:`_band_lines`), zero phase,
    centred, and tapered (Tukey, 20 %) so that its truncation does not ripple the spectrum.

    Cached (read-only): the scenario's checks and the run make the same rail two or three
    times in one ``vtim run``, and this is the costly part of making it (≈ 12 ms and ≈ 10 MB
    of temporaries for M = 65,536)."""
    m = 1 << math.ceil(math.log2(BLOCK_FILTER_WAVELENGTHS * band[1] / dx))
    dn = 1.0 / (m * dx)
    k = np.arange(m // 2 + 1)
    lo = np.clip((k - 0.5) * dn, 1.0 / band[1], 1.0 / band[0])
    hi = np.clip((k + 0.5) * dn, 1.0 / band[1], 1.0 / band[0])
    gain = np.sqrt(_cell_integrals(spec.function, lo, hi) / dn / (2.0 * dx))
    h = np.roll(np.fft.irfft(gain, n=m), m // 2)  # (scipy.fft.irfft's floats, bit for bit: the same pocketfft)
    h *= _tukey(m, 0.2)
    h.setflags(write=False)
    return h


@functools.lru_cache(maxsize=8)
def _filter_spectrum(spec: Psd, band: tuple[float, float], dx: float) -> np.ndarray:
    """H, the spectrum of :func:`_shaping_filter` on the 2M-point FFT grid of the blocks'
    overlap-save (cached and read-only, like the filter: shared by every profile of it)."""
    h = _shaping_filter(spec, band, dx)
    spectrum = np.fft.rfft(h, 2 * h.size)
    spectrum.setflags(write=False)
    return spectrum


class _BlockComponent:
    """One spectrum of a :class:`BlockProfile`: unit white noise w_i at x_i = i·dx, drawn per
    block of ``noise_block`` samples from ``default_rng([seed, k, b])`` (b folded to ≥ 0),
    filtered by :func:`_shaping_filter` (M taps) in blocks of ``block`` = 2M samples, each by
    overlap-save with FFTs of 2M points (two segments of M + 1 outputs).

    Memory (M = 65,536: 6 MB, and 1.5 MB of filter and its spectrum, cached and shared): one
    FFT segment (2M floats), its spectrum (M + 1 complex) and the kept blocks' (x, r) of
    2M + 1 floats each. They are made, and made resident, at the first block (a profile that is only
    checked costs nothing), then refilled in place (numpy.fft and Generator ``out=``), so that
    making a block far along allocates nothing large: allocating afresh
    (scipy.signal.fftconvolve, ≈ 8 MB of temporaries) left the allocator holding ≈ 13 MB more
    from the first block made after the start on. The noise is drawn straight into the
    segment (the samples of a seeding unit before the ones needed are drawn into the spectrum's
    buffer, free at that moment, and dropped: a Generator's draws in pieces are its draws at
    once), and a block's x is rewritten from the x of the block its slot held before.
    ``slots`` blocks are kept, at least :attr:`BlockProfile.CACHED_BLOCKS`, more (up to
    :attr:`BlockProfile.MAX_CACHED_BLOCKS`) when one lookup needs more (wheels spread over
    more than a block): a fixed number, whatever the distance.
    """

    def __init__(self, spec: Psd, band, dx: float, seed: int, k: int, slots: int):
        self.spec, self.band, self.dx, self.seed, self.k, self.slots = spec, band, dx, seed, k, slots
        self.filter = _shaping_filter(spec, band, dx)
        m = self.filter.size
        self.noise_block = 4 * m  # the noise's seeding unit (defines the rail)
        self.block = 2 * m  # the unit generated and kept (small: a small transient)
        self._segment = self._product = None  # made at the first block, with the first slots
        self._free: list[tuple[np.ndarray, np.ndarray]] = []  # slots made and not holding a block
        self._cache: dict[int, tuple[np.ndarray, np.ndarray]] = {}  # block → its (x, r) slot, oldest first
        self._last = None  # (x_lo, x_hi, x, r) of the block used last: the fast path of at()

    def _noise(self, start: int, out: np.ndarray) -> np.ndarray:
        """White noise w_i, i = start … start + out.size − 1, written into ``out``."""
        size, count = self.noise_block, out.size
        first, last = start // size, (start + count - 1) // size
        scratch = self._product.view(float)  # free while the noise is drawn
        for b in range(first, last + 1):
            key = 2 * b if b >= 0 else -2 * b - 1  # ℤ → ℕ for the seed sequence
            rng = np.random.default_rng([self.seed, self.k, key])
            lo, hi = max(start, b * size), min(start + count, (b + 1) * size)
            skip = lo - b * size
            while skip:  # the unit's samples before lo: drawn and dropped
                n = min(skip, scratch.size)
                rng.standard_normal(out=scratch[:n])
                skip -= n
            rng.standard_normal(out=out[lo - start:hi - start])
        return out

    def _slot(self) -> tuple[np.ndarray, np.ndarray]:
        """A slot for a block: a free one (``slots`` of them are made at the first block), a
        new one if ``slots`` was raised, else the oldest block's."""
        if self._segment is None:
            m = self.filter.size
            self._segment = np.full(2 * m, np.nan)  # the noise one segment reads, then its filtered output
            self._product = np.full(m + 1, np.nan, dtype=complex)
            self._free = [self._new_slot() for _ in range(self.slots)]
        if self._free:
            return self._free.pop()
        if len(self._cache) < self.slots:  # slots added for a wider spread
            return self._new_slot()
        slot = self._cache.pop(next(iter(self._cache)))
        if self._last is not None and self._last[3] is slot[1]:
            self._last = None
        return slot

    def _new_slot(self) -> tuple[np.ndarray, np.ndarray]:
        x = np.arange(self.block + 1, dtype=float)
        x *= self.dx  # block 0's positions (each fill rewrites them for its block)
        return x, np.full(self.block + 1, np.nan)

    def block_samples(self, b: int) -> tuple[np.ndarray, np.ndarray]:
        """(x, r) of block b: samples i = b·B … (b+1)·B (B + 1 of them, the last shared with
        the next block, so that any x inside is interpolated within one block). r_j =
        Σ_m h_m w_{j+c−m}, c = M − 1 − M//2 (h centred)."""
        if b in self._cache:
            return self._cache[b]
        x, r = self._slot()
        m = self.filter.size
        spectrum = _filter_spectrum(self.spec, self.band, self.dx)
        start, count = b * self.block, self.block + 1
        first_noise = start - (m - 1 - m // 2)
        for j0 in range(0, count, m + 1):  # overlap-save: M + 1 outputs per 2M-point segment
            n_out = min(m + 1, count - j0)
            self._noise(first_noise + j0, self._segment)
            np.fft.rfft(self._segment, out=self._product)
            self._product *= spectrum
            np.fft.irfft(self._product, n=2 * m, out=self._segment)
            r[j0:j0 + n_out] = self._segment[m - 1:m - 1 + n_out]
        # x_j = (start + j)·dx, from the slot's x of its last block: x/dx rounded is that
        # block's whole sample numbers (exact: they are < 2⁵³ and x/dx is within 1e-15 of them)
        np.divide(x, self.dx, out=x)
        np.rint(x, out=x)
        x += start - x[0]
        x *= self.dx
        self._cache[b] = (x, r)
        return x, r

    def _block_of(self, x: float) -> int:
        return math.floor(x / self.dx) // self.block

    def at(self, xq: np.ndarray, values: list, lo: float, hi: float) -> np.ndarray:
        last = self._last
        if last is None or not (last[0] <= lo and hi <= last[1]):
            first, final = self._block_of(lo), self._block_of(hi)
            if first != final:  # the wheels straddle blocks: one interpolation per block
                return self._at_blocks(xq)
            bx, br = self.block_samples(first)
            last = self._last = (bx[0], bx[-1], bx, br)
        return _interp(xq, last[2], last[3])

    def _at_blocks(self, xq: np.ndarray) -> np.ndarray:
        """r at positions in several blocks: each block made once and the positions in it
        interpolated in it (the block of x is the one of ⌊x/dx⌋, as in :meth:`at`); as many
        slots kept as this needs (at most MAX_CACHED_BLOCKS), so that the next lookup of the
        same spread makes none again."""
        flat = xq.reshape(-1)
        picked = np.floor_divide(np.floor(flat / self.dx), self.block)
        needed = np.unique(picked)
        self.slots = max(self.slots, min(needed.size, BlockProfile.MAX_CACHED_BLOCKS))
        out = np.empty(flat.shape)
        for b in needed.tolist():
            inside = picked == b
            bx, br = self.block_samples(int(b))
            out[inside] = _interp(flat[inside], bx, br)
        return out.reshape(xq.shape)


def _compiled_interp_sum():
    """fmu_track/_kernels.c ``interp_sum`` (:meth:`BlockProfile.at`), or None where the kernels were
    not built or ``VTIM_KERNELS=numpy`` (numpy.interp is then called per component)."""
    try:
        from fmu_track import kernels
    except ImportError:
        return None
    return kernels._lib.interp_sum if kernels.available() and kernels.choose() == "compiled" else None


class BlockProfile:
    """A random rail of one or more spectra, defined on the whole line and generated in
    blocks as the wheels reach them (memory independent of the run's distance).

    Component k is unit white noise on its own grid x_i = i·dx_k, drawn per block from
    ``default_rng([seed, k, b])``, filtered by :func:`_shaping_filter` (its PSD is G on the
    band; MODEL.md §6): the rail at x depends on the seed and on the noise within half a filter
    of x only, so a seed defines the same rail wherever a run starts or ends. The components'
    bands must not overlap (as in :func:`generate_components`); each is sampled at 10 points
    per its shortest wavelength, at most 0.05 m, refined to :data:`POINTS_PER_WAVELENGTH`
    (``dx_m`` if given) and interpolated linearly there; :meth:`at` sums them. Each keeps its
    last :data:`CACHED_BLOCKS` blocks (more, up to :data:`MAX_CACHED_BLOCKS`, if the positions
    of one lookup span more blocks).
    """

    CACHED_BLOCKS = 2  # wheels within one block's length of each other are in at most two
    MAX_CACHED_BLOCKS = 4

    def __init__(self, specs, *, seed: int, bands=None, dx: float | None = None):
        if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise IrregularityError(f"`seed` must be an integer >= 0, got {seed!r}")
        specs, bands = _component_bands(specs, bands)
        self.components = []
        for k, (spec, band) in enumerate(zip(specs, bands)):
            own = _positive("dx", dx) if dx is not None else _dense_dx(band)
            if band[0] < 2.0 * own * (1 - 1e-12):
                raise IrregularityError(f"dx={own:g} m cannot represent the shortest wavelength {band[0]:g} m; "
                                        f"need dx <= {band[0] / 2:g} m")
            self.components.append(_BlockComponent(spec, band, own, int(seed), k, self.CACHED_BLOCKS))
        self.seed = int(seed)
        self._interp_sum = _compiled_interp_sum() if len(self.components) <= 8 else None  # (its limit: 8 blocks)
        self._blocks = None  # the components' last blocks (x_1, r_1, x_2, r_2, …): at()'s compiled lookup
        self.dx = min(c.dx for c in self.components)
        self.psd = "+".join(s.name for s in specs)
        self.band = (min(b[0] for b in bands), max(b[1] for b in bands))
        self.source = (f"BlockProfile({', '.join(f'{s.name!r} {b[0]:g}-{b[1]:g} m' for s, b in zip(specs, bands))}, "
                       f"seed={seed})")

    def at(self, x) -> np.ndarray | float:
        """r at track positions x (m), any x: the components' linear interpolations summed. A
        vector of positions inside the blocks used last is one compiled call where built
        (fmu_track/_kernels.c ``interp_sum``: numpy.interp's very numbers, summed alike)."""
        xq = np.asarray(x, dtype=float)
        if self._blocks is not None and xq.ndim == 1:
            out = np.empty(xq.size)
            if self._interp_sum(xq, out, self._blocks):
                return out
        out = self._at(xq)
        if self._interp_sum is not None:
            last = [component._last for component in self.components]
            self._blocks = None if None in last else tuple(a for block in last for a in block[2:])
        return out

    def _at(self, xq: np.ndarray) -> np.ndarray | float:
        """:meth:`at` by each component (which makes the blocks needed, and names bad positions)."""
        values = xq.ravel().tolist()
        lo, hi = min(values), max(values)
        if not math.isfinite(sum(values)):  # (min and max alone pass a NaN that is not first)
            raise OutOfRangeError("track position x contains NaN or inf")
        first, *others = self.components
        out = first.at(xq, values, lo, hi)
        for component in others:
            out = out + component.at(xq, values, lo, hi)
        return float(out) if out.ndim == 0 else out

    def sample(self, x0: float, x1: float) -> IrregularityProfile:
        """The rail on [x0, x1] as an :class:`IrregularityProfile` on the finest grid."""
        i = np.arange(math.floor(x0 / self.dx), math.ceil(x1 / self.dx) + 1)
        return IrregularityProfile(i * self.dx, self.at(i * self.dx), psd=self.psd, seed=self.seed,
                                   band=self.band, source=self.source)


def _dense_dx(band: tuple[float, float]) -> float:
    """:func:`_default_dx` refined by the smallest whole factor that gives
    :data:`POINTS_PER_WAVELENGTH` points per shortest wavelength (linear interpolation exact
    to ≈ 1e-3)."""
    own = _default_dx(band)
    return own / refinement(own, band[0])
