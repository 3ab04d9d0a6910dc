"""Newmark's average-acceleration method (β = 1/4, γ = 1/2) for M ü + C u̇ + K u = f(t).

N. M. Newmark, "A method of computation for structural dynamics", Journal of the Engineering
Mechanics Division (ASCE) 85(EM3), 67–94, 1959. With β = 1/4, γ = 1/2 the scheme is the
trapezoidal rule: unconditionally stable, second-order accurate, no numerical damping.

Over a step Δt from (u, v, a) to (u₁, v₁, a₁), with the load f₁ at the *end* of the step:

    K_eff u₁ = f₁ + M (4/Δt² u + 4/Δt v + a) + C (2/Δt u + v),  K_eff = K + 4/Δt² M + 2/Δt C
    a₁ = 4/Δt² (u₁ − u) − 4/Δt v − a,   v₁ = v + Δt/2 (a + a₁)

K_eff is factorised (Cholesky: it is symmetric positive definite whenever M is, even for a
free-floating structure with singular K) once per step size and cached. For small systems
stepped many times, :meth:`Newmark.propagator` turns that factor into the step as one affine
map of the state Y = [u; v; a]: Y₁ = A Y + B f₁ (the same step, a matrix product instead of a
triangular solve per step). Where fmu_vehicle/_kernels.c is built, the propagator is computed by
its C core (newmark_core.h), the code the native vehicle FMUs run, so both step with the same bits.
"""
from __future__ import annotations

import os

import numpy as np
from scipy.linalg import cho_factor, cho_solve

try:  # the compiled set-up (fmu_vehicle/_kernels.c over newmark_core.h); absent where not built
    from ._kernels import newmark_propagator as _compiled_propagator
except ImportError:
    _compiled_propagator = None


def same_step(dt: float, reference: float) -> bool:
    """Whether ``dt`` is the step size ``reference`` (to 1e-9 of it). Masters that compute a
    step as t_{k+1} − t_k pass sizes that differ from step to step in the last digits; each
    would otherwise be a new step size, with its own propagator."""
    return abs(dt - reference) <= 1e-9 * reference


class Newmark:
    """A stepper for fixed M, C, K; the step size may change, factorisations are cached."""

    _CACHE_SIZE = 4

    def __init__(self, M: np.ndarray, C: np.ndarray, K: np.ndarray):
        self.M, self.C, self.K = (np.array(m, dtype=float) for m in (M, C, K))
        n = self.M.shape[0]
        for name, m in (("M", self.M), ("C", self.C), ("K", self.K)):
            if m.shape != (n, n):
                raise ValueError(f"{name} has shape {m.shape}; ({n}, {n}) is required")
        self._factors: dict[float, tuple] = {}

    def factor(self, dt: float):
        """The Cholesky factor of K_eff for step size ``dt`` (cached)."""
        fac = self._factors.get(dt)
        if fac is None:
            if not (dt > 0.0 and np.isfinite(dt)):
                raise ValueError(f"step size dt = {dt!r} s is not allowed; it must be finite and > 0")
            if len(self._factors) >= self._CACHE_SIZE:
                self._factors.pop(next(iter(self._factors)))
            k_eff = self.K + (4.0 / dt**2) * self.M + (2.0 / dt) * self.C
            fac = self._factors[dt] = cho_factor(k_eff)
        return fac

    def solve(self, dt: float, rhs: np.ndarray) -> np.ndarray:
        """K_eff⁻¹ rhs (rhs a vector or a matrix of columns)."""
        return cho_solve(self.factor(dt), rhs)

    def step(self, u, v, a, f1, dt: float):
        """One step with end-of-step load ``f1``; returns the new (u, v, a)."""
        rhs = f1 + self.M @ ((4.0 / dt**2) * u + (4.0 / dt) * v + a) + self.C @ ((2.0 / dt) * u + v)
        u1 = self.solve(dt, rhs)
        a1, v1 = self.rates(u, v, a, u1, dt)
        return u1, v1, a1

    def propagator(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """(A, B) with [u₁; v₁; a₁] = A [u; v; a] + B f₁ for step size ``dt`` (not cached): by
        newmark_core.h where built (not with ``VTIM_KERNELS=numpy``), else by LAPACK."""
        n = self.M.shape[0]
        if _compiled_propagator is not None and os.environ.get("VTIM_KERNELS") != "numpy":
            if not (dt > 0.0 and np.isfinite(dt)):
                raise ValueError(f"step size dt = {dt!r} s is not allowed; it must be finite and > 0")
            A, B = np.empty((3 * n, 3 * n)), np.empty((3 * n, n))
            if not _compiled_propagator(*(np.ascontiguousarray(m) for m in (self.M, self.C, self.K)), dt, A, B):
                raise np.linalg.LinAlgError(f"K_eff for dt = {dt!r} s is not positive definite")
            return A, B
        I = np.eye(n)
        history = np.hstack([(4.0 / dt**2) * self.M + (2.0 / dt) * self.C, (4.0 / dt) * self.M + self.C, self.M])
        Bu = self.solve(dt, I)  # u₁ = K_eff⁻¹ (f₁ + history @ Y)
        Au = Bu @ history
        Z = np.zeros((n, n))
        # a₁ = 4/Δt² (u₁ − u) − 4/Δt v − a with Bu K_eff = I cancelling the identities exactly
        # (newmark_core.h: the form as it reads loses ~4e-11 of the entries at Δt = 0.1 ms)
        Aa = -(Bu @ np.hstack([(4.0 / dt**2) * self.K, (4.0 / dt) * self.K + (4.0 / dt**2) * self.C,
                               self.K + (2.0 / dt) * self.C]))
        Ba = (4.0 / dt**2) * Bu
        Av = np.hstack([Z, I, 0.5 * dt * I]) + 0.5 * dt * Aa
        Bv = 0.5 * dt * Ba
        return np.vstack([Au, Av, Aa]), np.vstack([Bu, Bv, Ba])

    @staticmethod
    def rates(u, v, a, u1, dt: float):
        """Acceleration and velocity at the end of a step that ends at displacement ``u1``."""
        a1 = (4.0 / dt**2) * (u1 - u) - (4.0 / dt) * v - a
        v1 = v + 0.5 * dt * (a + a1)
        return a1, v1
