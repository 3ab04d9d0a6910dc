"""Hertz contact law and the contact Newton (MODEL.md §4), against closed forms and scipy."""
import numpy as np
import pytest
from scipy.optimize import fsolve

from fmu_track.contact import Hertz, solve_contact

P0 = (31994 / 4 + 3333 / 2 + 1650) * 9.81


def test_hertz_law_matches_zhai_constant_and_model_figures():
    hertz = Hertz(0.43)
    G = 4.57e-8 * 0.43**-0.149
    delta = np.array([-1e-5, 0.0, 5e-5, 1e-4])
    assert np.allclose(hertz.force(delta), 2 * (np.maximum(delta, 0) / G) ** 1.5, rtol=1e-14)
    # Static compression δ₀ = G (P₀/2)^{2/3} per wheel (0.075 mm; MODEL.md rounds it to 0.09)
    # and the linearised stiffness 1.5 (P₀/2)/δ₀ per wheel (1.1e9 N/m; MODEL.md: ≈ 1.2e9)
    delta0 = hertz.compression(P0)
    assert delta0 == pytest.approx(G * (P0 / 2) ** (2 / 3), rel=1e-12)
    assert hertz.force(delta0) == pytest.approx(P0, rel=1e-12)
    assert hertz.stiffness(delta0) / 2 == pytest.approx(1.5 * (P0 / 2) / delta0, rel=1e-12)
    h = 1e-10  # the stiffness is the derivative of the force
    assert hertz.stiffness(delta0) == pytest.approx((hertz.force(delta0 + h) - hertz.force(delta0 - h)) / (2 * h), rel=1e-6)


def coupled_case(n=4, seed=3):
    """A symmetric negative-definite ∂δ/∂F like a wheelset on a rail (m/N) and a gap."""
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(n, n)) * 2e-10
    coupling = -(A @ A.T + 1.5e-9 * np.eye(n))
    gap = Hertz().compression(np.full(n, P0)) * rng.uniform(0.8, 1.3, n)
    return coupling, gap


@pytest.mark.parametrize("start", [None, "far"])
def test_contact_newton_agrees_with_scipy_fsolve(start):
    hertz = Hertz()
    coupling, gap = coupled_case()
    guess = np.full(4, P0)
    begin = None if start is None else np.full(4, 3 * P0)
    F, iterations = solve_contact(hertz, gap, coupling, guess, tol=1e-12, start=begin)
    reference = fsolve(lambda f: f - hertz.force(gap + coupling @ (f - guess)), guess, xtol=1e-14)
    assert np.allclose(F, reference, rtol=1e-10)
    assert np.max(np.abs(F - hertz.force(gap + coupling @ (F - guess)))) < 1e-9 * P0
    assert iterations < 30


def test_contact_newton_converges_quadratically():
    """Each Newton update is about the square of the last (relative to the force)."""
    hertz = Hertz()
    coupling, gap = coupled_case()
    guess = np.full(4, P0)
    solution, _ = solve_contact(hertz, gap, coupling, guess, tol=1e-14)
    F = guess.copy()  # one Newton iteration at a time (an infinite tolerance stops after one)
    errors = []
    for _ in range(3):
        F, _ = solve_contact(hertz, gap + coupling @ (F - guess), coupling, F, max_iter=1, tol=np.inf)
        errors.append(np.abs(F - solution).max() / P0)
    assert errors[1] < 10 * errors[0] ** 2 and errors[2] < max(10 * errors[1] ** 2, 1e-14)


def _dynamic_coupling(diagonal):
    """∂δ/∂F over one step as the coupled run has it (wheel and rail inertia dominate): a
    diagonal ``diagonal`` (m/N) and weak coupling within each bogie."""
    coupling = np.diag(diagonal)
    coupling[0, 1] = coupling[1, 0] = coupling[2, 3] = coupling[3, 2] = 1e-4 * np.mean(diagonal)
    return coupling


@pytest.mark.parametrize("coupling", [_dynamic_coupling([-1.78e-11, -1.72e-11, -1.70e-11, -1.78e-11]),  # Δt 0.05 ms
                                      _dynamic_coupling([-1.35e-10, -1.34e-10, -1.33e-10, -1.36e-10]),  # Δt 0.2 ms
                                      coupled_case()[0]],  # static-like, strongly coupled
                         ids=["dt-0.05ms", "dt-0.2ms", "static"])
