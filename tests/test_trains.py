"""Whole train sets (issue 25): per-car parameters, vertical couplers, the banded compliance
interface and its banded contact Newton.

* A train of different cars without couplers is its cars run one by one, to round-off.
* Two cars joined by a coupler: by the symmetry about the coupler, their modes are those of one
  car (the coupler unstretched) and of one car with twice the coupler as a spring to ground at
  its rear end; with the bogies held, the car bodies' coupled bounce–pitch frequencies in
  closed form (a 2 × 2 eigenproblem).
* The compliance entries an FMU leaves out (|i − k| > compliance_reach) are measured: at most
  3e-19 (track) and 2e-15 (a coupled train) of the diagonal.
* The band contact Newton equals the dense one; an 8-car train's forces with the banded
  interface equal those with the full matrices within 1e-9, and co-simulation equals monolithic.
"""
from __future__ import annotations

import numpy as np
import pytest
from scipy.linalg import eigh

from fmu_track.contact import Hertz, band_dot, band_of, contact_step, contact_work, dense_from_band, solve_contact
from fmu_track.model import SlabTrack
from fmu_vehicle.model import Car, Train, car_matrices, train_matrices
from fmu_vehicle.parameters import CarParams, TrainParams
from orchestrator.coupling.driver import open_pair
from orchestrator.run import run
from orchestrator.scenario import Scenario

DT = 1e-4
MOTOR = CarParams(M_c=36000.0, M_t=4200.0, M_w=2000.0, J_c=2.4e6, J_t=3.9e3, k_p=2.0e6, c_p=9.0e4, k_s=0.6e6,
                  c_s=1.2e5)  # a motor car: heavier bogies (traction motors) and body
TRAILER = CarParams(M_c=30000.0, k_s=0.9e6)


def _frequencies(M, K) -> np.ndarray:
    """The natural frequencies (Hz) of M, K in order (a vehicle off the rail has rigid-body
    modes: zero frequencies, found to round-off, ~1e-7 Hz)."""
    return np.sort(np.sqrt(np.abs(eigh(K, M, eigvals_only=True))) / (2 * np.pi))


def test_train_of_different_cars_without_coupler_is_its_cars_one_by_one():
    """Three different cars in one train, under the same end-of-step forces as each car alone:
    every output agrees to round-off (the matrices are block-diagonal, the loads per car)."""
    cars = (MOTOR, TRAILER, CarParams())
    train = Train(TrainParams(n_cars=3, cars=cars))
    singles = [Car(car) for car in cars]
    rng = np.random.default_rng(3)
    loads = train.static_loads
    np.testing.assert_array_equal(loads, np.concatenate([car.static_loads for car in singles]))
    for step in range(200):
        F = loads * (1.0 + 0.05 * rng.standard_normal(loads.size))
        for model in (train, *singles):
            model.predict(DT)
        for c, car in enumerate(singles):
            np.testing.assert_allclose(train.wheelset_z(F)[4 * c:4 * c + 4], car.wheelset_z(F[4 * c:4 * c + 4]),
                                       rtol=1e-12, atol=1e-18)
            np.testing.assert_allclose(train.compliance[4 * c:4 * c + 4, 4 * c:4 * c + 4], car.compliance, rtol=1e-12)
        train.commit(F)
        for c, car in enumerate(singles):
            car.commit(F[4 * c:4 * c + 4])
    for c, car in enumerate(singles):
        np.testing.assert_allclose(train.u[10 * c:10 * c + 10], car.u, rtol=1e-10, atol=1e-15)
    singles[0].predict(DT), singles[1].predict(DT)
    assert abs(singles[0].compliance[0, 0] / singles[1].compliance[0, 0] - 1) > 0.1  # the cars differ


