"""The slab-track core against closed forms, a second method, and its own invariants."""
import numpy as np
import pytest
import scipy.sparse.linalg as spla
from scipy.integrate import quad

from fmu_track import elements
from fmu_track.model import ContactOutsideWindow, SlabTrack
from fmu_track.parameters import MeshParams, ParameterError, TrackParams, WindowParams

P0 = (31994 / 4 + 3333 / 2 + 1650) * 9.81  # paper car's static wheelset load
SPEED = 350 / 3.6
CAR_OFFSETS = np.array([0.0, -2.5, -17.5, -20.0])  # wheelsets of the paper car behind wheelset 1


def run_moving_loads(track, x_start, loads, speed, dt, steps, record="z"):
    """Constant loads moving at ``speed`` from the static start; rail response ``record``
    under each load, (steps, loads), or a dict of them when ``record`` is a tuple of names."""
    names = (record,) if isinstance(record, str) else record
    track.static(loads)
    history = {name: np.empty((steps, len(loads))) for name in names}
    for n in range(steps):
        track.step(x_start + speed * dt * (n + 1), loads, dt)
        response = track.contact_response()
        for name in names:
            history[name][n] = response[name]
    return history[record] if isinstance(record, str) else history


def dense_rail(spacing):
    """Rail on pads over a rigid slab, pads every ``spacing`` with Table 1 stiffness per metre."""
    scale = spacing / 0.65
    return TrackParams(rigid_slab=True, fastener_spacing=spacing, fastener_offset=spacing / 2,
                       slab_pitch=10 * spacing, pad_stiffness=60e6 * scale, pad_damping=75e3 * scale)


# -- elements -------------------------------------------------------------------------------------
def test_hermite_shape_functions_interpolate_cubics_exactly():
    l = 0.4
    s = np.linspace(0, l, 7)
    w = lambda x: 1 + 2 * x - 3 * x**2 + 5 * x**3
    dw = lambda x: 2 - 6 * x + 15 * x**2
    nodal = np.array([w(0), dw(0), w(l), dw(l)])
    assert np.allclose(elements.hermite_shape(s, l) @ nodal, w(s), rtol=1e-13)
    assert np.allclose(elements.hermite_slope(s, l) @ nodal, dw(s), rtol=1e-12)


def test_full_foundation_equals_consistent_mass_and_partial_ones_add_up():
    l = 0.325
    assert np.allclose(elements.foundation(3.0, l), elements.beam_mass(3.0, l), rtol=1e-13)
    parts = elements.foundation(3.0, l, 0, 0.1) + elements.foundation(3.0, l, 0.1, l)
    assert np.allclose(parts, elements.beam_mass(3.0, l), rtol=1e-13)


def test_beam_stiffness_has_rigid_body_null_space():
    l = 0.65
    K = elements.beam_stiffness(2.0, l)
    translation, rotation = np.array([1.0, 0, 1, 0]), np.array([0.0, 1, l, 1])
    assert np.allclose(K @ translation, 0) and np.allclose(K @ rotation, 0, atol=1e-12)


# -- statics --------------------------------------------------------------------------------------
@pytest.mark.parametrize("offset_fraction", [0.0, 0.25, 0.5])
def test_rail_on_pads_over_rigid_slab_is_a_beam_on_elastic_foundation(offset_fraction):
    """Static deflection under a point load, default Table 1 pads, against Pβ/(2k)."""
    track = TrackParams(rigid_slab=True)
    k = 2 * track.pad_stiffness / track.fastener_spacing
    beta = (k / (4 * 2 * track.rail_E * track.rail_I)) ** 0.25
    x = 39.0 + track.fastener_offset + offset_fraction * track.fastener_spacing
    model = SlabTrack([x], track)
    model.static([1e5])
    deflection = model.contact_response()["z"][0]
    assert deflection == pytest.approx(1e5 * beta / (2 * k), rel=0.02)


def test_default_track_static_deflection_is_about_one_millimetre():
    """1.07–1.08 mm under the paper car's wheelsets (the suite prints nothing: issue 26)."""
    model = SlabTrack(100.0 + CAR_OFFSETS)
    model.static(np.full(4, P0))
    z = model.contact_response()["z"]
    assert np.all((0.5e-3 < z) & (z < 1.5e-3)), z  # paper Fig. 7(c)


def test_static_start_is_at_rest_under_standing_loads():
    model = SlabTrack(100.0 + CAR_OFFSETS)
    z = run_moving_loads(model, 100.0 + CAR_OFFSETS, np.full(4, P0), 0.0, 1e-4, 50)
    assert np.max(np.abs(z - z[0])) < 1e-12 * np.max(z)
    assert np.max(np.abs(model.v)) < 1e-12


