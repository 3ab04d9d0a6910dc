"""Hermitian Euler–Bernoulli beam element matrices (paper eqs. 4–10).

Local DOFs of an element of length ``l``: (w₁, θ₁, w₂, θ₂), deflection down-positive,
rotation θ = dw/dx. Shape functions are the cubic Hermite polynomials.
"""
from __future__ import annotations

import functools

import numpy as np

_GAUSS_POINTS, _GAUSS_WEIGHTS = np.polynomial.legendre.leggauss(4)  # exact to degree 7


def hermite_shape(s, l: float) -> np.ndarray:
    """Cubic Hermite shape functions N(s) at local coordinates ``s`` ∈ [0, l], shape (..., 4)."""
    return hermite_at(np.asarray(s, dtype=float) / l, hermite_coefficients(l))


def hermite_at(xi: np.ndarray, coefficients: np.ndarray) -> np.ndarray:
    """N at ξ = s/l ∈ [0, 1] from :func:`hermite_coefficients` (the stepping's hot path)."""
    return (xi[..., None] ** _POWERS) @ coefficients


_POWERS = np.arange(4.0)


@functools.lru_cache(maxsize=16)
def hermite_coefficients(l: float) -> np.ndarray:
    """Rows: powers ξ⁰…ξ³; columns: N₁…N₄ (N = [1, ξ, ξ², ξ³] @ this)."""
    coefficients = np.array(
        [[1.0, 0.0, 0.0, 0.0], [0.0, l, 0.0, 0.0], [-3.0, -2 * l, 3.0, -l], [2.0, l, -2.0, l]]
    )
    coefficients.flags.writeable = False  # shared by the cache
    return coefficients


def hermite_slope(s, l: float) -> np.ndarray:
    """dN/ds at ``s`` ∈ [0, l], shape (..., 4)."""
    xi = np.asarray(s, dtype=float) / l
    xi2 = xi * xi
    return np.stack(
        [(-6 * xi + 6 * xi2) / l, 1 - 4 * xi + 3 * xi2, (6 * xi - 6 * xi2) / l, 3 * xi2 - 2 * xi],
        axis=-1,
    )


def beam_stiffness(EI: float, l: float) -> np.ndarray:
    """Bending stiffness EI∫N''ᵀN'' ds (paper eq. 5)."""
    return EI / l**3 * np.array(
        [
            [12.0, 6 * l, -12.0, 6 * l],
            [6 * l, 4 * l * l, -6 * l, 2 * l * l],
            [-12.0, -6 * l, 12.0, -6 * l],
            [6 * l, 2 * l * l, -6 * l, 4 * l * l],
        ]
    )


def beam_mass(m: float, l: float) -> np.ndarray:
    """Consistent mass m∫NᵀN ds (paper eq. 6)."""
    return m * l / 420.0 * np.array(
        [
            [156.0, 22 * l, 54.0, -13 * l],
            [22 * l, 4 * l * l, 13 * l, -3 * l * l],
            [54.0, 13 * l, 156.0, -22 * l],
            [-13 * l, -3 * l * l, -22 * l, 4 * l * l],
        ]
    )


def foundation(k: float, l: float, a: float = 0.0, b: float | None = None) -> np.ndarray:
    """Consistent foundation matrix k∫ₐᵇ NᵀN ds over the part [a, b] of the element.

    With [a, b] = [0, l] this equals ``beam_mass(k, l)``; a partial interval models a slab
    element of which the joint gap takes a part (paper §2.3, P-STE).
    """
    b = l if b is None else b
    s = 0.5 * (b - a) * _GAUSS_POINTS + 0.5 * (a + b)
    n = hermite_shape(s, l)
    return k * 0.5 * (b - a) * np.einsum("q,qi,qj->ij", _GAUSS_WEIGHTS, n, n)


def coupling(matrix: np.ndarray) -> np.ndarray:
    """8×8 matrix of a layer F between two beams a, b sharing an element: [[F, −F], [−F, F]]
    (paper eqs. 8–10: springs between beams couple them with N_a − N_b)."""
    return np.block([[matrix, -matrix], [-matrix, matrix]])
