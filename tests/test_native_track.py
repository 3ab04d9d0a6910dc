"""The native track model (fmu_track/native/track_model.c, plain C, no Python) against the Python
SlabTrack it replaces at run time in a native FMU: matrices, factors and K_eff⁻¹ rows to
round-off, and a stepped response over window shifts (moving loads on the layered track with
slab joints, the continuous slab and the rigid slab, generalised-α and Newmark) within 1e-12
(on this machine both are the same bits: docs/native-track.md says why).

The library is compiled by the test (tests/native_track.py, a ctypes binding for tests only).
"""
from __future__ import annotations

import re
import shutil

import numpy as np
import pytest

from fmu_track.kernels import upper_diagonals
from fmu_track.model import SlabTrack
from fmu_track.newmark import BandedSolver, generalized_alpha
from fmu_track.parameters import MeshParams, TrackParams, WindowParams, field_names
from orchestrator.excitation.records import write_native_record

import native_track
from native_track import NativeError, NativeTrack

pytestmark = pytest.mark.skipif(shutil.which("cc") is None and shutil.which("gcc") is None,
                                reason="no C compiler")

WHEELS = 60.0 + np.array([0.0, -2.5, -17.5, -20.0])  # m, the default car's wheelsets (2 l_c, 2 l_t)
P0 = 111e3 * np.array([1.0, 1.02, 0.98, 1.01])  # N, a little uneven, so that no symmetry hides an error
DT, SPEED = 1e-4, 97.2  # s, m/s (350 km/h)
VARIANTS = {
    "joints, generalised-α": (TrackParams(), MeshParams()),
    "joints, Newmark": (TrackParams(), MeshParams(rho_infinity=1.0)),
    "continuous slab": (TrackParams(continuous_slab=True, joint_bending_stiffness=0.0), MeshParams(rho_infinity=1.0)),
    "rigid slab": (TrackParams(rigid_slab=True), MeshParams()),
}


@pytest.fixture(scope="module")
def lib(tmp_path_factory):
    return native_track.load(native_track.compile_library(tmp_path_factory.mktemp("native_track")))


def _relative(a, b) -> float:
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


def test_parameter_table_and_defaults_match_the_dataclasses(lib):
    """The C parameter table names every field of TrackParams, MeshParams and WindowParams in
    order with its kind, and the C defaults are the dataclasses' (the seam an FMU's variable table
    is made from cannot drift)."""
    expected = [(name, "b" if isinstance(getattr(cls(), name), bool) else "r")
                for cls in (TrackParams, MeshParams, WindowParams) for name in field_names(cls)]
    assert native_track.parameter_table(lib) == expected
    defaults = native_track.Params()
    lib.track_params_default(defaults)
    for cls in (TrackParams, MeshParams, WindowParams):
        for name in field_names(cls):
            assert getattr(defaults, name) == getattr(cls(), name), name


@pytest.mark.parametrize("variant", VARIANTS)
def test_matrices_factors_and_gain_rows_equal_python_to_round_off(lib, variant):
    """M, C (with the absorbing ends), K, K_eff, the Cholesky factors of K and K_eff (dpbtrf's
    upper band storage) and the K_eff⁻¹ rows of the rail DOFs, against scipy/LAPACK's."""
    track, mesh = VARIANTS[variant]
    python, native = SlabTrack(WHEELS, track, mesh), NativeTrack(lib, WHEELS, track, mesh)
    assert (native.n, native.n_elements, native.x0) == (python.n_dof, python.fem.n_elements, python.x0)
    for name in "MCK":
        band = native.band(name)
        assert _relative(band, upper_diagonals(getattr(python.fem, name), band.shape[0] - 1)) < 1e-15  # achieved: the same bits
    assert _relative(native.factor("K"), BandedSolver(python.fem.K).factor) < 1e-14  # achieved: the same bits
    stepper = python.stepper(DT)
    native.prepare(DT)
    M, C, K = python.fem.M, python.fem.C, python.fem.K
    rates = stepper.free_from_contacts[:, 3]  # (1, ∂v/∂d, ∂a/∂d): c₁ and c₀ of the scheme
    if mesh.newmark:
        K_eff = K + rates[2] * M + rates[1] * C
    else:
        p = generalized_alpha(mesh.rho_infinity)
        K_eff = K + (1 - p["alpha_m"]) / (1 - p["alpha_f"]) * rates[2] * M + rates[1] * C
    band = native.band("E")
    assert band.shape[0] - 1 == stepper.solver.kd
    assert _relative(band, upper_diagonals(K_eff, stepper.solver.kd)) < 1e-15
    assert _relative(native.factor("E"), stepper.solver.factor) < 1e-14  # achieved: the same bits
    rows = python._gain_rows  # (kernels.py GainRows: packed over each row's numerical support)
    assert _relative(native.gain_rows(), rows.dense(np.arange(rows.support.shape[0]))) < 1e-14  # achieved: the same bits


