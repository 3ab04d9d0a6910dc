"""Which stepping kernels the track uses: the compiled C ones (``fmu_track/_kernels.c``, built
by ``pip install .``) or the plain numpy/scipy path beside them (docs/model.md, "Compiled
stepping kernels").

The choice is ``VTIM_KERNELS`` = ``auto`` (default: compiled where built, else numpy with a
logged note), ``compiled`` (an error where not built) or ``numpy``; a stepper can also be given
``kernels=`` directly. Both paths compute the same formulas and agree to round-off (the
compiled banded solve works on the factor scaled to a unit diagonal, with fused multiply-adds
where the processor has them (``VTIM_FMA=0``: not), and sums in another order); each is
deterministic, so co-simulation and monolithic runs on one path stay bit-identical.
"""
from __future__ import annotations

import ctypes
import logging
import os
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

try:
    from . import _kernels as _lib
except ImportError:  # built without a C compiler: the numpy path
    _lib = None

KERNELS_ENV = "VTIM_KERNELS"
CHOICES = ("auto", "compiled", "numpy")
log = logging.getLogger(__name__)


_ptr, _index, _double = ctypes.c_void_p, ctypes.c_ssize_t, ctypes.c_double  # index_t of _kernels.c: numpy intp


class _Stepper(ctypes.Structure):
    """``stepper_t`` of _kernels.c (a ctypes structure only for its layout and buffer)."""

    _fields_ = [("n", _index), ("kd", _index), ("band", _ptr), ("dense", _ptr), ("n_sparse", _index),
                ("sparse_at", _ptr), ("sparse_value", _ptr), ("cols", _ptr), ("rows", _ptr), ("rdiag", _ptr),
                ("work", _ptr)]


class _Track(ctypes.Structure):
    """``track_t`` of _kernels.c."""

    _fields_ = [("s", _Stepper), ("coef", _ptr), ("coef_equilibrium", _ptr), ("use_equilibrium", _index),
                ("m", _index), ("n_elements", _index), ("x0", _double), ("per_element", _double), ("r", _double),
                ("shape", _ptr), ("table", _ptr), ("gain_rows", _ptr), ("support", _ptr), ("G", _ptr), ("Y", _ptr), ("d_free", _ptr),
                ("load_response", _ptr), ("x", _ptr), ("element", _ptr), ("N", _ptr), ("free_", _ptr),
                ("compliance", _ptr), ("prev_x", _ptr), ("prev_F", _ptr), ("prev_element", _ptr),
                ("load_dofs", _ptr), ("load_values", _ptr), ("reach", _index), ("gain_offset", _ptr)]


def available() -> bool:
    """Whether the compiled kernels were built."""
    return _lib is not None


def choose(kernels: str | None = None) -> str:
    """``compiled`` or ``numpy`` for a request (None: ``$VTIM_KERNELS``, default ``auto``)."""
    requested = kernels if kernels is not None else os.environ.get(KERNELS_ENV, "auto")
    if requested not in CHOICES:
        source = "kernels" if kernels is not None else KERNELS_ENV
        raise ValueError(f"{source} = {requested!r} is not allowed: must be one of {', '.join(CHOICES)}")
    if requested == "compiled" and _lib is None:
        raise ValueError(f"{KERNELS_ENV} = 'compiled' is not possible: fmu_track._kernels was not built "
                         "(reinstall with a C compiler: pip install .)")
    if requested == "auto":
        if _lib is None:
            log.info("fmu_track: compiled kernels not built, stepping on the numpy path")
            return "numpy"
        return "compiled"
    return requested


def upper_diagonals(A: sp.spmatrix, kd: int) -> np.ndarray:
    """The kd + 1 upper diagonals of a symmetric banded A: ``band[k, i]`` = A[i, i + k]."""
    coo = sp.triu(A).tocoo()
    if coo.nnz and np.max(coo.col - coo.row) > kd:
        raise ValueError(f"matrix half-bandwidth {int(np.max(coo.col - coo.row))} exceeds kd = {kd}")
    band = np.zeros((kd + 1, A.shape[0]))
    np.add.at(band, (coo.col - coo.row, coo.row), coo.data)
    return band


