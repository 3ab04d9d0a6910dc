"""Newmark average-acceleration stepping of a banded linear system (paper eqs. 18–20).

Newmark (1959), β = 1/4, γ = 1/2, with the load taken at the END of the step:

    K_eff u₁ = f₁ + M(a₀u₀ + a₂v₀ + a₀') + C(a₁u₀ + v₀),  K_eff = K + a₀M + a₁C,
    a₀ = 4/Δt², a₁ = 2/Δt, a₂ = 4/Δt,
    a₁' = a₀(u₁ − u₀) − a₂v₀ − a₀',  v₁ = v₀ + Δt/2 (a₀' + a₁'),

(primes: accelerations). K_eff is symmetric positive definite and banded; it is factorised
once (LAPACK dpbtrf) and every step is one banded back-substitution (dpbtrs) plus one
sparse product.
"""
from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.linalg import lapack


def bandwidth(A: sp.spmatrix) -> int:
    coo = A.tocoo()
    return int(np.max(np.abs(coo.row - coo.col))) if coo.nnz else 0


def upper_band(A: sp.spmatrix, kd: int) -> np.ndarray:
    """LAPACK upper band storage: ab[kd + i − j, j] = A[i, j] for i ≤ j."""
    coo = sp.triu(A).tocoo()
    ab = np.zeros((kd + 1, A.shape[0]))
    np.add.at(ab, (kd + coo.row - coo.col, coo.col), coo.data)
    return ab


def cholesky_banded(A: sp.spmatrix, kd: int) -> np.ndarray:
    factor, info = lapack.dpbtrf(upper_band(A, kd), lower=0)
    if info != 0:
        raise np.linalg.LinAlgError(f"matrix is not positive definite (dpbtrf info = {info})")
    return factor


class BandedSolver:
    """Solve A x = b for a symmetric positive definite banded A factorised once."""

    def __init__(self, A: sp.spmatrix):
        self.kd = bandwidth(A)
        self.factor = cholesky_banded(A, self.kd)

    def solve(self, b: np.ndarray) -> np.ndarray:
        x, info = lapack.dpbtrs(self.factor, b, lower=0)
        if info != 0:
            raise np.linalg.LinAlgError(f"dpbtrs failed (info = {info})")
        return x


class NewmarkStepper:
    """Newmark average acceleration for M ü + C u̇ + K u = f with a fixed step ``dt``.

    Solved for the increment d = u₁ − u₀ (better round-off than for u₁ itself):
    K_eff d = f₁ − K u₀ + M(a₂v₀ + a₀') + C v₀, one sparse product B Y with the stacked state
    Y = [u₀, v₀, a₀] and B = [−K, a₂M + C, M], and one banded solve.
    """

    def __init__(self, M: sp.spmatrix, C: sp.spmatrix, K: sp.spmatrix, dt: float):
        if not (np.isfinite(dt) and dt > 0):
            raise ValueError(f"step size dt = {dt!r} is not allowed: must be a finite number > 0")
        self.dt = dt
        self.a0, self.a1, self.a2 = 4.0 / dt**2, 2.0 / dt, 4.0 / dt
        self.n = M.shape[0]
        self._B = sp.hstack([-K, self.a2 * M + C, M]).tocsr()
        self.solver = BandedSolver(K + self.a0 * M + self.a1 * C)

    def free_increment(self, Y: np.ndarray) -> np.ndarray:
        """d = u₁ − u₀ for zero load at the end of the step; a load f₁ adds K_eff⁻¹ f₁."""
        return self.solver.solve(self._B @ Y)

    def advance(self, Y: np.ndarray, d: np.ndarray) -> np.ndarray:
        """Y₁ = [u₀ + d, v₁, a₁]: Newmark's formulas give v₁ = (2/Δt) d − v₀ and
        a₁ = (4/Δt²) d − (4/Δt) v₀ − a₀."""
        n = self.n
        u0, v0, a0 = Y[:n], Y[n:2 * n], Y[2 * n:]
        out = np.empty_like(Y)
        np.add(u0, d, out=out[:n])
        np.subtract(self.a1 * d, v0, out=out[n:2 * n])
        out[2 * n:] = self.a0 * d - self.a2 * v0 - a0
        return out
