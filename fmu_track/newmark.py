"""Newmark average-acceleration stepping of a banded linear system (paper eqs. 18–20), and
the generalised-α scheme beside it (:class:`GeneralizedAlphaStepper`, docs/model.md).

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

from . import kernels as _kernels


def same_step(dt: float, reference: float) -> bool:
    """Whether ``dt`` is the step size ``reference`` (to 1e-9 of it). Masters that compute a
    step as t_{k+1} − t_k pass sizes that differ from step to step in the last digits; each
    would otherwise rebuild the stepper (about 40 ms for the default track)."""
    return abs(dt - reference) <= 1e-9 * reference


def bandwidth(A: sp.spmatrix) -> int:
    coo = A.tocoo()
    return int(np.max(np.abs(coo.row - coo.col))) if coo.nnz else 0


def upper_band(A: sp.spmatrix, kd: int) -> np.ndarray:
    """LAPACK upper band storage: ab[kd + i − j, j] = A[i, j] for i ≤ j, i.e. diagonal k of
    :func:`kernels.upper_diagonals` shifted to end at the last column."""
    diagonals = _kernels.upper_diagonals(A, kd)
    ab = np.zeros_like(diagonals)
    for k in range(kd + 1):
        ab[kd - k, k:] = diagonals[k, : A.shape[0] - k]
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

    def solve(self, b: np.ndarray, overwrite: bool = False) -> np.ndarray:
        """x = A⁻¹ b; with ``overwrite`` in b's memory where b is a Fortran-ordered float array."""
        x, info = lapack.dpbtrs(self.factor, b, lower=0, overwrite_b=int(overwrite))
        if info != 0:
            raise np.linalg.LinAlgError(f"dpbtrs failed (info = {info})")
        return x


def history_matrix(n: int, matrices, coef) -> sp.csr_matrix:
    """B = [Σ c_u A, Σ c_v A, Σ c_a A] over the ``matrices`` A (K, M, C) and their rows
    (c_u, c_v, c_a) of ``coef``, so that B [u; v; a] = Σ A (c_u u + c_v v + c_a a); terms with a
    zero coefficient add nothing."""
    blocks = []
    for b in range(3):
        parts = [c[b] * A for A, c in zip(matrices, coef) if c[b] != 0]
        blocks.append(sum(parts[1:], parts[0]) if parts else sp.csr_matrix((n, n)))
    return sp.hstack(blocks).tocsr()