def _moving_loads(python: SlabTrack, native: NativeTrack, steps: int, P0=P0, WHEELS=WHEELS):
    """Both models from the static start under P0, then ``steps`` feedthrough steps (commit the
    forces of the last step, predict the next) at 350 km/h with forces varying at 30 Hz; each
    step's responses (5 × m: z, vz, az, slab z, CSL z) and compliances, Python then native."""
    python.static(P0)
    native.static(P0)
    out, compliance = np.empty(5 * P0.size), np.empty(P0.size ** 2)
    responses, compliances, forces = [], [], P0
    for k in range(1, steps + 1):
        x = WHEELS + SPEED * k * DT
        if k == 1:
            python.predict(x, DT)
        else:
            python.commit_and_predict(forces, x, DT, compliance=compliance)
        native.step(forces, x, DT)
        forces = P0 * (1 + 0.1 * np.sin(2 * np.pi * 30 * k * DT + np.arange(P0.size)))
        responses.append((python.write_response(forces, out).reshape(5, -1).copy(), native.response(forces)))
        compliances.append((python.compliance, native.compliance))
    return np.array(responses), np.array(compliances)


def test_compliance_within_the_reach_equals_python_and_is_zero_beyond(lib):
    """Two cars (8 wheels) with reach 1 (docs/model.md "Sparse compliance"): the compliance
    kept, |j − k| ≤ 1, and the responses (which use only those) within 1e-12 of SlabTrack's with
    the same reach over 300 steps; the entries beyond the reach exactly zero while the full
    model has some there (the test would see a reach ignored)."""
    wheels, loads = np.concatenate([WHEELS, WHEELS - 25.0]), np.concatenate([P0, P0[::-1]])
    python = SlabTrack(wheels, TrackParams(), MeshParams(), reach=1)
    native = NativeTrack(lib, wheels, TrackParams(), MeshParams(), reach=1)
    responses, compliances = _moving_loads(python, native, 300, loads, wheels)
    for row in range(5):
        assert _relative(responses[:, 1, row], responses[:, 0, row]) < 1e-12, SlabTrack.RESPONSES[row]
    assert _relative(compliances[:, 1], compliances[:, 0]) < 1e-12
    j = np.arange(wheels.size)
    beyond = np.abs(j[:, None] - j[None, :]) > 1
    assert np.all(compliances[:, 1][:, beyond] == 0.0)
    full = NativeTrack(lib, wheels, TrackParams(), MeshParams())
    _, every = _moving_loads(SlabTrack(wheels, TrackParams(), MeshParams()), full, 2, loads, wheels)
    assert np.count_nonzero(every[-1, 1][beyond]) > 0
    assert np.array_equal(every[-1, 1][~beyond], compliances[1, 1][~beyond])  # the band itself is unchanged


@pytest.mark.parametrize("variant", VARIANTS)
def test_stepped_response_equals_python_over_window_shifts(lib, variant):
    """1,100 steps (past Newmark's full step every 1,000 from equilibrium) over one window shift:
    rail z, vz, az, slab and CSL z under the wheels, the compliances and the final state within
    1e-12 of their peaks (achieved here: the same bits, as the set-up rounds as scipy's and both
    step by track_core.h)."""
    track, mesh = VARIANTS[variant]
    python, native = SlabTrack(WHEELS, track, mesh), NativeTrack(lib, WHEELS, track, mesh)
    responses, compliances = _moving_loads(python, native, 1100)
    assert python.shifts == native.shifts == 1 and native.x0 == python.x0
    for row in range(3 if track.rigid_slab else 5):  # (a rigid slab has no slab or CSL)
        assert _relative(responses[:, 1, row], responses[:, 0, row]) < 1e-12, SlabTrack.RESPONSES[row]
    assert _relative(compliances[:, 1], compliances[:, 0]) < 1e-12
    n = native.n
    state = native.get_state()[10:10 + 3 * n]
    for block, name in enumerate("uva"):
        assert _relative(state[block * n:(block + 1) * n], python.Y[block * n:(block + 1) * n]) < 1e-12, name


