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
    def coefficient(self) -> float:
        """F = coefficient · δ^{3/2} per wheelset: wheels / G^{3/2} (N/m^{3/2})."""
        return self.wheels / self.G**1.5

    def force(self, delta: np.ndarray) -> np.ndarray:
        d = np.maximum(delta, 0.0)
        return self.coefficient * d * np.sqrt(d)

    def stiffness(self, delta: np.ndarray) -> np.ndarray:
        """dF/dδ (0 where the wheel has lost contact)."""
        return 1.5 * self.coefficient * np.sqrt(np.maximum(delta, 0.0))

    def potential(self, delta: np.ndarray) -> np.ndarray:
        """Elastic energy stored in the contact, ∫₀^δ F dδ = (2/5)·coefficient·δ^{5/2} (J; 0
        out of contact)."""
        d = np.maximum(delta, 0.0)
        return 0.4 * self.coefficient * d * d * np.sqrt(d)

    def compression(self, force: np.ndarray) -> np.ndarray:
        """δ carrying ``force`` per wheelset (inverse of :meth:`force`)."""
        return self.G * (np.asarray(force, dtype=float) / self.wheels) ** (2.0 / 3.0)


class ContactNotConverged(RuntimeError):
    """Newton on the contact forces did not converge."""


@functools.lru_cache(maxsize=8)
def _identity(n: int) -> np.ndarray:
    eye = np.eye(n)
    eye.flags.writeable = False
    return eye


def solve_contact(hertz: Hertz, gap_at_guess, coupling, guess, tol=1e-9, max_iter=30,
                  start=None) -> tuple[np.ndarray, int]:
    """Solve F = Hertz(δ(F)) with δ affine in F: δ(F) = gap_at_guess + coupling·(F − guess).

    ``coupling`` = ∂δ/∂F = C_wheel − C_rail (m/N; negative definite for a stable pair).
    Newton with the exact Jacobian J = I − diag(H'(δ))·coupling, from ``start`` (default: the
    guess); loss of contact (δ ≤ 0) gives F = 0 in the same iteration. Returns (F, Newton
    iterations) once the error left in F is below ``tol`` times the force (2-norm; 1 N is the
    least force scale). That holds when the update s is that small; or, when every wheel is
    in contact and s is small, when the error that quadratic convergence predicts after s is
    ten times smaller: e ≈ J⁻¹·½H''(δ)(coupling·s)², with H'' = ¾c²/(c√δ) and ‖J⁻¹‖ ≲ 1
    (Newton's local convergence, e.g. Kelley 1995, §5.1). The second test saves the
    iteration that would only confirm convergence.
    """
    guess = np.asarray(guess, dtype=float)
    F = np.array(guess if start is None else start, dtype=float)
    eye = _identity(F.size)
    force_scale = max(float(F.dot(F)), 1.0)  # (ndarray.dot: half the call cost of @ on arrays this small)
    limit = tol * tol * force_scale
    scale = hertz.coefficient
    offset = gap_at_guess - coupling.dot(guess)  # δ(F) = offset + coupling·F
    jacobian_part = -1.5 * coupling  # J = I + diag(c√δ)·(−1.5 coupling)
    for iteration in range(1, max_iter + 1):
        delta = coupling.dot(F)
        delta += offset
        np.maximum(delta, 0.0, out=delta)
        root = np.sqrt(delta)
        root *= scale
        residual = F - delta * root  # F − Hertz(δ)
        jacobian = root[:, None] * jacobian_part
        jacobian += eye
        _, _, step, info = lapack.dgesv(jacobian, residual)
        if info != 0:
            raise ContactNotConverged(f"contact Jacobian is singular (dgesv info = {info})")
        F -= step
        size = float(step.dot(step))
        if size <= limit:
            return F, iteration
        if size <= 1e-6 * force_scale and min(root.tolist()) > 0.0:  # asymptotic, all wheels in contact
            change = coupling.dot(step)
            left = change * change
            left /= root
            left *= 0.375 * scale * scale
            if float(left.dot(left)) <= 1e-2 * limit:
                return F, iteration
    raise ContactNotConverged(f"contact Newton did not converge in {max_iter} iterations "
                              f"(last update {np.abs(step).max():.3g} N)")