class NewmarkStepper:
    """Newmark average acceleration for M ü + C u̇ + K u = f with a fixed step ``dt``.

    Solved for the increment d = u₁ − u₀ (better round-off than for u₁ itself):
    K_eff d = f₁ − K u₀ + M(a₂v₀ + a₀') + C v₀, one sparse product B Y with the stacked state
    Y = [u₀, v₀, a₀] and B = [−K, a₂M + C, M], and one banded solve.

    A state that a step has produced is in equilibrium, M a₀' + C v₀ + K u₀ = f₀ (Newmark
    solves for exactly that), so then K_eff d = f₁ − f₀ + (a₂M + 2C) v₀ + 2M a₀' needs one
    third fewer products: :meth:`free_increment` with ``load_response`` = K_eff⁻¹ f₀.
    """

    def __init__(self, M: sp.spmatrix, C: sp.spmatrix, K: sp.spmatrix, dt: float, kernels: str | None = None):
        if not (np.isfinite(dt) and dt > 0):
            raise ValueError(f"step size dt = {dt!r} is not allowed: must be a finite number > 0")
        self.dt = dt
        self.a0, self.a1, self.a2 = 4.0 / dt**2, 2.0 / dt, 4.0 / dt
        self.n = M.shape[0]
        self.matrices = (K, M, C)
        # history coefficients (c_u, c_v, c_a) of K, M, C: B = [−K, a₂M + C, M]
        self.coef = np.array([[-1.0, 0.0, 0.0], [0.0, self.a2, 1.0], [0.0, 1.0, 0.0]])
        # from equilibrium: B = [0, a₂M + 2C, 2M]
        self.coef_equilibrium = np.array([[0.0, 0.0, 0.0], [0.0, self.a2, 2.0], [0.0, 2.0, 0.0]])
        self._B = history_matrix(self.n, self.matrices, self.coef)
        self._B_equilibrium = history_matrix(self.n, self.matrices, self.coef_equilibrium)[:, self.n:]
        self.solver = BandedSolver(K + self.a0 * M + self.a1 * C)
        # (u₁, v₁, a₁) from (u₀, v₀, a₀, d), as in advance(): rows u, v, a
        self.free_from_contacts = np.array([[1.0, 0.0, 0.0, 1.0], [0.0, -1.0, 0.0, self.a1],
                                            [0.0, -self.a2, -1.0, self.a0]])
        self.response_rates = self.free_from_contacts[:, 3:]  # ∂(u₁, v₁, a₁)/∂d, a column
        self.kernels = _kernels.choose(kernels)
        self.compiled = _kernels.CompiledSystem(self.matrices, self.solver.factor) if self.kernels == "compiled" else None

    def free_increment(self, Y: np.ndarray, load_response: np.ndarray | None = None) -> np.ndarray:
        """d = u₁ − u₀ for zero load at the end of the step; a load f₁ adds K_eff⁻¹ f₁.

        ``load_response`` = K_eff⁻¹ f₀ if Y is in equilibrium under f₀ (class doc), else None.
        """
        if self.compiled is not None:
            if load_response is None:
                return self.compiled.free_increment(self.coef, Y)
            return self.compiled.free_increment(self.coef_equilibrium, Y, subtract=load_response)
        if load_response is None:
            return self.solver.solve(self._B @ Y)
        d = self.solver.solve(self._B_equilibrium @ Y[self.n:])
        d -= load_response
        return d

    def advance(self, Y: np.ndarray, d: np.ndarray) -> np.ndarray:
        """Y₁ = [u₀ + d, v₁, a₁]: Newmark's formulas give v₁ = (2/Δt) d − v₀ and
        a₁ = (4/Δt²) d − (4/Δt) v₀ − a₀."""
        if self.compiled is not None:
            return _kernels.advance(self.free_from_contacts, Y, d)
        n = self.n
        out = np.empty_like(Y)
        u1, v1, a1 = out[:n], out[n:2 * n], out[2 * n:]
        np.add(Y[:n], d, out=u1)
        np.multiply(d, self.a1, out=v1)
        v1 -= Y[n:2 * n]
        np.multiply(d, self.a0, out=a1)
        a1 -= Y[2 * n:]
        a1 -= self.a2 * Y[n:2 * n]
        return out


def generalized_alpha(rho_inf: float) -> dict:
    """Chung & Hulbert (1993) parameters for the spectral radius ``rho_inf`` at infinite
    frequency: α_m = (2ρ∞ − 1)/(ρ∞ + 1), α_f = ρ∞/(ρ∞ + 1), γ = ½ − α_m + α_f,
    β = ¼(1 − α_m + α_f)² (second order, high-frequency dissipation maximal for the low-
    frequency one it costs)."""
    alpha_m = (2 * rho_inf - 1) / (rho_inf + 1)
    alpha_f = rho_inf / (rho_inf + 1)
    gamma = 0.5 - alpha_m + alpha_f
    return {"alpha_m": alpha_m, "alpha_f": alpha_f, "gamma": gamma, "beta": 0.25 * (1 - alpha_m + alpha_f) ** 2}