def test_coupled_pair_of_cars_splits_into_one_car_and_one_car_on_twice_the_coupler():
    """Mirror-symmetric modes (Z₁ = Z₂, β₁ = −β₂) leave the coupler unstretched: one car's
    frequencies. Antisymmetric ones (Z₁ = −Z₂, β₁ = β₂): the coupler's midpoint stands still,
    so each car feels twice the coupler as a spring to ground at its rear end."""
    k = 2.0e6
    train = TrainParams(n_cars=2, coupler_k=k)
    M, _, K = train_matrices(train)
    Mc, _, Kc = car_matrices(train.car)
    rear = np.zeros(10)
    rear[:2] = (1.0, -0.5 * train.car_length)  # the rear end's height Z − (L/2) β
    expected = np.sort(np.concatenate([_frequencies(Mc, Kc), _frequencies(Mc, Kc + 2 * k * np.outer(rear, rear))]))
    np.testing.assert_allclose(_frequencies(M, K), expected, rtol=1e-9, atol=1e-5)
    uncoupled = _frequencies(*train_matrices(TrainParams(n_cars=2))[::2])
    assert np.max(np.abs(_frequencies(M, K) - uncoupled)) > 0.05  # the coupler matters


def test_coupled_car_bodies_with_bogies_held_bounce_at_the_closed_form_frequencies():
    """Car bodies on their secondary springs (bogies held) with a coupler k between them: the
    antisymmetric bounce–pitch pair solves det([2k_s + 2k − ω²M, −2k a; −2k a, 2k_s l_c² + 2k a² − ω²J]) = 0
    with a = L/2; the symmetric pair is one car body's, ω² = 2k_s/M and 2k_s l_c²/J."""
    k, car, L = 3.0e6, CarParams(), 25.0
    M, _, K = train_matrices(TrainParams(n_cars=2, coupler_k=k, car_length=L))
    body = [0, 1, 10, 11]  # Z_c, β_c of both cars: the bogies (and wheelsets) held
    found = np.sort(_frequencies(M[np.ix_(body, body)], K[np.ix_(body, body)]))
    a, ks, m, J, lc = L / 2, car.k_s, car.M_c, car.J_c, car.l_c
    p, q, r = 2 * ks + 2 * k, 2 * ks * lc ** 2 + 2 * k * a ** 2, -2 * k * a  # stiffness of the antisymmetric pair
    # ω⁴ mJ − ω²(pJ + qm) + (pq − r²) = 0
    roots = np.roots([m * J, -(p * J + q * m), p * q - r * r])
    closed = np.sort(np.sqrt(np.concatenate([roots, [2 * ks / m, 2 * ks * lc ** 2 / J]])) / (2 * np.pi))
    np.testing.assert_allclose(found, closed, rtol=1e-10)
    assert closed[-1] > 1.5 * np.sqrt(2 * ks / m) / (2 * np.pi)  # the coupler stiffens a pair well beyond one body


def test_the_compliance_entries_left_out_are_negligible():
    """What a reach of 3 leaves out, measured on an 8-car train: the track's entries between
    wheelsets 2 or more apart are below 1e-18 of its diagonal (zero from 3 on); the vehicle's
    beyond one car are zero without couplers and below 1e-14 of the diagonal with stiff ones."""
    n_cars, reach = 8, 3
    x = 200.0 - np.array(TrainParams(n_cars=n_cars).wheelset_offsets)
    track = SlabTrack(x)
    track.static(np.full(x.size, 111e3))
    track.predict(x + 0.01, DT)
    C = track.compliance
    i, k = np.indices(C.shape)
    far = np.abs(i - k)
    diagonal = np.max(np.abs(np.diag(C)))
    assert np.max(np.abs(C[far >= 2])) <= 1e-18 * diagonal
    assert np.max(np.abs(C[far == 1])) > 1e-7 * diagonal  # what is kept is not negligible
    banded = SlabTrack(x, reach=reach)
    banded.static(np.full(x.size, 111e3))
    banded.predict(x + 0.01, DT)
    np.testing.assert_array_equal(banded.compliance, np.where(far <= reach, C, 0.0))
    for coupler, bound in ((0.0, 0.0), (1.0e7, 1e-14)):
        train = Train(TrainParams(n_cars=n_cars, coupler_k=coupler, coupler_c=0.1 * coupler))
        train.predict(DT)
        Cv = train.compliance
        assert np.max(np.abs(Cv[far > reach])) <= bound * np.max(np.abs(np.diag(Cv)))