# -- dynamics -------------------------------------------------------------------------------------
def test_moving_load_matches_fryba_steady_state_at_half_critical_speed():
    """Beam on a viscoelastic Winkler foundation (Fryba 1972): w(0) from the exact
    steady-state Fourier integral, v = 0.5 v_cr; pads every 0.1 m approximate the foundation."""
    track = dense_rail(0.1)
    k = 2 * track.pad_stiffness / track.fastener_spacing
    c = 2 * track.pad_damping / track.fastener_spacing
    EI, m = 2 * track.rail_E * track.rail_I, 2 * track.rail_mass
    v = 0.5 * (4 * k * EI / m**2) ** 0.25
    P = 1e5

    def integrand(q):
        re = EI * q**4 - m * v * v * q * q + k
        return re / (re**2 + (c * v * q) ** 2)

    exact = P / np.pi * quad(integrand, 0, np.inf, limit=400, epsabs=0, epsrel=1e-10)[0]
    model = SlabTrack([20.0], track, MeshParams(0.05), WindowParams(cycle_length=1.0, buffer_length=12.0))
    dt = 2e-5
    steps = int(25.0 / (v * dt))
    z = run_moving_loads(model, np.array([20.0]), np.array([P]), v, dt, steps)[:, 0]
    steady = z[-int(5.0 / (v * dt)):]  # last 5 m, long after the start transient
    assert steady.mean() == pytest.approx(exact, rel=3e-5)  # achieved 5.8e-6 (pads every 0.1 m, Δt)
    assert np.ptp(steady) < 1e-4 * exact  # achieved 1.7e-5: the pads' ripple and the start's tail


def test_step_sizes_differing_in_the_last_digits_share_one_stepper():
    """A master that computes each step as t_{k+1} − t_k passes sizes that jitter by ~1e-16
    relative: they reuse the stepper (rebuilding it costs ~40 ms), and the run equals one with
    the exact size; a real change of step size builds a new one."""
    x = 100.0 + CAR_OFFSETS
    jittered, exact = SlabTrack(x), SlabTrack(x)
    dt = 1e-4
    for model in (jittered, exact):
        model.static(np.full(4, P0))
    stepper = jittered.stepper(dt)
    sizes = [(k + 1) * dt - k * dt for k in range(40)]
    assert len(set(sizes)) > 1  # the sizes do jitter
    for k, size in enumerate(sizes):
        jittered.step(x + SPEED * dt * (k + 1), np.full(4, P0), size)
        exact.step(x + SPEED * dt * (k + 1), np.full(4, P0), dt)
    assert jittered.stepper(dt) is stepper
    np.testing.assert_array_equal(jittered.Y, exact.Y)
    assert jittered.stepper(2 * dt) is not stepper


def reference_step(fem, rho_inf, dt, u0, v0, a0, f0, f1):
    """u₁ of one step written out independently: Newmark's average acceleration (ρ∞ = 1) as
    K_eff u₁ = f₁ + M(4/Δt² u₀ + 4/Δt v₀ + a₀) + C(2/Δt u₀ + v₀); otherwise Chung & Hulbert's
    (1993) balance M a_{1−α_m} + C v_{1−α_f} + K u_{1−α_f} = (1−α_f) f₁ + α_f f₀ with
    their table of α_m, α_f, β, γ, u₁ the unknown of a sparse direct solve."""
    M, C, K = fem.M, fem.C, fem.K
    if rho_inf == 1.0:
        K_eff = (K + 4 / dt**2 * M + 2 / dt * C).tocsc()
        return spla.spsolve(K_eff, f1 + M @ (4 / dt**2 * u0 + 4 / dt * v0 + a0) + C @ (2 / dt * u0 + v0))
    am, af = (2 * rho_inf - 1) / (rho_inf + 1), rho_inf / (rho_inf + 1)
    gamma, beta = 0.5 - am + af, 0.25 * (1 - am + af) ** 2
    # a₁ = (u₁ − u₀ − Δt v₀ − Δt²(½ − β) a₀)/(βΔt²), v₁ = v₀ + Δt((1 − γ) a₀ + γ a₁): affine in u₁
    a_of = lambda u1: (u1 - u0 - dt * v0 - dt**2 * (0.5 - beta) * a0) / (beta * dt**2)
    v_of = lambda u1: v0 + dt * ((1 - gamma) * a0 + gamma * a_of(u1))
    lhs = ((1 - am) / (beta * dt**2) * M + (1 - af) * gamma / (beta * dt) * C + (1 - af) * K).tocsc()
    zero = np.zeros_like(u0)
    rhs = (1 - af) * f1 + af * f0 - M @ ((1 - am) * a_of(zero) + am * a0) \
        - C @ ((1 - af) * v_of(zero) + af * v0) - K @ (af * u0)
    return spla.spsolve(lhs, rhs)


