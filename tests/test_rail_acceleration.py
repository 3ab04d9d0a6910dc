"""Rail acceleration under the wheels converges: the time integrator (generalised-α beside the
paper's Newmark) and the moving window against a long fixed track (docs/model.md, "Rail
acceleration"; `vtim validate` case `rail-acceleration` at full size)."""
import numpy as np
import pytest
import scipy.sparse as sp

from fmu_track.newmark import GeneralizedAlphaStepper, NewmarkStepper, generalized_alpha
from fmu_track.parameters import MeshParams, ParameterError, TrackParams
from orchestrator.run import run
from orchestrator.verification import experiments as vc


# -- the integrator on one degree of freedom ----------------------------------------------------------
def amplification(stepper) -> np.ndarray:
    """The 3 × 3 map [u, v, a]ₙ → [u, v, a]ₙ₊₁ of a 1-DOF stepper without load."""
    columns = []
    for state in np.eye(3):
        if isinstance(stepper, NewmarkStepper):
            d = stepper.free_increment(state)
        else:
            d = stepper.free_increment(state, np.zeros(0, dtype=int), np.zeros(0))
        columns.append(stepper.advance(state, d))
    return np.column_stack(columns)


def one_dof(omega, dt, rho_inf):
    M, C, K = (sp.csr_matrix([[value]]) for value in (1.0, 0.0, omega**2))
    return NewmarkStepper(M, C, K, dt) if rho_inf == 1.0 else GeneralizedAlphaStepper(M, C, K, dt, rho_inf)


@pytest.mark.parametrize("rho_inf", [1.0, 0.8, 0.5, 0.0])
def test_spectral_radius_at_high_frequency_is_rho_infinity(rho_inf):
    """Chung & Hulbert (1993): the amplification matrix's spectral radius tends to ρ∞ as
    ωΔt → ∞ (1 for the average acceleration: no numerical damping), and is 1 − O((ωΔt)³) at
    low ωΔt (little damping where the physics is)."""
    radius = lambda omega_dt: np.max(np.abs(np.linalg.eigvals(amplification(one_dof(omega_dt, 1.0, rho_inf)))))
    assert radius(1e6) == pytest.approx(rho_inf, abs=1e-3)  # (a triple root there: eigvals resolve it to ~1e-5)
    assert 1 - radius(0.05) < 1e-4


