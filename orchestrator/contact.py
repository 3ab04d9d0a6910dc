"""Non-linear Hertz wheel–rail contact (paper eqs. 14–15; Zhai's constant for a conical tread).

Per wheel F = (δ/G)^{3/2} for δ > 0, else 0 (loss of contact), with G = 4.57e-8·R^−0.149
m/N^{2/3}. The track is "two rails as one" and the vehicle is the whole car, so a wheelset
carries two wheels with the same δ: F_wheelset = 2(δ/G)^{3/2}. δ = z_wheel − z_rail − r.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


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

    def force(self, delta: np.ndarray) -> np.ndarray:
        d = np.maximum(delta, 0.0)
        return self.wheels * (d / self.G) ** 1.5

    def stiffness(self, delta: np.ndarray) -> np.ndarray:
        """dF/dδ (0 where the wheel has lost contact)."""
        d = np.maximum(delta, 0.0)
        return self.wheels * 1.5 * np.sqrt(d) / self.G**1.5

    def compression(self, force: np.ndarray) -> np.ndarray:
        """δ carrying ``force`` per wheelset (inverse of :meth:`force`)."""
        return self.G * (np.asarray(force, dtype=float) / self.wheels) ** (2.0 / 3.0)


class ContactNotConverged(RuntimeError):
    """Newton on the contact forces did not converge."""


def solve_contact(hertz: Hertz, gap_at_guess, coupling, guess, tol=1e-9, max_iter=30) -> tuple[np.ndarray, int]:
    """Solve F = Hertz(δ(F)) with δ affine in F: δ(F) = gap_at_guess + coupling·(F − guess).

    ``coupling`` = ∂δ/∂F = C_wheel − C_rail (m/N; negative definite for a stable pair).
    Newton with the exact Jacobian I − diag(H'(δ))·coupling; loss of contact (δ ≤ 0) gives
    F = 0 in the same iteration. Returns (F, iterations); ``tol`` is relative to the static
    force scale max(|F|, 1 N).
    """
    F = np.array(guess, dtype=float)
    n = F.size
    eye = np.eye(n)
    scale = max(float(np.max(np.abs(F))), 1.0)
    for iteration in range(1, max_iter + 1):
        delta = gap_at_guess + coupling @ (F - guess)
        residual = F - hertz.force(delta)
        jacobian = eye - hertz.stiffness(delta)[:, None] * coupling
        step = np.linalg.solve(jacobian, residual)
        F = F - step
        if np.max(np.abs(step)) <= tol * scale:
            return F, iteration
    raise ContactNotConverged(f"contact Newton did not converge in {max_iter} iterations (last |ΔF| = {np.max(np.abs(step)):.3g} N)")