@pytest.mark.parametrize("rho_inf", [1.0, 0.8, 0.3])
def test_step_matches_an_independent_sparse_solve_and_feedthrough_is_affine(rho_inf):
    """predict + contact_response(F) equals one step of the scheme written out independently
    (Newmark, or generalised-α) with F at the end of the step; the compliance equals a finite
    difference; the committed state is that step's."""
    x = 100.0 + CAR_OFFSETS
    model = SlabTrack(x, mesh=MeshParams(rho_infinity=rho_inf))
    model.static(np.full(4, P0))
    dt = 1e-4
    for n in range(5):
        model.step(x + SPEED * dt * (n + 1), np.full(4, P0) * (1 + 0.01 * n), dt)
    u0, v0, a0 = model.u.copy(), model.v.copy(), model.a.copy()
    fem = model.fem
    f0 = np.zeros(fem.n_dof)
    np.add.at(f0, model.geometry.dofs, (P0 * 1.04) * model.geometry.N)  # the last step's load, where it acted
    x_new = x + SPEED * dt * 6
    forces = P0 * np.array([1.05, 0.97, 1.02, 0.99])
    model.predict(x_new, dt)
    z = model.contact_response(forces)["z"]

    geo = model.locate(x_new)
    f = np.zeros(fem.n_dof)
    np.add.at(f, geo.dofs, forces[:, None] * geo.N)
    u1 = reference_step(fem, rho_inf, dt, u0, v0, a0, f0, f)
    z_ref = np.einsum("jq,jq->j", geo.N, u1[geo.dofs])
    assert np.allclose(z, z_ref, rtol=1e-10, atol=1e-16)

    dF = 1e4  # z is affine in F, so a large step only improves the difference's resolution
    fd = np.column_stack([(model.contact_response(forces + dF * e)["z"] - z) / dF for e in np.eye(4)])
    assert np.allclose(model.compliance, fd, rtol=1e-6, atol=1e-9 * np.max(fd))
    model.commit(forces)
    assert np.max(np.abs(model.u - u1)) < 1e-12 * np.max(np.abs(u1))  # round-off


def test_steps_from_equilibrium_equal_full_newmark_steps_across_shifts():
    """The stepping's shortcut (a committed state is in equilibrium, so K u₀ need not be
    formed; NewmarkStepper) against the full Newmark right-hand side at every step, over
    varying forces and several window shifts: equal to round-off."""
    x = 40.0 + CAR_OFFSETS
    dt = 2e-4
    newmark = MeshParams(rho_infinity=1.0)  # the shortcut is Newmark's (generalised-α always takes the full one)
    shortcut, full = SlabTrack(x, mesh=newmark), SlabTrack(x, mesh=newmark)
    for model in (shortcut, full):
        model.static(np.full(4, P0))
    for n in range(1, 1200):
        forces = P0 * (1 + 0.05 * np.sin(0.05 * n + np.arange(4)))
        full._load_response = None  # forces the full right-hand side
        for model in (shortcut, full):
            model.step(x + SPEED * dt * n, forces, dt)
    assert shortcut.shifts >= 3
    assert shortcut._load_response is not None  # the shortcut was in use at the end
    scale = np.max(np.abs(full.Y[: full.n_dof]))
    assert np.max(np.abs(shortcut.Y[: full.n_dof] - full.Y[: full.n_dof])) < 1e-9 * scale
    a = full.Y[2 * full.n_dof:]
    assert np.max(np.abs(shortcut.Y[2 * full.n_dof:] - a)) < 1e-7 * np.max(np.abs(a))


def test_cyclic_window_changes_nothing_against_a_long_fixed_track():
    """Four constant loads at 350 km/h over 300 m: CCM against one fixed track covering the
    run, within 0.5 % of the peak over every step; and doubling L changes the CCM answer by
    less than 0.1 % once the start-up stage (the paper's M, here 50 m) is over. The rail
    acceleration under the loads too: CCM and 2L within 0.5 % of the fixed track's peak
    after the start (achieved 0.07 % and 0.08 %; before issue 14 the window's ends put 23 %
    of noise into it)."""
    x = 40.0 + CAR_OFFSETS
    loads = np.full(4, P0)
    dt = 5e-4
    steps = int(300.0 / (SPEED * dt))
    after_start = int(50.0 / (SPEED * dt))
    fields = ("z", "az")
    cyclic = SlabTrack(x)
    ccm = run_moving_loads(cyclic, x, loads, SPEED, dt, steps, record=fields)
    assert cyclic.shifts > 40
    long_window = WindowParams(cyclic=False, fixed_track_length=400.0)
    fixed = run_moving_loads(SlabTrack(x, window=long_window), x, loads, SPEED, dt, steps, record=fields)
    peak = np.max(np.abs(fixed["z"]))
    assert np.max(np.abs(ccm["z"] - fixed["z"])) < 0.005 * peak
    default = WindowParams()
    doubled = WindowParams(buffer_length=2 * default.buffer_length)
    longer = run_moving_loads(SlabTrack(x, window=doubled), x, loads, SPEED, dt, steps, record=fields)
    assert np.max(np.abs(ccm["z"] - longer["z"])[after_start:]) < 0.001 * peak
    az_peak = np.max(np.abs(fixed["az"][after_start:]))
    for other in (fixed, longer):
        assert np.max(np.abs(ccm["az"] - other["az"])[after_start:]) < 0.005 * az_peak