def _address(array: np.ndarray) -> int:
    return array.ctypes.data


class CompiledSystem:
    """d = K_eff⁻¹ (B Y + r f_n) − s in one call (_kernels.c ``free_increment``), B Y given as
    Σ_m A_m (c_u u + c_v v + c_a a) over the symmetric banded A_m = K, M, C with a 3 × 3 table
    of coefficients per call, and the banded Cholesky factor U of K_eff (LAPACK upper storage)
    kept by columns and by rows for the two substitutions, each scaled to a unit diagonal
    (track_core.h ``solve_kd``).

    The product streams each A_m's upper diagonals that are more than a quarter full
    (:data:`DENSE_DIAGONAL`) and visits the few entries of the others one by one (the track's
    M has 5 such diagonals of 12, K and C 2)."""

    DENSE_DIAGONAL = 0.25

    def __init__(self, matrices: tuple[sp.spmatrix, sp.spmatrix, sp.spmatrix], factor: np.ndarray):
        kd = factor.shape[0] - 1
        self.n = n = factor.shape[1]
        band = np.stack([upper_diagonals(A, kd) for A in matrices])  # (3, kd + 1, n)
        filled = np.count_nonzero(band, axis=2)  # (3, kd + 1)
        streamed = (filled > self.DENSE_DIAGONAL * n) | (np.arange(kd + 1) == 0)
        dense = (streamed * (1 << np.arange(3))[:, None]).sum(axis=0).astype(np.intp)
        sparse = band * ~streamed[:, :, None]  # the entries visited one by one
        k, i = np.nonzero(sparse.any(axis=0))
        sparse_at = np.ascontiguousarray(np.stack([i, k]), dtype=np.intp)
        sparse_value = np.ascontiguousarray(sparse[:, k, i].T)
        band = band * streamed[:, :, None]
        diagonal = factor[-1]
        cols = np.zeros((n, kd))  # cols[j, i] = U[j − kd + i, j] / U[j − kd + i, j − kd + i]
        rows = np.zeros((n, kd))  # rows[j, k] = U[j, j + 1 + k] / U[j, j]
        for k in range(kd):  # (entries above or past the matrix stay zero, whatever dpbtrf left there)
            cols[1 + k:, kd - 1 - k] = factor[kd - 1 - k, 1 + k:] / diagonal[: n - 1 - k]
            rows[: n - 1 - k, k] = factor[kd - 1 - k, 1 + k:] / diagonal[: n - 1 - k]
        self._keep = (band, dense, sparse_at, sparse_value, cols, rows, np.ascontiguousarray(1.0 / diagonal ** 2),
                      np.zeros(3 * n))
        a = list(map(_address, self._keep))
        self.struct = _Stepper(n, kd, a[0], a[1], sparse_at.shape[1], *a[2:])

    def free_increment(self, coef: np.ndarray, Y: np.ndarray, dofs: np.ndarray | None = None,
                       values: np.ndarray | None = None, r: float = 0.0, subtract: np.ndarray | None = None) -> np.ndarray:
        out = np.empty(self.n)
        if dofs is not None:
            dofs = np.ascontiguousarray(dofs, dtype=np.intp)
            values = np.ascontiguousarray(values, dtype=float)
        _lib.free_increment(self.struct, coef, Y, out, dofs, values, r, subtract)
        return out


def advance(update: np.ndarray, Y: np.ndarray, d: np.ndarray) -> np.ndarray:
    """[u₀ + d, G₁·(v₀, a₀, d), G₂·(v₀, a₀, d)] with the scheme's 3 × 4 update matrix G (rows
    u, v, a over u₀, v₀, a₀, d; its u row is (1, 0, 0, 1)) in one pass."""
    out = np.empty_like(Y)
    _lib.advance(update, Y, d, out)
    return out


SUPPORT = 1e-20  # K_eff⁻¹ rows are used where above this part of their largest entry