@pytest.mark.parametrize("reach", [1, 3])
def test_band_contact_newton_equals_the_dense_one(reach):
    """contact_step with band storage against the dense storage of the same banded matrices
    (and numpy's dgesv Newton): the same forces to 1e-12, with and without loss of contact."""
    n = 24
    hertz = Hertz(0.43)
    rng = np.random.default_rng(reach)
    i, k = np.indices((n, n))
    shape = np.exp(-np.abs(i - k) * 3.0) * (np.abs(i - k) <= reach)
    rail_C = 4e-11 * shape
    wheel_C = -1.5e-12 * np.eye(n)
    loads = np.full(n, 111e3)
    for lift in (0.0, 2e-4):  # the second lifts a few wheels off the rail
        gap = hertz.compression(loads) + rng.normal(0, 2e-5, n) - lift * (np.arange(n) % 7 == 0)
        zeros = np.zeros(n)
        dense, it_d = contact_step(hertz, gap, zeros, zeros, zeros, wheel_C, rail_C, loads, loads, 1e-12, 50,
                                   contact_work(n))
        band, it_b = contact_step(hertz, gap, zeros, zeros, zeros, band_of(wheel_C, reach), band_of(rail_C, reach),
                                  loads, loads, 1e-12, 50, contact_work(n))
        numpy_F, _ = solve_contact(hertz, gap, wheel_C - rail_C, loads, 1e-12, 50, kernels="numpy")
        np.testing.assert_allclose(band, dense, rtol=1e-12, atol=1e-6)
        np.testing.assert_allclose(band, numpy_F, rtol=1e-12, atol=1e-6)
        assert (dense == 0).any() == bool(lift)
        # solve_contact (the track with contact's Newton) takes the band too: compiled (band LU), numpy (dense)
        coupling = band_of(wheel_C - rail_C, reach)
        for kernels in ("compiled", "numpy"):
            solved, _ = solve_contact(hertz, gap, coupling, loads, 1e-12, 50, kernels=kernels,
                                      work=contact_work(n, 2 * reach + 1))
            np.testing.assert_allclose(solved, numpy_F, rtol=1e-12, atol=1e-6)
        x = rng.normal(size=n)
        np.testing.assert_allclose(band_dot(coupling, x), (wheel_C - rail_C) @ x, rtol=1e-14, atol=1e-26)
    np.testing.assert_array_equal(dense_from_band(band_of(rail_C, reach)), rail_C)
    # band storage whose width is n (2 reach + 1 = n) is no dense matrix: converted when reach is given
    small = band_of(rail_C, reach)[:2 * reach + 1]
    np.testing.assert_array_equal(dense_from_band(small, reach), rail_C[:2 * reach + 1, :2 * reach + 1])


def _train_run(tmp_path, name, **changes):
    scenario = Scenario(**{"vehicle": "train", "vehicle_build": {"n_cars": 8}, "distance_m": 6.0, "plots": False,
                           **changes})
    run(scenario, tmp_path / name, progress=False)
    import h5py

    with h5py.File(tmp_path / name / "results.h5", "r") as f:
        return f["force"][:]


