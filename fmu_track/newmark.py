"""Newmark average-acceleration stepping of a banded linear system (paper eqs. 18–20).

Newmark (1959), β = 1/4, γ = 1/2, with the load taken at the END of the step:

    K_eff u₁ = f₁ + M(a₀u₀ + a₂v₀ + a₀') + C(a₁u₀ + v₀),  K_eff = K + a₀M + a₁C,
    a₀ = 4/Δt², a₁ = 2/Δt, a₂ = 4/Δt,
    a₁' = a₀(u₁ − u₀) − a₂v₀ − a₀',  v₁ = v₀ + Δt/2 (a₀' + a₁'),

(primes: accelerations). K_eff is symmetric positive definite and banded; it is factorised
once (LAPACK dpbtrf) and every step is one banded back-substitution (dpbtrs) plus one
sparse product with [M C].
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
    """Newmark average acceleration for M ü + C u̇ + K u = f with a fixed step ``dt``."""

    def __init__(self, M: sp.spmatrix, C: sp.spmatrix, K: sp.spmatrix, dt: float):
        if not (np.isfinite(dt) and dt > 0):
            raise ValueError(f"step size dt = {dt!r} is not allowed: must be a finite number > 0")
        self.dt = dt
        self.a0, self.a1, self.a2 = 4.0 / dt**2, 2.0 / dt, 4.0 / dt
        self._MC = sp.hstack([M, C]).tocsr()  # one sparse product gives M w₁ + C w₂
        self.solver = BandedSolver(K + self.a0 * M + self.a1 * C)

    def free_displacement(self, u: np.ndarray, v: np.ndarray, a: np.ndarray) -> np.ndarray:
        """u₁ for zero load at the end of the step; a load f₁ adds K_eff⁻¹ f₁."""
        rhs = self._MC @ np.concatenate([self.a0 * u + self.a2 * v + a, self.a1 * u + v])
        return self.solver.solve(rhs)

    def rates(self, u0, v0, a0, u1):
        """(v₁, a₁) from the new displacement u₁ (Newmark's update formulas)."""
        a1 = self.a0 * (u1 - u0) - self.a2 * v0 - a0
        v1 = v0 + 0.5 * self.dt * (a0 + a1)
        return v1, a1
