"""Vehicle core (fmu_vehicle): parameters, matrices, Newmark, the step protocol.

Every expected value is computed here independently: closed forms, a textbook Newmark step,
the frequency-domain solution, exact modal solutions.
"""
import numpy as np
import pytest
from scipy.linalg import eigh

from fmu_vehicle import Car, CarParams, Motion, MovingLoadParams, MovingLoads, Train, TrainParams, VehicleModel
from fmu_vehicle.model import car_matrices
from orchestrator.verification import experiments as vc

P = CarParams()
P0 = (31994.0 / 4 + 3333.0 / 2 + 1650.0) * 9.81  # Table 2, by hand


def models():
    return [Car(), Train(), MovingLoads()]


# -- parameters, static loads, geometry -----------------------------------------------------------
def test_static_loads_are_the_paper_formula():
    assert P0 == pytest.approx(111.0e3, rel=1e-3)
    np.testing.assert_allclose(Car().static_loads, np.full(4, P0), rtol=1e-14)
    np.testing.assert_allclose(Train(TrainParams(n_cars=2)).static_loads, np.full(8, P0), rtol=1e-14)
    np.testing.assert_allclose(MovingLoads().static_loads, np.full(4, P0), rtol=1e-14)


def test_every_model_follows_the_protocol():
    for m in models():
        assert isinstance(m, VehicleModel)
        assert m.t == 0.0 and m.n_wheelsets == len(m.static_loads)


def test_wheelset_positions():
    v, x0, t = 20.0, 100.0, 1.5
    car = Car(P, Motion(speed=v, x_start=x0))
    centre = x0 - (P.l_c + P.l_t) + v * t  # wheelset 1 is the front one, at +l_c + l_t
    relative = np.array([P.l_c + P.l_t, P.l_c - P.l_t, -P.l_c + P.l_t, -P.l_c - P.l_t])
    np.testing.assert_allclose(car.wheelset_x(t), centre + relative, rtol=0, atol=1e-12)
    train = Train(TrainParams(n_cars=3, car_length=26.0), Motion(speed=v, x_start=x0))
    x = train.wheelset_x(t)
    for c in range(3):
        np.testing.assert_allclose(x[4 * c: 4 * c + 4], centre - c * 26.0 + relative, atol=1e-12)
    loads = MovingLoads(MovingLoadParams(loads=(1.0, 2.0, 3.0), spacings=(2.0, 5.0)), Motion(v, x0))
    np.testing.assert_allclose(loads.wheelset_x(t), x0 + v * t - np.array([0.0, 2.0, 7.0]), atol=1e-12)


@pytest.mark.parametrize("make, name", [
    (lambda: CarParams(M_c=-1.0), "M_c = -1.0"),
    (lambda: CarParams(k_p=0.0), "k_p = 0.0"),
    (lambda: CarParams(J_t=float("nan")), "J_t = nan"),
    (lambda: CarParams(c_s=-5.0), "c_s = -5.0"),
    (lambda: CarParams(l_t=9.0), "l_t = 9.0"),
    (lambda: Motion(speed=-1.0), "speed = -1.0"),
    (lambda: Motion(x_start=float("inf")), "x_start = inf"),
    (lambda: TrainParams(n_cars=0), "n_cars = 0"),
    (lambda: TrainParams(n_cars=1.5), "n_cars = 1.5"),
    (lambda: TrainParams(car_length=19.0), "car_length = 19.0"),
    (lambda: MovingLoadParams(loads=(1e5, -1e5), spacings=(2.0,)), "load[2] = -100000.0"),
    (lambda: MovingLoadParams(loads=(1e5, 1e5), spacings=(0.0,)), "spacing[1] = 0.0"),
    (lambda: MovingLoadParams(c_soft=0.0), "c_soft = 0.0"),
])
def test_bad_parameters_name_parameter_value_and_range(make, name):
    with pytest.raises(ValueError) as err:
        make()
    assert name in str(err.value)
    assert any(word in str(err.value) for word in ("must", "required"))


def test_speed_zero_is_allowed_and_nan_force_is_rejected():
    car = Car(P, Motion(speed=0.0))
    np.testing.assert_array_equal(car.wheelset_x(10.0), car.wheelset_x(0.0))
    car.predict(1e-4)
    with pytest.raises(ValueError, match=r"wheelset\[2\]\.force = nan"):
        car.commit([P0, np.nan, P0, P0])
    car.commit(np.full(4, P0))  # the refused commit changed nothing