def test_state_restored_steps_bit_for_bit(lib):
    """get_state, 40 steps, set_state, the same 40 steps again: the same bits (across a shift)."""
    native = NativeTrack(lib, WHEELS)
    native.static(P0)
    for k in range(1, 301):
        native.step(P0, WHEELS + SPEED * k * DT, DT)
    saved, runs = native.get_state(), []
    for _ in range(2):
        native.set_state(saved)
        assert native.pending
        trace = []
        for k in range(301, 341):
            native.step(P0 * 1.01, WHEELS + 2 * SPEED * k * DT, DT)  # (faster: a shift within these steps)
            trace.append(native.response(P0))
        runs.append((np.array(trace), native.shifts, native.t))
    assert runs[1][1] == runs[0][1] == 1
    assert np.array_equal(runs[0][0], runs[1][0]) and runs[0][2] == runs[1][2]


@pytest.mark.parametrize("name, value, allowed", [
    ("rail_E", -1.0, "must be a finite number > 0"),
    ("pad_damping", float("nan"), "must be a finite number >= 0"),
    ("slab_pitch", 6.4, "must be a whole number of fastener spacings"),
    ("element_length", 0.3, "must divide the fastener spacing"),
    ("rho_infinity", 1.5, "must be a number in [0, 1]"),
    ("cycle_length", 7.0, "must be a whole number of slab pitches"),
    ("absorbing_fraction", 1.0, "must be in [0, 1)"),
    ("rigid_slab", 2, "must be 0 or 1"),
])
def test_bad_parameter_is_refused_naming_it(lib, name, value, allowed):
    """A bad parameter gives no model and one line naming the parameter, its value and what is
    allowed (as the Python dataclasses say it)."""
    params = native_track.Params()
    lib.track_params_default(params)
    setattr(params, name, value)
    with pytest.raises(NativeError, match=rf"^{name} = \S+ is not allowed: {re.escape(allowed)}"):
        NativeTrack(lib, WHEELS, params=params)


def test_bad_positions_and_forces_change_nothing(lib):
    """A step to a position outside the window, or with a force that is not finite, is refused
    with a message naming the contact, and the model steps on as if it had not been asked."""
    native, twin = NativeTrack(lib, WHEELS), NativeTrack(lib, WHEELS)
    for model in (native, twin):
        model.static(P0)
        model.step(P0, WHEELS + SPEED * DT, DT)
    before = native.get_state()
    with pytest.raises(NativeError, match=r"^contact\[4\]\.x = .* m is outside the track window"):
        native.step(P0, WHEELS - 30.0, DT)
    bad = P0.copy()
    bad[1] = np.inf
    with pytest.raises(NativeError, match=r"^contact\[2\]\.force = inf is not allowed: must be finite"):
        native.step(bad, WHEELS + 2 * SPEED * DT, DT)
    with pytest.raises(NativeError, match=r"^step size dt = 0 is not allowed"):
        NativeTrack(lib, WHEELS).predict(WHEELS, 0.0)
    assert np.array_equal(native.get_state(), before)
    for model in (native, twin):
        model.step(P0, WHEELS + 2 * SPEED * DT, DT)
    assert np.array_equal(native.response(P0), twin.response(P0))
    with pytest.raises(NativeError, match=r"^contact\[1\]\.x = nan is not allowed"):
        NativeTrack(lib, [np.nan, 0.0])