def numerical_support(rows: np.ndarray, part: float) -> np.ndarray:
    """[first, last + 1) of each row's entries above ``part`` of its largest magnitude (n_rows × 2).

    K_eff⁻¹ = (K + c₀M + c₁C)⁻¹ of a mass-dominated K_eff decays fast away from the diagonal: at
    Δt = 0.1 ms a rail row of the default track is above 1e-20 of its peak over ~260 of its
    1604 entries. What is left out is below 1e-20 of the largest term of a sum, far below its
    round-off (1.1e-16)."""
    support = np.empty((rows.shape[0], 2), dtype=np.intp)
    for start in range(0, rows.shape[0], 64):  # (in blocks of rows: no temporary of the whole table)
        block = np.abs(rows[start:start + 64])
        big = block > part * np.max(block, axis=1, keepdims=True)
        support[start:start + 64, 0] = np.argmax(big, axis=1)
        support[start:start + 64, 1] = rows.shape[1] - np.argmax(big[:, ::-1], axis=1)
    return support


@dataclass(frozen=True)
class GainRows:
    """The rows of K_eff⁻¹ at the rail DOFs, each kept over its numerical support only
    (:func:`numerical_support`; zero beyond it): row r's entry at DOF i, lo ≤ i < hi with
    (lo, hi) = ``support[r]``, is ``packed[offset[r] + i − lo]``. The support is a few hundred
    DOFs whatever the window's length, so memory grows with the window, not with its square
    (issue 25: a 16-car train's window)."""

    packed: np.ndarray  # the rows' supported entries, row after row
    support: np.ndarray  # (n_rail, 2) intp
    offset: np.ndarray  # (n_rail,) intp
    n: int  # DOFs of a whole row

    @classmethod
    def solve(cls, solver, rail_dofs: np.ndarray, n: int, block: int = 64) -> "GainRows":
        """K_eff⁻¹ e_k for the rail DOFs k (K_eff symmetric: its rows), ``block`` at a time, so
        that no n × n_rail table is ever held."""
        values, support = [], np.empty((rail_dofs.size, 2), dtype=np.intp)
        for start in range(0, rail_dofs.size, block):
            dofs = rail_dofs[start:start + block]
            unit = np.zeros((n, dofs.size), order="F")
            unit[dofs, np.arange(dofs.size)] = 1.0
            rows = np.ascontiguousarray(solver.solve(unit, overwrite=True).T)
            support[start:start + dofs.size] = numerical_support(rows, SUPPORT)
            values += [row[lo:hi].copy() for row, (lo, hi) in zip(rows, support[start:start + dofs.size])]  # (not views: each block goes)
        lengths = support[:, 1] - support[:, 0]
        offset = np.concatenate([[0], np.cumsum(lengths)[:-1]]).astype(np.intp)
        return cls(np.ascontiguousarray(np.concatenate(values)), support, offset, n)

    def dense(self, rows) -> np.ndarray:
        """Rows ``rows`` as a dense table (len(rows) × n), zero beyond their support."""
        out = np.zeros((len(rows), self.n))
        for j, r in enumerate(np.asarray(rows).tolist()):
            lo, hi = self.support[r]
            out[j, lo:hi] = self.packed[self.offset[r]:self.offset[r] + hi - lo]
        return out


