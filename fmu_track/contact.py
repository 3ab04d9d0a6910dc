"""Non-linear Hertz wheel–rail contact (paper eqs. 14–15) with two choices of its constant.

Per wheel F = K_H·δ^{3/2} for δ > 0, else 0 (loss of contact); δ = z_wheel − z_rail − r.
``law = "zhai"`` (default): Zhai's constant for a conical tread, G = 4.57e-8·R^−0.149
m/N^{2/3}, K_H = G^{−3/2}. ``law = "paper-eq14"``: the paper's eq. 14, Hertz's point contact
of the wheel (rolling radius R_w) on the rail head (crown radius R_r), both of steel:
K_H = 2E/(3(1 − ν²))·(R_w R_r)^{1/4} (E = 2.1e11 N/m², ν = 0.3; the contact of two crossed
cylinders with the equivalent radius √(R_w R_r), Johnson, Contact Mechanics, §4.2). The track
is "two rails as one" and the vehicle is the whole car, so a wheelset carries two wheels with
the same δ: F_wheelset = 2·K_H·δ^{3/2}.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import lapack

try:  # the compiled Newton of fmu_track/_kernels.c (issue 16); absent where it was not built
    from . import _kernels
    from .kernels import choose as _choose_kernels
except ImportError:
    _kernels = None

LAWS = ("zhai", "paper-eq14")


@dataclass(frozen=True)
class Hertz:
    """Hertz law per wheelset; ``wheels`` wheels share the compression δ.

    ``law``: ``"zhai"`` (Zhai's G of the wheel radius) or ``"paper-eq14"`` (eq. 14 of the
    paper, from the wheel radius, the rail-head radius ``rail_head_radius`` (m), Young's
    modulus ``youngs_modulus`` (N/m²) and Poisson's ratio ``poisson_ratio``).
    """

    wheel_radius: float = 0.43  # m
    wheels: int = 2
    law: str = "zhai"
    rail_head_radius: float = 0.3  # m: crown radius of a CHN60 / 60E1 rail head (300 mm)
    youngs_modulus: float = 2.1e11  # N/m², steel (the paper's rail E)
    poisson_ratio: float = 0.3

    def __post_init__(self):
        for name in ("wheel_radius", "rail_head_radius", "youngs_modulus"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and np.isfinite(value) and value > 0):
                raise ValueError(f"{name} = {value!r} is not allowed: must be a finite number > 0")
        if not (isinstance(self.poisson_ratio, (int, float)) and 0 <= self.poisson_ratio < 0.5):
            raise ValueError(f"poisson_ratio = {self.poisson_ratio!r} is not allowed: must lie in [0, 0.5)")
        if self.law not in LAWS:
            raise ValueError(f"law = {self.law!r} is not allowed: choose one of {', '.join(LAWS)}")

    @functools.cached_property
    def per_wheel(self) -> float:
        """K_H of one wheel (N/m^{3/2}): F_wheel = K_H δ^{3/2}."""
        if self.law == "zhai":
            return (4.57e-8 * self.wheel_radius**-0.149) ** -1.5
        nu = self.poisson_ratio
        return 2.0 * self.youngs_modulus / (3.0 * (1.0 - nu * nu)) * math.sqrt(
            math.sqrt(self.wheel_radius * self.rail_head_radius))

    @property
    def G(self) -> float:
        """Contact constant G = K_H^{−2/3} (m/N^{2/3}); for ``zhai`` 4.57e-8 R^−0.149."""
        return self.per_wheel ** (-2.0 / 3.0)

    @functools.cached_property
    def coefficient(self) -> float:
        """F = coefficient · δ^{3/2} per wheelset: wheels · K_H (N/m^{3/2})."""
        return self.wheels * self.per_wheel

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
        return (np.asarray(force, dtype=float) / self.coefficient) ** (2.0 / 3.0)


class ContactNotConverged(RuntimeError):
    """Newton on the contact forces did not converge."""


@functools.lru_cache(maxsize=8)
def _identity(n: int) -> np.ndarray:
    eye = np.eye(n)
    eye.flags.writeable = False
    return eye


def contact_kernels() -> str:
    """The contact Newton's path by default: the track's choice (:func:`fmu_track.kernels.choose`,
    ``$VTIM_KERNELS``), numpy where the compiled kernels were not built. A master resolves it
    once per run, not every step."""
    return _choose_kernels() if _kernels is not None else "numpy"


def contact_work(n: int, width: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Work arrays of the compiled Newton for ``n`` wheelsets (``solve_contact(work=…)``,
    :func:`contact_step`), for couplings of ``width`` columns (None: n, dense; 2 b + 1:
    banded): a caller that solves every step makes them once (each its own: they are
    overwritten)."""
    w = n if width is None else min(int(width), n)
    return np.empty(n), np.empty(n * (2 * w + 5))


def _converged(iterations: int, step: np.ndarray, max_iter: int) -> int:
    """The compiled Newton's iterations, or its failure as :class:`ContactNotConverged`."""
    if iterations == -2:
        raise ContactNotConverged("contact Jacobian is singular")
    if iterations < 0:
        raise ContactNotConverged(f"contact Newton did not converge in {max_iter} iterations "
                                  f"(last update {np.abs(step).max():.3g} N)")
    return iterations


def contact_step(hertz: Hertz, wheel_z, offset, rail_z, r, wheel_C, rail_C, force, force_before, tol, max_iter,
                 work) -> tuple[np.ndarray, int]:
    """A step's contact in one compiled call (contact_core.h ``contact_step``): the gap
    δ = ((z_wheel + offset) − z_rail) − r at the last forces ``force``, the coupling
    C_wheel − C_rail, and :func:`solve_contact` from max(2 F − F_before, 0); the same numbers
    as those steps in numpy (each elementwise) with the compiled solve. Contiguous float arrays;
    the compliances n × n, or banded n × (2b + 1) with 2b + 1 < n (``contact_step_band``, the
    band LU of contact_core.h)."""
    F = np.empty(len(force))
    step, scratch = work
    iterations = _kernels.contact_step(hertz.coefficient, wheel_z, offset, rail_z, r, wheel_C, rail_C, force,
                                       force_before, tol, max_iter, F, step, scratch)
    return F, _converged(iterations, step, max_iter)


@functools.lru_cache(maxsize=32)
def _band_slots(n: int, b: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Band storage n × (2b + 1) of an n × n matrix: each slot's column k = i − b … i + b
    (clipped into 0 … n − 1), its flat index i·n + k, and whether k is inside the matrix."""
    i, d = np.arange(n)[:, None], np.arange(-b, b + 1)[None, :]
    inside = (i + d >= 0) & (i + d < n)
    cols = np.clip(i + d, 0, n - 1)
    for array in (cols, inside):
        array.flags.writeable = False
    flat = i * n + cols
    flat.flags.writeable = False
    return cols, flat, inside


def dense_from_band(coupling: np.ndarray, reach: int | None = None) -> np.ndarray:
    """An n × n coupling from banded storage n × (2b + 1) (row i holds columns i − b … i + b,
    contact_core.h ``contact_newton_band_c``), or ``coupling`` itself if it is n × n and
    ``reach`` (b) is not given (band storage is n × n, not dense, where 2b + 1 = n)."""
    n, w = coupling.shape
    if w == n and reach is None:
        return coupling
    _, flat, inside = _band_slots(n, (w - 1) // 2)
    dense = np.zeros(n * n)
    dense[flat[inside]] = coupling[inside]
    return dense.reshape(n, n)


def band_of(dense: np.ndarray, reach: int) -> np.ndarray:
    """The entries |i − k| ≤ ``reach`` of an n × n matrix in banded storage n × (2 reach + 1)
    (:func:`dense_from_band`'s inverse; the slots outside the matrix zero), or ``dense``
    itself where the band is not narrower."""
    n = dense.shape[0]
    if 2 * reach + 1 >= n:
        return dense
    _, flat, inside = _band_slots(n, reach)
    return np.where(inside, np.ascontiguousarray(dense).take(flat), 0.0)


def band_dot(coupling: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``coupling``·x for an n × n coupling or one in banded storage n × (2b + 1) whose slots
    outside the matrix are zero (:func:`band_of`), at O(n b) for the band."""
    n, w = coupling.shape
    if w == n:
        return coupling.dot(x)
    cols, _, _ = _band_slots(n, (w - 1) // 2)
    return np.einsum("ij,ij->i", coupling, np.asarray(x).take(cols))


def solve_contact(hertz: Hertz, gap_at_guess, coupling, guess, tol=1e-9, max_iter=30,
                  start=None, kernels: str | None = None, work=None) -> tuple[np.ndarray, int]:
    """Solve F = Hertz(δ(F)) with δ affine in F: δ(F) = gap_at_guess + coupling·(F − guess).

    ``coupling`` = ∂δ/∂F = C_wheel − C_rail (m/N; negative definite for a stable pair), n × n or
    banded n × (2b + 1) (:func:`band_of`; the compiled path then solves by band LU, O(n b²)).
    Newton with the exact Jacobian J = I − diag(H'(δ))·coupling, from ``start`` (default: the
    guess); loss of contact (δ ≤ 0) gives F = 0 in the same iteration. Returns (F, Newton
    iterations) once the error left in F is below ``tol`` times the force (2-norm; 1 N is the
    least force scale). That holds when the update s is that small; or, when every wheel is
    in contact and s is small, when the error that quadratic convergence predicts after s is
    ten times smaller: e ≈ J⁻¹·½H''(δ)(coupling·s)², with H'' = ¾c²/(c√δ) and ‖J⁻¹‖ ≲ 1
    (Newton's local convergence, e.g. Kelley 1995, §5.1). The second test saves the
    iteration that would only confirm convergence.

    ``kernels``: ``compiled`` (fmu_track/contact_core.h, the same iteration in one call), ``numpy``,
    or None for the track's choice (:func:`fmu_track.kernels.choose`); ``work``: the compiled
    Newton's work arrays (:func:`contact_work`), else made for the call.
    """
    guess = np.ascontiguousarray(guess, dtype=float)
    F = np.array(guess if start is None else start, dtype=float)
    if kernels is None:
        kernels = contact_kernels()
    if kernels == "compiled":  # the whole solve in C (Gaussian elimination as dgesv's), its sums in order
        step, scratch = contact_work(F.size) if work is None else work
        iterations = _kernels.contact_solve(hertz.coefficient, np.ascontiguousarray(gap_at_guess, dtype=float),
                                            np.ascontiguousarray(coupling, dtype=float), guess, F, tol, max_iter,
                                            step, scratch)
        return F, _converged(iterations, step, max_iter)
    coupling = dense_from_band(coupling)
    force_scale = max(float(F.dot(F)), 1.0)  # (ndarray.dot: half the call cost of @ on arrays this small)
    limit = tol * tol * force_scale
    scale = hertz.coefficient
    offset = gap_at_guess - coupling.dot(guess)  # δ(F) = offset + coupling·F
    eye = _identity(F.size)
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