def test_record_written_by_python_reads_and_interpolates_as_numpy(lib, tmp_path):
    """A record written by orchestrator's write_native_record reads back in C to the same doubles,
    and the C lookup gives numpy.interp's values (nodes, ends, between), refusing x outside it."""
    rng = np.random.default_rng(28)
    x = np.cumsum(rng.uniform(0.05, 0.3, 2000))
    r = 1e-3 * rng.standard_normal(x.size)
    path = write_native_record(x, r, tmp_path / "irregularity.bin")
    np.savetxt(tmp_path / "irregularity.txt", np.column_stack([x, r]), fmt="%.17g", header="x r (m)")
    text = native_track.read_record(lib, tmp_path / "irregularity.txt")  # (the text form, as the twin reads it)
    assert np.array_equal(np.ctypeslib.as_array(text.r, (x.size,)), r)
    lib.record_free(text)
    record = native_track.read_record(lib, path)
    try:
        assert record.n == x.size
        assert np.array_equal(np.ctypeslib.as_array(record.x, (x.size,)), x)
        assert np.array_equal(np.ctypeslib.as_array(record.r, (x.size,)), r)
        where = np.concatenate([x[:5], x[-3:], rng.uniform(x[0], x[-1], 500)])
        assert [native_track.record_at(lib, record, float(w)) for w in where] == np.interp(where, x, r).tolist()
        assert native_track.record_at(lib, record, x[0] - 1e-9) is None
        assert native_track.record_at(lib, record, float(x[-1]) + 1e-9) is None
        assert native_track.record_at(lib, record, float("nan")) is None
    finally:
        lib.record_free(record)


@pytest.mark.parametrize("damage, problem", [
    (lambda data: data[:-8], "is shorter than its n samples"),
    (lambda data: b"0 1e-3\n1 oops\n", "line 2, needs two numbers x r"),
    (lambda data: b"# x r\n1 0.0\n0 1e-3\n", "needs finite r and strictly increasing finite x"),
    (lambda data: data + b"x", "is longer than its n samples"),
])
def test_bad_record_is_refused_naming_the_file(lib, tmp_path, damage, problem):
    good = write_native_record([0.0, 1.0, 2.0], [0.0, 1e-3, 0.0], tmp_path / "good.bin")
    bad = tmp_path / "bad.bin"
    bad.write_bytes(damage(good.read_bytes()))
    with pytest.raises(NativeError, match=rf"^irregularity record {re.escape(str(bad))},? {problem}"):
        native_track.read_record(lib, bad)


@pytest.mark.parametrize("cars, steps", [(1, 1200), (8, 500)])
def test_track_with_contact_equals_the_pythonfmu_slave(cars, steps, lib, tmp_path):
    """The native track with contact (track_contact.c: static start with the Hertz offset, the
    wheel predictor, the contact Newton of contact_core.h, the rail irregularity from a record in
    the native format) against the pythonfmu slave VtimTrackContact run in process on the same
    record (as text), with the vehicle's compliance as input (reach 3, the default): one car (4
    contacts, every entry, the dense Newton; 1,200 steps) and 8 cars (32 contacts, the band and
    the band Newton; 500 steps). 350 km/h over window shifts, wheels moving at 20 Hz on an
    irregular rail, the first step predicted from the vehicle's speed. Forces, rail z, vz, az and r
    within 1e-12 of their peaks (achieved: the forces the same bits, the rail within 2e-16)."""
    from fmu_track.vtim_track_contact_slave import VtimTrackContact
    from fmu_vehicle.model import Train
    from fmu_vehicle.parameters import TrainParams
    from orchestrator.coupling.driver import make_in_process_slave

    n, reach = 4 * cars, 3
    train = Train(TrainParams(n_cars=cars))
    x0 = train.wheelset_x(0.0) + 30.0 * cars
    xs = np.linspace(-100.0, 400.0, 50001)
    rs = 1e-3 * np.sin(xs / 3.0) + 3e-4 * np.sin(2.1 * xs)
    np.savetxt(tmp_path / "rail.txt", np.column_stack([xs, rs]), fmt="%.17g")
    record = native_track.read_record(lib, write_native_record(xs, rs, tmp_path / "rail.bin"))
    i, k = np.indices((n, n))
    # a wheelset compliance of the right size (Δt²/(4 M_w) on the diagonal), within the reach
    wheel_C = 1.5e-12 * np.where(np.abs(i - k) <= reach, np.exp(-3.0 * np.abs(i - k)), 0.0)
    slave, names = make_in_process_slave(VtimTrackContact, {"irregularity_file": str(tmp_path / "rail.txt"),
                                                            "speed": SPEED}, {"n_contacts": n})
    assert all((f"wheelset[{a + 1}].compliance[{b + 1}]" in names) == (abs(a - b) <= reach)
               for a in range(n) for b in range(n))
    for a, b in zip(*np.nonzero(wheel_C)):
        names[f"wheelset[{a + 1}].compliance[{b + 1}]"].setter(wheel_C[a, b])

    def set_inputs(**values):
        for name, value in values.items():
            for j in range(n):
                names[f"wheelset[{j + 1}].{name}"].setter(float(value[j]))

    def python_outputs():
        return np.array([[names[f"wheelset[{j + 1}].force"].getter() for j in range(n)]]
                        + [[names[f"contact[{j + 1}].{q}"].getter() for j in range(n)]
                           for q in ("z", "vz", "az", "irregularity")])

    set_inputs(x=x0, static_load=train.static_loads)
    slave.exit_initialization_mode()
    native = native_track.NativeTrackContact(lib, n, record=record, reach=reach, wheel_speed=SPEED)
    lib.record_free(record)  # (the model holds its own copy)
    native.start(0.0, x0, np.zeros(n), train.static_loads)
    assert np.array_equal(native.outputs(), python_outputs())
    runs = []
    for step in range(steps):
        x, z, vz, az = _moving_wheels(step, x0)
        set_inputs(x=x, z=z, vz=vz, az=az)
        assert slave.do_step(step * DT, DT)
        native.step(step * DT, DT, x, z, vz, az, wheel_C)
        runs.append((python_outputs(), native.outputs()))
    runs = np.array(runs)
    assert slave.model.shifts >= 1
    peak = np.max(np.abs(runs[:, 0]), axis=(0, 2))
    error = np.max(np.abs(runs[:, 1] - runs[:, 0]), axis=(0, 2)) / peak
    print(f"\n{n} contacts: native - pythonfmu, of the peaks (force, z, vz, az, r): {error}")
    assert np.all(error <= 1e-12)
    assert np.min(runs[:, 0, 0]) < 0.9 * np.min(train.static_loads)  # (the rail's irregularity loads the wheels)