def test_eight_car_forces_banded_equal_full_and_co_simulation_equals_monolithic(build, tmp_path):
    """The train and track FMUs with the banded interface (reach 3, the default) against the
    same FMUs built with every entry (reach 31), on a train with stiff couplers (so that the
    vehicle's entries beyond a car are not zero): forces within 1e-9 of the peak; and the
    banded co-simulation against the monolithic reference, as for one car (test_master: 1e-8)."""
    import re
    import zipfile

    full_vehicle = build("train", n_cars=8, compliance_reach=31)
    full_track = build("track", n_contacts=32, compliance_reach=31)
    for fmu in (full_vehicle, full_track):  # every entry is there
        assert len(re.findall(rb'name="[a-z]+\[\d+\]\.compliance\[', zipfile.ZipFile(fmu).read("modelDescription.xml"))) == 32 * 32
    coupled = {"vehicle_parameters": {"coupler_k": 1e7, "coupler_c": 1e6}}  # entries beyond a car: not zero
    banded = _train_run(tmp_path, "banded", coupling="feedthrough", **coupled)
    full = _train_run(tmp_path, "full", coupling="feedthrough", vehicle=str(full_vehicle), vehicle_build={},
                      track=str(full_track), **coupled)
    mono = _train_run(tmp_path, "mono", coupling="monolithic", **coupled)
    peak = np.max(np.abs(full))
    print(f"\n8 cars: banded - full {np.max(np.abs(banded - full)) / peak:.2g}, banded - monolithic "
          f"{np.max(np.abs(banded - mono)) / peak:.2g} of the peak force")
    assert banded.shape == full.shape == mono.shape and banded.shape[1] == 32
    assert np.max(np.abs(banded - full)) <= 1e-9 * peak
    assert np.max(np.abs(banded - mono)) <= 1e-8 * peak
    assert np.ptp(banded) > 1e3  # the irregularity moves the forces


def _through_the_track_with_contact(reach: int, rail, steps: int = 300) -> np.ndarray:
    """Forces (steps × 32) of an 8-car coupled train (VtimTrain) through the track with contact
    (VtimTrackContact), both slaves in process with ``compliance_reach = reach``, stepped as a
    parallel fixed-step master does (libcosim): both step, then every output goes to the input of
    the same name that the other has."""
    from fmu_track.vtim_track_contact_slave import VtimTrackContact
    from fmu_vehicle.vtim_train_slave import VtimTrain
    from orchestrator.coupling.driver import make_in_process_slave

    n = 32
    vehicle, v = make_in_process_slave(VtimTrain, {"coupler_k": 1e7, "coupler_c": 1e6, "direct_feedthrough": True},
                                       {"n_cars": 8, "compliance_reach": reach})
    vehicle.exit_initialization_mode()
    track, t = make_in_process_slave(VtimTrackContact, {"irregularity_file": str(rail)},
                                     {"n_contacts": n, "compliance_reach": reach})
    to_track = [name for name, var in t.items() if name.startswith("wheelset[") and name in v
                and var.causality.name == "input"]
    forces = [f"wheelset[{i + 1}].force" for i in range(n)]
    assert len(to_track) == 5 * n + sum(min(n, i + reach + 1) - max(0, i - reach) for i in range(n))

    def exchange():
        for name in to_track:
            t[name].setter(v[name].getter())
        for name in forces:
            v[name].setter(t[name].getter())

    exchange()
    track.exit_initialization_mode()
    out = []
    for k in range(steps):
        assert vehicle.do_step(k * DT, DT) is not False and track.do_step(k * DT, DT)
        exchange()
        out.append([t[name].getter() for name in forces])
    return np.array(out)


def test_eight_car_forces_through_the_track_with_contact_banded_equal_full(tmp_path):
    """The track with contact (the FMU for generic masters) with the banded interface (reach 3:
    7 of 32 compliance inputs a row, the band Newton) against every entry (reach 31, the dense
    Newton), on a train with stiff couplers (so that the vehicle's entries beyond a car are not
    zero), 300 steps on an irregular rail: forces within 1e-9 of the peak (achieved: printed,
    about 6e-14)."""
    xs = np.linspace(-400.0, 200.0, 60001)
    rail = tmp_path / "rail.txt"
    np.savetxt(rail, np.column_stack([xs, 1e-3 * np.sin(xs / 3.0) + 3e-4 * np.sin(2.1 * xs)]), fmt="%.17g")
    banded, full = (_through_the_track_with_contact(reach, rail) for reach in (3, 31))
    peak = np.max(np.abs(full))
    error = np.max(np.abs(banded - full)) / peak
    print(f"\n8 cars through the track with contact: banded - full {error:.2g} of the peak force")
    assert error <= 1e-9
    assert np.ptp(banded) > 1e4  # the irregularity moves the forces