# -- matrices and natural frequencies ---------------------------------------------------------------
def test_matrices_are_symmetric_and_free_car_has_four_rigid_modes():
    M, C, K = car_matrices(P)
    np.testing.assert_array_equal(K, K.T)
    np.testing.assert_array_equal(C, C.T)
    lam = eigh(K, M, eigvals_only=True)
    # car bounce, car pitch and each bogie pitching with its wheelsets cost no spring energy
    assert np.sum(np.abs(lam) < 1e-6 * lam.max()) == 4


def _clamped(p):
    """M, K with the wheelsets held fixed (rigid rail, rigid contact): DOFs 0..5."""
    M, _, K = car_matrices(p)
    return M[:6, :6], K[:6, :6]


def _two_dof_roots(m, k):
    return np.sort(eigh(k, m, eigvals_only=True))


def test_clamped_frequencies_match_the_reduced_closed_forms():
    M, K = _clamped(P)
    lam = np.sort(eigh(K, M, eigvals_only=True))
    # bogie pitch: decoupled, omega^2 = 2 k_p l_t^2 / J_t (twice)
    pitch_t = 2 * P.k_p * P.l_t**2 / P.J_t
    # symmetric bounce: Z_t1 = Z_t2 = Z_t, mass diag(M_c, 2 M_t), springs 2k_s and 4k_p
    bounce = _two_dof_roots(np.diag([P.M_c, 2 * P.M_t]),
                            np.array([[2 * P.k_s, -2 * P.k_s], [-2 * P.k_s, 2 * P.k_s + 4 * P.k_p]]))
    # car pitch with antisymmetric bogie bounce: Z_t1 = -Z_t2 = Z_a
    pitch = _two_dof_roots(np.diag([P.J_c, 2 * P.M_t]),
                           np.array([[2 * P.k_s * P.l_c**2, -2 * P.k_s * P.l_c],
                                     [-2 * P.k_s * P.l_c, 2 * P.k_s + 4 * P.k_p]]))
    expected = np.sort(np.concatenate([[pitch_t, pitch_t], bounce, pitch]))
    np.testing.assert_allclose(lam, expected, rtol=1e-9)
    f_bounce = np.sqrt(bounce[0]) / (2 * np.pi)
    assert abs(f_bounce - 1.0) < 0.1  # MODEL.md §3: car-body bounce about 1.0 Hz


def test_stiff_primary_limit_gives_the_textbook_body_modes():
    p = CarParams(k_p=1e12)
    M, K = _clamped(p)
    lam = np.sort(eigh(K, M, eigvals_only=True))
    np.testing.assert_allclose(lam[:2], np.sort([2 * p.k_s / p.M_c, 2 * p.k_s * p.l_c**2 / p.J_c]), rtol=0.01)


# -- Newmark and the protocol ----------------------------------------------------------------------------
def _textbook_newmark(M, C, K, u, v, a, f1, dt):
    """Newmark 1959, beta = 1/4, gamma = 1/2, written out with numpy.linalg.solve."""
    beta, gamma = 0.25, 0.5
    k_eff = K + M / (beta * dt**2) + gamma / (beta * dt) * C
    rhs = (f1 + M @ (u / (beta * dt**2) + v / (beta * dt) + (1 / (2 * beta) - 1) * a)
           + C @ (gamma / (beta * dt) * u + (gamma / beta - 1) * v + dt * (gamma / (2 * beta) - 1) * a))
    u1 = np.linalg.solve(k_eff, rhs)
    a1 = (u1 - u) / (beta * dt**2) - v / (beta * dt) - (1 / (2 * beta) - 1) * a
    v1 = v + dt * ((1 - gamma) * a + gamma * a1)
    return u1, v1, a1


def _excited_car(steps=50, dt=1e-4):
    car = Car()
    rng = np.random.default_rng(1)
    for _ in range(steps):
        car.predict(dt)
        car.commit(P0 * (1 + 0.2 * rng.standard_normal(4)))
    return car