def pitch_variation(track, per_spacing=13, start_pitches=12, pitches=3):
    """Peak-to-peak of the slab-pitch-periodic part of the rail displacement under a load at
    350 km/h: the history after a start-up stage folded on x mod pitch and averaged, less its
    fastener-periodic part; and how far single pitches stray from that average."""
    per_pitch = per_spacing * round(track.slab_pitch / track.fastener_spacing)
    dt = track.slab_pitch / per_pitch / SPEED
    model = SlabTrack([40.0], track)
    z = run_moving_loads(model, np.array([40.0]), np.array([P0]), SPEED, dt, (start_pitches + pitches) * per_pitch)
    folded = z[start_pitches * per_pitch:, 0].reshape(pitches, per_pitch)
    mean = folded.mean(axis=0)
    fastener_part = np.tile(mean.reshape(-1, per_spacing).mean(axis=0), per_pitch // per_spacing)
    return np.ptp(mean - fastener_part), np.max(np.abs(folded - mean))


def test_slab_joints_and_only_they_make_the_rail_deflection_vary_with_the_slab_pitch():
    """A load at 350 km/h: on the jointed track the deflection repeats every slab pitch with a
    part that the fastener period does not explain (the joints); on the continuous slab that
    part falls to what the window shifts leave (2.2 % of the jointed one with the default
    generalised-α and mass-scaled absorbing ends; the 12 start pitches let the start transient
    die: after 8 it still strays by 2.4 %). Single pitches repeat the average (a periodic steady
    state: 0.2 % of it)."""
    jointed, jointed_stray = pitch_variation(TrackParams())
    continuous, continuous_stray = pitch_variation(TrackParams(continuous_slab=True, joint_gap=0.0))
    assert jointed > 1e-5  # the joints show: 1.5e-5 m, 1.5 % of the ~1 mm deflection
    assert continuous < 0.03 * jointed
    assert max(jointed_stray, continuous_stray) < 0.05 * jointed


def test_state_does_not_grow_with_distance():
    x = 40.0 + CAR_OFFSETS
    model = SlabTrack(x)
    model.static(np.full(4, P0))

    def sizes():
        return {name: value.nbytes for name, value in vars(model).items() if isinstance(value, np.ndarray)}

    dt = 2e-3
    for n in range(int(10 / (SPEED * dt))):
        model.step(x + SPEED * dt * (n + 1), np.full(4, P0), dt)
    after_10m = sizes()
    for n in range(int(10 / (SPEED * dt)), int(1000 / (SPEED * dt))):
        model.step(x + SPEED * dt * (n + 1), np.full(4, P0), dt)
    assert model.shifts > 140
    assert sizes() == after_10m


# -- bad input ------------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "make, words",
    [
        (lambda: TrackParams(pad_stiffness=-6e7), ["pad_stiffness", "-60000000.0", "> 0"]),
        (lambda: TrackParams(slab_E=float("nan")), ["slab_E", "nan"]),
        (lambda: MeshParams(0.3).check_against(TrackParams()), ["element_length", "0.3", "fastener spacing"]),
        (lambda: WindowParams(cycle_length=5.0).check_against(TrackParams()), ["cycle_length", "5.0", "slab pitches"]),
    ],
)
def test_bad_parameters_name_parameter_value_and_rule(make, words):
    with pytest.raises(ParameterError) as info:
        make()
    for word in words:
        assert word in str(info.value)


def test_contact_outside_window_and_nan_force_are_refused():
    x = 40.0 + CAR_OFFSETS
    model = SlabTrack(x)
    model.static(np.full(4, P0))
    with pytest.raises(ContactOutsideWindow, match=r"contact\[1\]\.x = 1040.0 m is outside the track window"):
        model.predict(x + 1000.0, 1e-4)
    x0 = model.x0
    jump = model.window.buffer_length + 2 * model.window.cycle_length  # would need two shifts
    with pytest.raises(ContactOutsideWindow):
        model.predict(x + jump, 1e-4)
    assert model.x0 == x0 and model.shifts == 0  # a refused step changes nothing
    model.predict(x + 0.01, 1e-4)
    with pytest.raises(ValueError, match=r"contact force\[2\] = nan is not allowed"):
        model.commit(np.array([P0, np.nan, P0, P0]))