@pytest.mark.parametrize("rho_inf", [1.0, 0.8])
def test_free_vibration_converges_at_second_order(rho_inf):
    """u'' + ω²u = 0 from u = 1 over 1¼ periods, where cos ωt crosses zero (so the phase error
    shows at first order in it): the error falls as Δt²."""
    omega = 2 * np.pi
    errors = []
    for per_period in (48, 96, 192):
        stepper = one_dof(omega, 1.0 / per_period, rho_inf)
        Y = np.array([1.0, 0.0, -omega**2])
        for _ in range(per_period * 5 // 4):
            d = stepper.free_increment(Y) if rho_inf == 1.0 else stepper.free_increment(Y, np.zeros(0, dtype=int), np.zeros(0))
            Y = stepper.advance(Y, d)
        errors.append(abs(Y[0] - np.cos(2.5 * np.pi)))
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all(np.abs(orders - 2) < 0.1)


def test_generalized_alpha_parameters_follow_chung_and_hulbert():
    """Their eq. (25) and the second-order condition γ = ½ − α_m + α_f: ρ∞ = 1 gives
    α_m = α_f = ½ (the midpoint form of the average acceleration), ρ∞ = 0 α_m = −1, α_f = 0."""
    assert generalized_alpha(1.0) == pytest.approx({"alpha_m": 0.5, "alpha_f": 0.5, "gamma": 0.5, "beta": 0.25})
    assert generalized_alpha(0.0) == pytest.approx({"alpha_m": -1.0, "alpha_f": 0.0, "gamma": 1.5, "beta": 1.0})


@pytest.mark.parametrize("value", [1.5, -0.1, float("nan")])
def test_bad_rho_infinity_is_refused_by_name(value):
    with pytest.raises(ParameterError, match="rho_infinity"):
        MeshParams(rho_infinity=value).check_against(TrackParams())


# -- the default coupled case, reduced size -------------------------------------------------------------
@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """The `rail-acceleration` case's runs at reduced size: 40 m at 350 km/h, statistics
    after 15 m, fixed track 220 m with 100 m behind the rear wheelset."""
    return vc.rail_acceleration_runs(tmp_path_factory.mktemp("rail-acc"), distance=40.0, dt=1e-4, fixed_track_m=220.0,
                                     reference_rear_m=100.0, start_m=15.0)


@pytest.mark.parametrize("window, fixed", [("window", "fixed track"), ("window, Newmark", "fixed track, Newmark")])
def test_window_rail_acceleration_matches_the_long_fixed_track(runs, window, fixed):
    """With either integrator: σ within 10 % of the fixed track's, and the variance above
    0.8 × Nyquist beyond the fixed track's below 5 % of its variance."""
    window, ref = runs[window], runs[fixed]
    assert window["sigma"] == pytest.approx(ref["sigma"], rel=0.10)
    assert (window["high"] - ref["high"]) / ref["sigma"] ** 2 < 0.05


def test_window_as_before_shows_the_noise_the_case_is_about(runs):
    """The window as it was before issue 14 (Newmark, the same absorbing dashpots on every
    layer) fails both criteria by far: the check can fail."""
    noisy, ref = runs["window, Newmark, equal dashpots"], runs["fixed track, Newmark"]
    assert noisy["sigma"] > 2 * ref["sigma"]
    assert (noisy["high"] - ref["high"]) / ref["sigma"] ** 2 > 1.0


def test_rail_acceleration_converges_in_dt_and_buffer(runs):
    window = runs["window"]
    for name in ("window, Δt/2", "window, L × 2"):
        assert runs[name]["sigma"] == pytest.approx(window["sigma"], rel=0.05)


def test_default_integrator_keeps_forces_displacements_and_sigma_of_the_paper_scheme(runs):
    """Window and generalised-α together change forces and rail displacements by less than
    0.5 % of the peak of the fixed track with the paper's Newmark (the `ccm-coupled`
    tolerance), and σ below 0.8 × Nyquist by less than 10 %; above it they damp the mesh's
    node-crossing ringing (below 3 % of the variance there, against ~10 % with Newmark,
    whose σ there depends on Δt: docs/model.md)."""
    window, paper = runs["window"], runs["fixed track, Newmark"]
    for key in ("force", "rail_z"):
        assert np.max(np.abs(window[key] - paper[key])) < 0.005 * np.max(np.abs(paper[key]))
    below = lambda run: np.sqrt(run["sigma"] ** 2 - run["high"])
    assert below(window) == pytest.approx(below(paper), rel=0.10)
    assert window["high"] / window["sigma"] ** 2 < 0.03 < paper["high"] / paper["sigma"] ** 2


@pytest.mark.parametrize("rho_inf", [1.0, 0.8])
def test_cosimulation_takes_the_scheme_and_equals_monolithic(tmp_path, rho_inf):
    """`rho_infinity` passes through [track] parameters to the FMU, and co-simulation (direct
    feedthrough: the outputs stay affine in the end-of-step forces) equals the monolithic
    run with the same scheme to the contact Newton's tolerance, across window shifts."""
    forces = {}
    for coupling in ("feedthrough", "monolithic"):
        scenario = vc.coupled_scenario(distance_m=15.0, coupling=coupling, track_parameters={"rho_infinity": rho_inf})
        run(scenario, tmp_path / coupling, progress=False)
        forces[coupling] = vc.read_run(tmp_path / coupling)["force"]
    peak = np.max(np.abs(forces["monolithic"]))
    assert np.max(np.abs(forces["feedthrough"] - forces["monolithic"])) < 1e-8 * peak