def test_feedthrough_equals_an_independent_newmark_step():
    dt = 1e-4
    car = _excited_car()
    M, C, K = car_matrices(P)
    s = car.get_state()
    F = P0 * np.array([1.1, 0.9, 1.3, 0.7])
    car.predict(dt)
    f1 = np.zeros(10)
    f1[6:] = P0 - F
    u1, v1, a1 = _textbook_newmark(M, C, K, s["u"], s["v"], s["a"], f1, dt)
    np.testing.assert_allclose(car.wheelset_z(F), u1[6:], rtol=1e-9, atol=1e-18)
    np.testing.assert_allclose(car.wheelset_vz(F), v1[6:], rtol=1e-9, atol=1e-15)
    out = car.outputs(F)
    for name, ref in (("carbody.z", u1[0]), ("carbody.pitch", u1[1]), ("bogie[2].z", u1[4]),
                      ("carbody.az", a1[0]), ("bogie[1].az", a1[2]), ("wheelset[3].az", a1[8])):
        assert out[name] == pytest.approx(ref, rel=1e-9, abs=1e-14), name
    # the compliance is the derivative of wheelset_z (an affine map: finite differences are exact)
    h = 1e3
    fd = np.column_stack([(car.wheelset_z(F + h * e) - car.wheelset_z(F)) / h for e in np.eye(4)])
    np.testing.assert_allclose(car.compliance, fd, rtol=1e-6, atol=1e-22)
    assert np.all(np.diag(car.compliance) < 0)  # pushing a wheel up lifts it
    for i in range(4):
        for k in range(4):
            assert out[f"wheelset[{i + 1}].compliance[{k + 1}]"] == car.compliance[i, k]
    car.commit(F)  # committing gives the same state as the textbook step
    np.testing.assert_allclose(car.u, u1, rtol=1e-9, atol=1e-18)
    np.testing.assert_allclose(car.a, a1, rtol=1e-9, atol=1e-12)


def test_queries_do_not_mutate_and_state_round_trips():
    car = _excited_car()
    car.predict(1e-4)
    s = car.get_state()
    F = P0 * np.array([1.0, 1.2, 0.8, 1.0])
    z = car.wheelset_z(F)
    car.outputs(2 * F)
    car.wheelset_vz(3 * F)
    np.testing.assert_array_equal(car.wheelset_z(F), z)
    car.commit(F)
    after = car.get_state()
    car.predict(1e-4)
    car.commit(F)
    car.set_state(s)
    car.commit(F)
    for key in ("u", "v", "a"):
        np.testing.assert_array_equal(car.get_state()[key], after[key])
    assert car.get_state()["t"] == after["t"]


def test_car_and_train_at_rest_under_their_static_loads():
    for model in (Car(), Train(TrainParams(n_cars=2))):
        F = model.static_loads.copy()
        for _ in range(2000):
            model.predict(1e-4)
            model.commit(F)
        s = model.get_state()
        # round-off only: a unit imbalance would move the state by ~1e-3 m within these 0.2 s
        for key in ("u", "v", "a"):
            assert np.abs(s[key]).max() < 1e-12, key
        assert s["t"] == pytest.approx(0.2, rel=1e-12)


def test_positive_pitch_lowers_the_front():
    car = Car()
    F = np.array([1.05, 1.05, 0.95, 0.95]) * P0  # front pushed up, rear less supported
    for _ in range(5000):
        car.predict(1e-3)
        car.commit(F)
    assert car.u[1] < 0 and car.u[6] < 0 and car.u[9] > 0


def test_one_car_train_is_the_car():
    car, train = Car(), Train(TrainParams(n_cars=1))
    rng = np.random.default_rng(7)
    for _ in range(200):
        F = P0 * (1 + 0.1 * rng.standard_normal(4))
        car.predict(2e-4)
        train.predict(2e-4)
        np.testing.assert_array_equal(car.wheelset_z(F), train.wheelset_z(F))
        oc, ot = car.outputs(F), train.outputs(F)
        for name in oc:
            if name.startswith(("wheelset", "carbody", "bogie")):
                assert oc[name] == ot[name], name
        car.commit(F)
        train.commit(F)
    for key in ("u", "v", "a"):
        np.testing.assert_array_equal(car.get_state()[key], train.get_state()[key])


def test_train_cars_are_independent():
    train = Train(TrainParams(n_cars=3))
    F = train.static_loads.copy()
    F[4:8] *= 1.1  # disturb car 2 only
    for _ in range(500):
        train.predict(1e-3)
        train.commit(F)
    u = train.u.reshape(3, 10)
    assert np.abs(u[1]).max() > 1e-4
    assert np.abs(u[0]).max() < 1e-15 and np.abs(u[2]).max() < 1e-15