def test_spare_contacts_of_a_banded_track_with_contact_change_no_force():
    """A 2-car train (8 wheelsets) on a track with contact built for 12 contacts, reach 1 (band
    storage): the 4 spare contacts carry nothing, and their compliance inputs, even when set (here
    to 1 m/N), do not reach the loaded wheelsets; the forces equal those of an 8-contact track to
    1e-12 of the peak over 200 steps with moving wheels."""
    from fmu_track.vtim_track_contact_slave import VtimTrackContact
    from orchestrator.coupling.driver import make_in_process_slave

    train = Train(TrainParams(n_cars=2))
    x0 = train.wheelset_x(0.0) + 50.0
    runs = []
    for contacts in (8, 12):
        slave, names = make_in_process_slave(VtimTrackContact, {}, {"n_contacts": contacts, "compliance_reach": 1})
        for i in range(8):
            names[f"wheelset[{i + 1}].x"].setter(x0[i])
            names[f"wheelset[{i + 1}].static_load"].setter(train.static_loads[i])
            for k in range(max(0, i - 1), min(8, i + 2)):
                names[f"wheelset[{i + 1}].compliance[{k + 1}]"].setter(1.5e-12 * np.exp(-3.0 * abs(i - k)))
        if contacts > 8:
            names["wheelset[8].compliance[9]"].setter(1.0)  # a spare contact's entry: not the train's
        slave.exit_initialization_mode()
        forces = []
        for step in range(200):
            t = step * DT
            for i in range(8):
                names[f"wheelset[{i + 1}].x"].setter(x0[i] + 97.2 * t)
                names[f"wheelset[{i + 1}].z"].setter(1e-4 * np.sin(2 * np.pi * 20 * t + i))
            assert slave.do_step(t, DT)
            forces.append([names[f"wheelset[{i + 1}].force"].getter() for i in range(contacts)])
        runs.append(np.array(forces))
    eight, twelve = runs
    assert np.all(twelve[:, 8:] == 0.0)
    assert np.max(np.abs(twelve[:, :8] - eight)) <= 1e-12 * np.max(np.abs(eight))
    assert np.ptp(eight) > 1e3  # (the wheels' motion moves the forces)


def test_one_car_track_with_contact_keeps_every_compliance_input():
    """A 4-contact track with contact (reach 3, the default) has all 16 wheelset[i].compliance[k]
    inputs, as before the banded interface; reach 0 keeps the diagonal only; the FMU says its
    reach."""
    from fmu_track.vtim_track_contact_slave import VtimTrackContact
    from orchestrator.coupling.driver import make_in_process_slave

    for options, expected in (({}, {(i, k) for i in range(4) for k in range(4)}),
                              ({"compliance_reach": 0}, {(i, i) for i in range(4)})):
        _, names = make_in_process_slave(VtimTrackContact, {}, {"n_contacts": 4, **options})
        found = {(i, k) for i in range(4) for k in range(4) if f"wheelset[{i + 1}].compliance[{k + 1}]" in names}
        assert found == expected
        assert names["compliance_reach"].getter() == options.get("compliance_reach", 3)


def test_master_reads_the_entries_each_fmu_has(build):
    """A 4-contact pair (the car and track FMUs, every entry) is read whole, as before; an
    8-car pair only by its band: 7 entries a row in the middle, not 32."""
    from orchestrator.coupling.schemes import Feedthrough

    pair = open_pair(build("car"), build("track"), speed=97.0, x_start=80.0, feedthrough=True,
                     vehicle_parameters={}, track_parameters={})
    try:
        assert [p.rows.size for p in pair.patterns] == [16, 16]
    finally:
        pair.free()
    pair = open_pair(build("train", n_cars=8), build("track", n_contacts=32), speed=97.0, x_start=220.0,
                     feedthrough=True, vehicle_parameters={}, track_parameters={})
    try:
        n = 32
        expected = sum(min(n, j + 4) - max(0, j - 3) for j in range(n))
        assert [p.rows.size for p in pair.patterns] == [expected, expected]
        assert [p.reach for p in pair.patterns] == [3, 3]
        assert pair.vehicle.has("wheelset[5].compliance[8]") and not pair.vehicle.has("wheelset[5].compliance[9]")
        assert Feedthrough  # (the scheme that reads them, exercised by the runs above)
    finally:
        pair.free()