def test_track_with_contact_refuses_bad_input(lib):
    hertz = native_track.Hertz()
    lib.hertz_default(hertz)
    hertz.wheel_radius = -0.43
    with pytest.raises(NativeError, match=r"^wheel_radius = -0.42999999999999999 is not allowed: must be a finite number > 0"):
        native_track.NativeTrackContact(lib, 4, hertz=hertz)
    with pytest.raises(NativeError, match=r"^compliance_reach = -1 is not allowed: must be a whole number >= 0"):
        native_track.NativeTrackContact(lib, 4, reach=-1)
    with pytest.raises(NativeError, match=r"^speed = nan m/s is not allowed: must be finite"):
        native_track.NativeTrackContact(lib, 4, wheel_speed=float("nan"))
    native = native_track.NativeTrackContact(lib, 4)
    with pytest.raises(NativeError, match=r"before the static start"):
        native.step(0.0, DT, WHEELS, np.zeros(4), np.zeros(4), np.zeros(4))
    with pytest.raises(NativeError, match=r"^wheelset\[3\]\.static_load = 0 before a loaded wheelset"):
        native.start(0.0, WHEELS, np.zeros(4), [P0[0], P0[1], 0.0, P0[3]])
    native.start(0.0, WHEELS, np.zeros(4), [P0[0], P0[1], 0.0, 0.0])  # two spare contacts: allowed
    with pytest.raises(NativeError, match=r"not finite"):
        native.step(0.0, DT, WHEELS, np.full(4, np.nan), np.zeros(4), np.zeros(4))
    assert native.outputs()[0].tolist() == [P0[0], P0[1], 0.0, 0.0]


def _moving_wheels(k: int, x0: np.ndarray):
    """Wheel inputs at step k: 350 km/h, wheels moving at 20 Hz (x, z, vz, az)."""
    t, omega, phase = k * DT, 2 * np.pi * 20, np.arange(x0.size)
    z = 1e-4 * np.sin(omega * t + phase)
    return x0 + SPEED * t, z, 1e-4 * omega * np.cos(omega * t + phase), -omega**2 * z