def test_newmark_converges_at_second_order():
    p = CarParams(c_p=0.0, c_s=0.0)
    M, _, K = car_matrices(p)
    lam, phi = eigh(K, M)  # phi is M-orthonormal
    omega = np.sqrt(np.clip(lam, 0.0, None))
    u0 = 1e-3 * np.array([1.0, 1e-4, -0.5, 2e-4, 0.3, -1e-4, 0.2, -0.4, 0.6, 0.1])
    T = 0.5
    exact = phi @ (np.cos(omega * T) * (phi.T @ M @ u0))  # released from rest at u0
    errors, steps = [], np.array([200, 400, 800, 1600])
    for n in steps:
        car = Car(p)
        car.set_state({"t": 0.0, "u": u0, "v": np.zeros(10), "a": -np.linalg.solve(M, K @ u0), "pending_dt": None})
        for _ in range(n):
            car.predict(T / n)
            car.commit(car.static_loads)  # F = P0: no net force, free vibration
        errors.append(np.abs(car.u - exact).max())
    rate = np.polyfit(np.log(T / steps), np.log(errors), 1)[0]
    assert rate == pytest.approx(2.0, abs=0.1)


@pytest.mark.parametrize("frequency", [1.0, 3.0, 8.0])
def test_harmonic_irregularity_matches_the_frequency_domain(frequency):
    """Rigid rail, linear contact F = P0 + k_H (z_w - r(x_w)), r = A cos(2 pi x / lambda): the
    steady car-body acceleration amplitude from stepping against the frequency domain with M, C,
    K typed from Table 2 (references.car_matrices_by_hand, not car_matrices). Tolerance 1e-4:
    achieved 1e-6, 4e-6, 2.5e-5 at 1, 3, 8 Hz (Newmark's period error (omega dt)^2/12 = 5e-5 at 8 Hz)."""
    res = vc.vehicle_harmonic_response(frequency)
    assert res["computed"] == pytest.approx(res["expected"], rel=1e-4)
    assert res["expected"] > 1e-3  # a meaningful response at every frequency


# -- moving loads --------------------------------------------------------------------------------------
def test_moving_loads_follow_the_rail_and_carry_their_loads():
    params = MovingLoadParams()
    loads = MovingLoads(params, Motion(speed=97.0))
    k_h, A, wavelength, dt = 1.2e9, 1e-3, 20.0, 1e-4
    r = lambda t: A * np.cos(2 * np.pi * loads.wheelset_x(t) / wavelength)
    worst_dr = 0.0
    for k in range(2000):
        t1 = (k + 1) * dt
        loads.predict(dt)
        c = loads.compliance
        np.testing.assert_array_equal(c, -params.c_soft * np.eye(4))
        F = np.linalg.solve(np.eye(4) - k_h * c, loads.static_loads + k_h * (loads.wheelset_z(np.zeros(4)) - r(t1)))
        dr = np.abs(r(t1) - loads.z).max()  # how far the rail moved under the points in the step
        worst_dr = max(worst_dr, dr)
        z = loads.wheelset_z(F)
        loads.commit(F)
        # residual force <= (rail change in the step)/c_soft, and the point sits on the rail up to
        # that force over k_H; 1e-6 N and 1e-13 m are the round-off of the contact solve
        # (eps * k_H * c_soft * P / k_H ~ 3e-14 m)
        assert np.abs(F - loads.static_loads).max() <= dr / params.c_soft + 1e-6
        assert np.abs(z - r(t1)).max() <= dr / (params.c_soft * k_h) + 1e-13
    assert worst_dr / params.c_soft < 1e-3 * params.loads[0]  # loads held to 0.1 %


def test_step_sizes_differing_in_the_last_digits_are_one_step_size():
    """A master that computes each step as t_{k+1} − t_k passes sizes that jitter by ~1e-16
    relative: they share one propagator (no rebuild per step), and the run equals one with
    the exact size; a real change of step size still gets its own."""
    dt = 1e-4
    jittered, exact = _excited_car(), _excited_car()
    F = P0 * np.array([1.1, 0.9, 1.3, 0.7])
    for k in range(50):
        jittered.predict((k + 1) * dt - k * dt)
        jittered.commit(F)
        exact.predict(dt)
        exact.commit(F)
    assert len({(k + 1) * dt - k * dt for k in range(50)}) > 1  # the sizes did jitter
    assert len(jittered._ops) == 1
    np.testing.assert_array_equal(jittered.Y, exact.Y)
    jittered.predict(2 * dt)
    assert len(jittered._ops) == 2