class GeneralizedAlphaStepper:
    """Generalised-α (J. Chung & G. M. Hulbert, J. Appl. Mech. 60, 371–375, 1993) for
    M ü + C u̇ + K u = f: the balance is taken at intermediate points,

        M a_{n+1−α_m} + C v_{n+1−α_f} + K u_{n+1−α_f} = (1 − α_f) f_{n+1} + α_f f_n,

    x_{n+1−α} = (1 − α) x_{n+1} + α x_n, with Newmark's update for u, v, a (β, γ of
    :func:`generalized_alpha`). Modes with ωΔt ≫ 1 are damped to ρ∞ per step; the paper's
    average acceleration (:class:`NewmarkStepper`) keeps them at 1.

    Divided by (1 − α_f) and solved for d = u_{n+1} − u_n, one banded solve per step:

        K̂ d = f_{n+1} + r f_n + B [u_n, v_n, a_n],  K̂ = K + s c₀ M + c₁ C,
        r = α_f/(1 − α_f), s = (1 − α_m)/(1 − α_f), c₀ = 1/(βΔt²), c₁ = γ/(βΔt),

    so the state after a step stays affine in the end-of-step load f_{n+1} with the same
    gains K̂⁻¹ Sᵀ as Newmark's (direct feedthrough, MODEL.md §5).
    """

    def __init__(self, M: sp.spmatrix, C: sp.spmatrix, K: sp.spmatrix, dt: float, rho_inf: float,
                 kernels: str | None = None):
        if not (np.isfinite(dt) and dt > 0):
            raise ValueError(f"step size dt = {dt!r} is not allowed: must be a finite number > 0")
        if not (0.0 <= rho_inf <= 1.0):
            raise ValueError(f"rho_infinity = {rho_inf!r} is not allowed: must be in [0, 1]")
        self.dt, self.rho_inf = dt, rho_inf
        self.n = M.shape[0]
        p = generalized_alpha(rho_inf)
        am, af, beta, gamma = p["alpha_m"], p["alpha_f"], p["beta"], p["gamma"]
        c0, c1, c2, c3 = 1 / (beta * dt**2), gamma / (beta * dt), 1 / (beta * dt), 0.5 / beta - 1
        s = (1 - am) / (1 - af)
        self.previous_load_factor = af / (1 - af)  # r
        self.solver = BandedSolver(K + s * c0 * M + c1 * C)
        # B = [−K/(1 − α_f), s c₂ M − (1 − γ/β + r) C, ((1 − α_m) c₃ − α_m)/(1 − α_f) M − Δt (1 − γ/2β) C]:
        # coefficients (c_u, c_v, c_a) of K, M, C
        self.matrices = (K, M, C)
        self.coef = np.array([[-1 / (1 - af), 0.0, 0.0],
                              [0.0, s * c2, ((1 - am) * c3 - am) / (1 - af)],
                              [0.0, -(1 - gamma / beta + self.previous_load_factor), -dt * (1 - gamma / (2 * beta))]])
        self._B = history_matrix(self.n, self.matrices, self.coef)
        # (u₁, v₁, a₁) from (u₀, v₀, a₀, d): Newmark's update with β, γ; rows u, v, a
        self.free_from_contacts = np.array([[1.0, 0.0, 0.0, 1.0],
                                            [0.0, 1 - gamma / beta, dt * (1 - gamma / (2 * beta)), c1],
                                            [0.0, -c2, -c3, c0]])
        self.response_rates = self.free_from_contacts[:, 3:]  # ∂(u₁, v₁, a₁)/∂d, a column
        self.kernels = _kernels.choose(kernels)
        self.compiled = _kernels.CompiledSystem(self.matrices, self.solver.factor) if self.kernels == "compiled" else None

    def free_increment(self, Y: np.ndarray, previous_dofs: np.ndarray, previous_values: np.ndarray) -> np.ndarray:
        """d = u_{n+1} − u_n for zero load at the end of the step; a load f_{n+1} adds K̂⁻¹ f_{n+1}.
        The load at the start of the step, f_n, is given by the DOFs and values it acts on."""
        if self.compiled is not None:
            return self.compiled.free_increment(self.coef, Y, previous_dofs, previous_values, self.previous_load_factor)
        rhs = self._B @ Y
        np.add.at(rhs, previous_dofs, self.previous_load_factor * previous_values)
        return self.solver.solve(rhs)

    def advance(self, Y: np.ndarray, d: np.ndarray) -> np.ndarray:
        """Y₁ = [u₀ + d, v₁, a₁] by Newmark's update with this scheme's β, γ: one small matrix
        product, (3 × 4)·[u₀; v₀; a₀; d]."""
        if self.compiled is not None:
            return _kernels.advance(self.free_from_contacts, Y, d)
        stacked = np.empty((4, self.n))
        stacked[:3] = Y.reshape(3, self.n)
        stacked[3] = d
        return self.free_from_contacts.dot(stacked).ravel()