@pytest.mark.parametrize("cars, reach", [(1, 3), (3, 1)])
def test_native_track_with_contact_fmu_equals_the_pythonfmu_slave(cars, reach, tmp_path):
    """The native track-with-contact FMU (FMI layer over track_contact.c, built by the native
    builder) against the pythonfmu slave VtimTrackContact in process, both reading one text
    record given by ``irregularity_file``, with the vehicle's compliance as input: one car (4
    contacts, reach 3: every entry) and 3 cars (12 contacts, reach 1: the band, 34 of 144 entries,
    and the band Newton). 1,000 steps at 350 km/h, then a state saved, 50 steps, the state
    restored and the 50 steps again. Forces and rail outputs within 1e-12 of their peaks
    (achieved: the forces the same bits), and the repeated steps the same bits."""
    from fmu_track.vtim_track_contact_slave import VtimTrackContact
    from fmu_vehicle.model import Train
    from fmu_vehicle.parameters import TrainParams
    from orchestrator.coupling.driver import make_in_process_slave
    from orchestrator.fmus.instance import FmuInstance
    from orchestrator.fmus.native_build import ensure_built_native

    n = 4 * cars
    xs = np.linspace(-100.0, 300.0, 40001)
    np.savetxt(tmp_path / "rail.txt", np.column_stack([xs, 1e-3 * np.sin(xs / 3.0)]), fmt="%.17g")
    car = Train(TrainParams(n_cars=cars))
    x0 = car.wheelset_x(0.0) + 25.0 * cars
    options = {"n_contacts": n, "compliance_reach": reach}
    band = [f"wheelset[{i + 1}].compliance[{k + 1}]" for i in range(n) for k in range(n) if abs(i - k) <= reach]
    values = [1.5e-12 * np.exp(-3.0 * abs(i - k)) for i in range(n) for k in range(n) if abs(i - k) <= reach]
    slave, names = make_in_process_slave(VtimTrackContact, {"irregularity_file": str(tmp_path / "rail.txt"),
                                                            "speed": SPEED}, options)
    fmu = FmuInstance(ensure_built_native("track-contact", **options), "native-track-contact")
    assert sorted(v.name for v in fmu.model_description.modelVariables if ".compliance[" in v.name) == sorted(band)
    fmu.initialize()
    fmu._fmu.setString([fmu.vr("irregularity_file")], [str(tmp_path / "rail.txt")])
    fmu.real_setter(["speed"])([SPEED])
    inputs = [f"wheelset[{i + 1}].{q}" for q in ("x", "z", "vz", "az") for i in range(n)]
    outputs = [f"wheelset[{i + 1}].force" for i in range(n)] + [
        f"contact[{i + 1}].{q}" for q in ("z", "vz", "az", "irregularity") for i in range(n)]
    set_inputs, read = fmu.real_setter(inputs), fmu.real_getter(outputs)
    fmu.real_setter([f"wheelset[{i + 1}].{q}" for q in ("x", "static_load") for i in range(n)] + band)(
        np.concatenate([x0, car.static_loads, values]))
    for i in range(n):
        names[f"wheelset[{i + 1}].x"].setter(x0[i])
        names[f"wheelset[{i + 1}].static_load"].setter(car.static_loads[i])
    for name, value in zip(band, values):
        names[name].setter(value)
    slave.exit_initialization_mode()
    fmu.exit_initialization()

    def step_native(k: int) -> np.ndarray:
        set_inputs(np.concatenate(_moving_wheels(k, x0)))
        assert fmu.do_step(k * DT, DT)
        return np.array(read())

    try:
        runs = []
        for k in range(1000):
            for name, moving in zip(("x", "z", "vz", "az"), _moving_wheels(k, x0)):
                for i in range(n):
                    names[f"wheelset[{i + 1}].{name}"].setter(float(moving[i]))
            assert slave.do_step(k * DT, DT)
            runs.append((np.array([names[name].getter() for name in outputs]), step_native(k)))
        runs = np.array(runs)
        peak = np.max(np.abs(runs[:, 0]), axis=0)
        assert np.all(np.abs(runs[:, 1] - runs[:, 0]) <= 1e-12 * np.maximum(peak, 1e-300))
        state = fmu.get_state()
        first = [step_native(k) for k in range(1000, 1050)]
        fmu.set_state(state)
        again = [step_native(k) for k in range(1000, 1050)]
        fmu.free_state(state)
        assert np.array(first).tobytes() == np.array(again).tobytes()
    finally:
        fmu.free()
