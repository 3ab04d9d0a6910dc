"""Non-linear Hertz wheel–rail contact (paper eqs. 14–15; Zhai's constant for a conical tread).

Per wheel F = (δ/G)^{3/2} for δ > 0, else 0 (loss of contact), with G = 4.57e-8·R^−0.149
m/N^{2/3}. The track is "two rails as one" and the vehicle is the whole car, so a wheelset
carries two wheels with the same δ: F_wheelset = 2(δ/G)^{3/2}. δ = z_wheel − z_rail − r.
"""
from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
from scipy.linalg import lapack


@dataclass(frozen=True)
class Hertz:
    """Hertz law per wheelset; ``wheels`` wheels share the compression δ."""

    wheel_radius: float = 0.43  # m
    wheels: int = 2

    def __post_init__(self):
        if not (np.isfinite(self.wheel_radius) and self.wheel_radius > 0):
            raise ValueError(f"wheel_radius = {self.wheel_radius!r} is not allowed: must be a finite number > 0")

    @property
    def G(self) -> float:
        """Contact constant G = 4.57e-8 R^−0.149 (m/N^{2/3})."""
        return 4.57e-8 * self.wheel_radius**-0.149

    @functools.cached_property
    def _scale(self) -> float:
        """F = scale · δ^{3/2} per wheelset: wheels / G^{3/2}."""
        return self.wheels / self.G**1.5

    def force(self, delta: np.ndarray) -> np.ndarray:
        d = np.maximum(delta, 0.0)
        return self._scale * d * np.sqrt(d)

    def stiffness(self, delta: np.ndarray) -> np.ndarray:
        """dF/dδ (0 where the wheel has lost contact)."""
        return 1.5 * self._scale * np.sqrt(np.maximum(delta, 0.0))

    def force_and_stiffness(self, delta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(F, dF/dδ) sharing one square root (the Newton loop's hot path)."""
        d = np.maximum(delta, 0.0)
        root = self._scale * np.sqrt(d)
        return d * root, 1.5 * root

    def compression(self, force: np.ndarray) -> np.ndarray:
        """δ carrying ``force`` per wheelset (inverse of :meth:`force`)."""
        return self.G * (np.asarray(force, dtype=float) / self.wheels) ** (2.0 / 3.0)


class ContactNotConverged(RuntimeError):
    """Newton on the contact forces did not converge."""


def solve_contact(hertz: Hertz, gap_at_guess, coupling, guess, tol=1e-9, max_iter=30) -> tuple[np.ndarray, int]:
    """Solve F = Hertz(δ(F)) with δ affine in F: δ(F) = gap_at_guess + coupling·(F − guess).

    ``coupling`` = ∂δ/∂F = C_wheel − C_rail (m/N; negative definite for a stable pair).
    Newton with the exact Jacobian I − diag(H'(δ))·coupling; loss of contact (δ ≤ 0) gives
    F = 0 in the same iteration. Stops when the residual |F − Hertz(δ)| is below ``tol`` times the
    force scale max(|F|, 1 N); returns (F, residual evaluations).
    """
    F = np.array(guess, dtype=float)
    eye = np.eye(F.size)
    limit = tol * max(float(np.abs(F).max()), 1.0)
    for iteration in range(1, max_iter + 1):
        delta = gap_at_guess + coupling @ (F - guess)
        force, stiffness = hertz.force_and_stiffness(delta)
        residual = F - force
        if np.abs(residual).max() <= limit:
            return F, iteration
        _, _, step, info = lapack.dgesv(eye - stiffness[:, None] * coupling, residual)
        if info != 0:
            raise ContactNotConverged(f"contact Jacobian is singular (dgesv info = {info})")
        F = F - step
    raise ContactNotConverged(f"contact Newton did not converge in {max_iter} iterations "
                              f"(last residual {np.abs(residual).max():.3g} N)")