def test_per_car_parameters_reach_the_model_and_bad_ones_name_the_car():
    from fmu_vehicle.vtim_train_slave import VtimTrain
    from orchestrator.coupling.driver import make_in_process_slave

    slave, _ = make_in_process_slave(VtimTrain, {"car[2].M_c": 40000.0, "k_s": 0.7e6, "coupler_k": 1e6},
                                     {"n_cars": 3})
    slave.exit_initialization_mode()
    cars = slave._model.params.each_car
    assert [c.M_c for c in cars] == [31994.0, 40000.0, 31994.0] and {c.k_s for c in cars} == {0.7e6}
    assert slave._model.params.coupler_k == 1e6
    assert slave._model.static_loads[4] > slave._model.static_loads[0]  # the heavier car's wheelsets
    bad, _ = make_in_process_slave(VtimTrain, {"car[3].c_p": -5.0}, {"n_cars": 3})
    with pytest.raises(ValueError, match=r"car\[3\]\.c_p = -5\.0"):
        bad.exit_initialization_mode()


@pytest.mark.slow
def test_sixteen_cars_run_1_km_and_every_wheelset_carries_its_static_load(tmp_path):
    """A 16-car train over 1 km from the default start (monolithic: the co-simulation's forces,
    test above), every wheelset's mean force within 3 % of its static load."""
    scenario = Scenario(vehicle="train", vehicle_build={"n_cars": 16}, distance_m=1000.0, plots=False,
                        coupling="monolithic", output_every=10)
    summary = run(scenario, tmp_path / "sixteen", progress=False)
    import h5py

    with h5py.File(tmp_path / "sixteen" / "results.h5", "r") as f:
        force = f["force"][:]
    assert force.shape[1] == 64 and summary["steps"] == scenario.steps
    mean = force.mean(axis=0)
    print(f"\n16 cars, 1 km: mean force / static load in [{np.min(mean / summary['static_wheelset_load_N']):.4f}, "
          f"{np.max(mean / summary['static_wheelset_load_N']):.4f}]")
    assert np.max(np.abs(mean / np.array(summary["static_wheelset_load_N"]) - 1.0)) <= 0.03


def test_the_8_car_example_runs_with_its_motor_and_trailer_cars(tmp_path):
    """examples/train-set-8-cars.toml over 2 m (of its 1 km): 32 wheelsets, the motor cars'
    wheelsets carrying their heavier static load, every force near its static load."""
    from dataclasses import replace
    from pathlib import Path

    from orchestrator.scenario import from_toml

    example = from_toml(Path(__file__).parent.parent / "examples" / "train-set-8-cars.toml")
    summary = run(replace(example, distance_m=2.0, coupling="monolithic", plots=False), tmp_path / "emu",
                  progress=False)
    loads = np.array(summary["static_wheelset_load_N"]).reshape(8, 4)
    motor = [1, 2, 5, 6]
    assert loads[motor].min() > loads[[0, 3, 4, 7]].max()
    trailer = CarParams()
    np.testing.assert_allclose(loads[0], trailer.static_wheelset_load, rtol=1e-12)
    motor_car = CarParams(M_c=36000.0, M_t=4800.0)
    np.testing.assert_allclose(loads[1], motor_car.static_wheelset_load, rtol=1e-12)
    import h5py

    with h5py.File(tmp_path / "emu" / "results.h5", "r") as f:
        force = f["force"][:]
    assert force.shape[1] == 32 and np.all(np.abs(force / loads.ravel() - 1) < 0.3)