def test_contact_newton_stops_early_only_with_the_error_within_tolerance(coupling):
    """After an update s, Newton's quadratic convergence predicts the error left; stopping on
    that prediction saves the confirming iteration and must keep F within tol of the solution
    (from fsolve). Starts from 1e-6 to 1e-2 of the force away: both outcomes occur."""
    hertz, tol = Hertz(), 1e-9
    guess = np.full(4, P0)
    gap = hertz.compression(guess) * np.array([1.0, 1.01, 0.99, 1.02])
    residual = lambda f: f - hertz.force(gap + coupling @ (f - guess))  # noqa: E731
    # full_output: fsolve reports (instead of warning) that it stopped at the rounding level
    exact = fsolve(residual, guess, xtol=1e-15, full_output=True)[0]
    assert np.max(np.abs(residual(exact))) <= 1e-12 * P0  # the reference is exact to rounding
    iterations = set()
    for distance in np.geomspace(1e-6, 1e-2, 17):
        for sign in (1, -1):
            start = exact * (1 + sign * distance * np.array([1.0, -0.5, 0.8, -1.0]))
            F, it = solve_contact(hertz, gap, coupling, guess, tol=tol, start=start)
            assert np.linalg.norm(F - exact) <= tol * np.linalg.norm(exact), (distance, it)
            iterations.add(it)
    assert 1 in iterations and max(iterations) >= 2


def test_lost_contact_gives_zero_force_and_the_rest_still_solves():
    hertz = Hertz()
    coupling, gap = coupled_case()
    gap[1] = -2e-4  # wheelset 2 is lifted well clear of the rail
    guess = np.full(4, P0)
    F, _ = solve_contact(hertz, gap, coupling, guess, tol=1e-12)
    assert F[1] == 0.0
    delta = gap + coupling @ (F - guess)
    assert delta[1] < 0
    assert np.allclose(F, hertz.force(delta), rtol=1e-10, atol=1e-6)


def test_hertz_potential_is_the_work_of_the_force():
    """V(δ) = ∫₀^δ F: its derivative is the force (central differences) and it vanishes out of contact."""
    hertz = Hertz(0.43)
    delta = np.array([1e-5, 5e-5, 1e-4])
    h = 1e-9
    np.testing.assert_allclose((hertz.potential(delta + h) - hertz.potential(delta - h)) / (2 * h),
                               hertz.force(delta), rtol=1e-6)
    assert hertz.potential(np.array([-1e-5, 0.0])).tolist() == [0.0, 0.0]


def test_paper_eq14_law_matches_its_closed_form():
    """Eq. 14: K_H = 2E/(3(1 − ν²))·(R_w R_r)^{1/4} per wheel; two wheels per wheelset."""
    hertz = Hertz(0.43, law="paper-eq14", rail_head_radius=0.3)
    k_h = 2 * 2.1e11 / (3 * (1 - 0.3**2)) * (0.43 * 0.3) ** 0.25
    assert k_h == pytest.approx(9.22e10, rel=1e-3)
    delta = np.array([-1e-5, 0.0, 5e-5, 1e-4])
    np.testing.assert_allclose(hertz.force(delta), 2 * k_h * np.maximum(delta, 0) ** 1.5, rtol=1e-14)
    assert hertz.force(hertz.compression(P0)) == pytest.approx(P0, rel=1e-12)
    # against Zhai's G for the same wheel: 9 % stiffer, δ₀ 5.6 % smaller at the static load
    zhai = Hertz(0.43)
    assert hertz.coefficient / zhai.coefficient == pytest.approx(k_h / (4.57e-8 * 0.43**-0.149) ** -1.5, rel=1e-12)
    assert 1.05 < hertz.coefficient / zhai.coefficient < 1.12
    # scaling: K_H ∝ (R_w R_r)^{1/4} and ∝ E/(1 − ν²)
    assert Hertz(0.43, law="paper-eq14", rail_head_radius=0.3 * 16).per_wheel == pytest.approx(2 * hertz.per_wheel)
    assert Hertz(0.43, law="paper-eq14", poisson_ratio=0.0).per_wheel == pytest.approx(k_h * (1 - 0.09))


@pytest.mark.parametrize("kwargs, what", [
    ({"law": "kalker"}, r"law = 'kalker' is not allowed: choose one of zhai, paper-eq14"),
    ({"rail_head_radius": -0.3}, r"rail_head_radius = -0.3 is not allowed"),
    ({"poisson_ratio": 0.5}, r"poisson_ratio = 0.5 is not allowed"),
])
def test_bad_contact_parameters_are_named(kwargs, what):
    with pytest.raises(ValueError, match=what):
        Hertz(0.43, **kwargs)


def test_scenario_contact_section_selects_the_law():
    from orchestrator.errors import ScenarioError
    from orchestrator.scenario import from_dict

    s = from_dict({"contact": {"law": "paper-eq14", "rail_head_radius_m": 0.3}})
    assert s.hertz() == Hertz(0.43, law="paper-eq14", rail_head_radius=0.3)
    assert from_dict({}).hertz() == Hertz(0.43)
    with pytest.raises(ScenarioError, match=r"contact: law = 'eq14' is not allowed"):
        from_dict({"contact": {"law": "eq14"}})
