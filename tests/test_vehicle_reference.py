"""The car's M, C, K against matrices typed from the paper's Table 2 (references.py, written
from Newton's equations, not from car_matrices' incidence matrix), and its damped bounce and
pitch against reduced models solved in closed form."""
import numpy as np
import pytest

from fmu_vehicle import CarParams
from fmu_vehicle.model import car_matrices
from orchestrator.verification.references import TABLE2, car_matrices_by_hand

P = CarParams()


def test_car_matrices_equal_the_ones_typed_from_table_2():
    for model, hand, name in zip(car_matrices(P), car_matrices_by_hand(), "MCK"):
        np.testing.assert_allclose(model, hand, rtol=1e-14, atol=0, err_msg=name)


def _damped_roots(M, C, K):
    """Eigenvalues λ of (λ²M + λC + K) x = 0, from the first-order form, sorted by frequency."""
    n = len(M)
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-np.linalg.solve(M, K), -np.linalg.solve(M, C)]])
    lam = np.linalg.eigvals(A)
    return lam[np.argsort(np.abs(lam.imag) + 1e-9 * lam.real)]


def _two_dof_roots(m1, m2, k11, k12, k22, c11, c12, c22):
    """Roots of det(λ²diag(m1, m2) + λC + K) = 0 for a symmetric 2-DOF system: the quartic
    (m1λ² + c11λ + k11)(m2λ² + c22λ + k22) − (c12λ + k12)², written out."""
    quartic = np.polysub(np.polymul([m1, c11, k11], [m2, c22, k22]), np.polymul([c12, k12], [c12, k12]))
    return np.roots(quartic)


def _contains(roots, expected, rtol):
    for r in expected:
        assert np.min(np.abs(roots - r)) < rtol * abs(r), r


def test_clamped_car_damped_modes_are_the_reduced_bounce_and_pitch_models():
    """Wheelsets held (rigid rail): the symmetric modes (Z_t1 = Z_t2, bounce) and antisymmetric
    ones (Z_t1 = −Z_t2, pitch) decouple exactly into 2-DOF quartics, and bogie pitch into a
    damped oscillator λ = −ζω ± iω√(1 − ζ²), ω² = 2k_p l_t²/J_t, 2ζω = 2c_p l_t²/J_t; Table 2
    values from references.TABLE2."""
    t = TABLE2
    M, C, K = (m[:6, :6] for m in car_matrices(P))
    roots = _damped_roots(M, C, K)
    ks, cs, kp, cp, lc = t["k_s"], t["c_s"], t["k_p"], t["c_p"], t["l_c"]
    bounce = _two_dof_roots(t["M_c"], 2 * t["M_t"], 2 * ks, -2 * ks, 2 * ks + 4 * kp, 2 * cs, -2 * cs, 2 * cs + 4 * cp)
    pitch = _two_dof_roots(t["J_c"], 2 * t["M_t"], 2 * ks * lc**2, -2 * ks * lc, 2 * ks + 4 * kp,
                           2 * cs * lc**2, -2 * cs * lc, 2 * cs + 4 * cp)
    w = np.sqrt(2 * kp * t["l_t"] ** 2 / t["J_t"])
    zeta = 2 * cp * t["l_t"] ** 2 / t["J_t"] / (2 * w)
    bogie = -zeta * w + 1j * w * np.sqrt(1 - zeta**2) * np.array([1, -1])
    _contains(roots, np.concatenate([bounce, pitch, bogie]), rtol=1e-9)
    body_bounce = bounce[np.argmin(np.abs(bounce))]
    assert abs(body_bounce) / (2 * np.pi) == pytest.approx(1.0, abs=0.1)  # MODEL.md §3: about 1.0 Hz
    assert -body_bounce.real / abs(body_bounce) > 0.05  # the secondary damping is felt (ζ about 0.13)


def test_car_on_contact_springs_has_the_damped_modes_of_the_typed_matrices():
    """Free wheelsets on linear contact springs (k_H = 1.2e9 N/m): every damped mode of the
    model's matrices, including the wheelset hop on the primary dampers, equals that of the
    typed ones."""
    S = np.eye(10)[6:]
    M, C, K = car_matrices(P)
    Mh, Ch, Kh = car_matrices_by_hand()
    model = _damped_roots(M, C, K + 1.2e9 * S.T @ S)
    hand = _damped_roots(Mh, Ch, Kh + 1.2e9 * S.T @ S)
    _contains(model, hand, rtol=1e-9)