class CompiledTrack:
    """A whole track step in three calls (_kernels.c ``track_predict``, ``track_commit``,
    ``track_response``; the first two also as one, ``track_step``) on arrays held here: the
    state Y (updated in place), the pending step's contacts (``x``, ``element``, ``N``), free
    rail response (``free``, 3 × m) and ``compliance`` (m × m), and the committed load
    (``prev_x``, ``prev_F``). ``reach``: the compliance entries computed, |j − k| ≤ reach (None:
    all); the others stay zero (the banded interface, docs/model.md "Sparse compliance").

    ``table`` has a row per element: the rows of ``gain_rows`` (K_eff⁻¹ at the rail DOFs, a
    :class:`GainRows`) of its
    four rail DOFs, then its rail, slab and CSL DOFs; ``shape`` the Hermite coefficients
    (N = [1, ξ, ξ², ξ³] @ shape). ``x0`` (window origin) and ``use_equilibrium`` (Newmark: the
    committed state is in equilibrium and ``load_response`` holds K_eff⁻¹ f of its forces) are
    set by the model between calls.
    """

    def __init__(self, system: CompiledSystem, stepper, m: int, Y: np.ndarray, table: np.ndarray,
                 gain_rows: GainRows, shape: np.ndarray, per_element: float, x0: float, reach: int | None = None):
        n = system.n
        if Y.shape != (3 * n,) or not Y.flags.c_contiguous or Y.dtype != np.float64:
            raise ValueError(f"state Y must be a contiguous float array of {3 * n}")
        self.Y = Y
        self.coef = np.ascontiguousarray(stepper.coef, dtype=float)
        equilibrium = getattr(stepper, "coef_equilibrium", None)
        self.coef_equilibrium = None if equilibrium is None else np.ascontiguousarray(equilibrium, dtype=float)
        self.table = np.ascontiguousarray(table, dtype=np.intp)
        self.gain_rows, self.support, self.gain_offset = gain_rows.packed, gain_rows.support, gain_rows.offset
        self.shape = np.ascontiguousarray(shape, dtype=float)
        self.G = np.ascontiguousarray(stepper.free_from_contacts, dtype=float)
        self.d_free, self.load_response = np.zeros(n), np.zeros(n)
        self.x, self.element, self.N = np.zeros(m), np.zeros(m, dtype=np.intp), np.zeros((m, 4))
        self.free, self.compliance = np.zeros((3, m)), np.zeros((m, m))
        self.prev_x, self.prev_F, self.prev_element = np.zeros(m), np.zeros(m), np.zeros(m, dtype=np.intp)
        self.load_dofs, self.load_values = np.zeros(4 * m, dtype=np.intp), np.zeros(4 * m)
        self._system = system  # keeps the stepper's arrays alive
        arrays = (self.shape, self.table, self.gain_rows, self.support, self.G, self.Y, self.d_free, self.load_response, self.x,
                  self.element, self.N, self.free, self.compliance, self.prev_x, self.prev_F, self.prev_element,
                  self.load_dofs, self.load_values)
        self.struct = _Track(system.struct, _address(self.coef),
                             None if self.coef_equilibrium is None else _address(self.coef_equilibrium), 0, m,
                             self.table.shape[0], x0, per_element, getattr(stepper, "previous_load_factor", 0.0),
                             *map(_address, arrays), m - 1 if reach is None else min(int(reach), m - 1),
                             _address(self.gain_offset))
        self._rail, self._all = np.zeros(3 * m), np.zeros(5 * m)

    def predict(self, x: np.ndarray) -> None:
        _lib.track_predict(self.struct, x)

    def commit(self, F: np.ndarray) -> None:
        _lib.track_commit(self.struct, F)

    def step(self, F: np.ndarray, x: np.ndarray, shift_limit: float, length: float, use_equilibrium: bool,
             compliance: np.ndarray) -> bool:
        """:meth:`commit` with F, then :meth:`predict` to x (from equilibrium if ``use_equilibrium``)
        and the compliance copied into ``compliance`` (m²), in one call, where F is finite and
        x finite, in the window [x0, x0 + length] and less than ``shift_limit`` past x0; else
        False and nothing done (the model's general path shifts the window or names the error)."""
        return _lib.track_step(self.struct, F, x, compliance, shift_limit, length, use_equilibrium)

    def response(self, F: np.ndarray, layers: bool, out: np.ndarray | None = None) -> np.ndarray:
        """Rail z, vz, az (and with ``layers`` slab and CSL z) at the contacts for end-of-step
        forces F, rows of m (a new array; or written into ``out``, flat, and ``out`` returned)."""
        if out is not None:
            _lib.track_response(self.struct, F, out, layers)
            return out
        out = self._all if layers else self._rail
        _lib.track_response(self.struct, F, out, layers)
        return out.reshape(-1, self.x.size).copy()
