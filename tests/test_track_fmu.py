"""Track FMU: build, validate, agree with the in-process SlabTrack, rollback, feedthrough, errors.

The reference is always the in-process :class:`SlabTrack` run through the same sequence as the
FMU (static start, then per step predict(x, dt) / contact_response(F) / commit(F)) or a finite
difference through the FMU itself, never numbers copied from output.

pythonfmu 0.7 maps every Python exception to fmi2Fatal (it cannot return fmi2Error), so a bad
parameter ends initialisation with status fatal; the slave logs the reason (status error)
first, and that message is what the tests look for in ``FmuInstance.log``.
"""
import itertools

import numpy as np
import pytest
from fmpy.validation import validate_fmu

from fmu_track.model import SlabTrack
from fmu_track.newmark import generalized_alpha
from fmu_track.parameters import MeshParams, TrackParams, WindowParams
from orchestrator.errors import FmuError
from orchestrator.fmus.instance import FmuInstance
from orchestrator.interface import CompliancePattern
from test_track import CAR_OFFSETS, P0, SPEED

DT = 1e-4
X_START = 100.0 + CAR_OFFSETS
OUTPUTS = ("z", "vz", "az", "slab_z", "csl_z")
# buffer_length 23 m puts the first window shift ~155 steps (1.5 m) after the start; the pad
# stiffness checks that Table 1 parameters reach the model through FMI
PARAMS = {"buffer_length": 23.0, "pad_stiffness": 55e6}
_names = (f"track{i}" for i in itertools.count())


def in_process() -> SlabTrack:
    """The in-process model with the parameters the FMU gets (PARAMS)."""
    return SlabTrack(X_START, TrackParams(pad_stiffness=PARAMS["pad_stiffness"]), MeshParams(),
                     WindowParams(buffer_length=PARAMS["buffer_length"]))


def forces(k, n=4):
    """Prescribed, varying end-of-step forces around P0 for step k."""
    return P0 * (1.0 + 0.03 * np.sin(0.05 * k + np.arange(n)))


def x_at(k):
    """Contact positions at the end of step k (0-based): 350 km/h from X_START."""
    return X_START + SPEED * DT * (k + 1)


class Track:
    """A track FMU instance with vectorised access to its contacts."""

    def __init__(self, path, x=None, F=None, **parameters):
        """Instance in initialization mode with contacts at ``x`` under ``F`` (defaults: X_START,
        or 0.61 m apart from 100 m back for other contact counts; P0 each)."""
        self.inst = inst = FmuInstance(path, next(_names))
        try:
            inst.initialize(**parameters)
            self.n = n = inst.get_value("n_contacts")
            c = [f"contact[{j + 1}]" for j in range(n)]
            self.set_x = inst.real_setter([f"{p}.x" for p in c])
            self.set_F = inst.real_setter([f"{p}.force" for p in c])
            self._out = inst.real_getter([f"{p}.{o}" for o in OUTPUTS for p in c])
            # the compliance entries the FMU has (|j - k| <= compliance_reach; absent ones are zero)
            self._pattern = CompliancePattern.of(inst.has, "contact", n)
            self._C = inst.real_getter(self._pattern.names)
            self.z = inst.real_getter([f"{p}.z" for p in c])
            self.window_start = inst.real_getter(["window_start"])
            if x is None:
                x = X_START if n == 4 else 100.0 - 0.61 * np.arange(n)
            self.x0 = np.array(x, dtype=float)
            self.F0 = np.full(n, P0) if F is None else np.array(F, dtype=float)
            self.set_x(self.x0)
            self.set_F(self.F0)  # forces set in initialization mode: static start
        except BaseException:
            inst.free()
            raise

    def start(self):
        self.inst.exit_initialization()
        return self

    def outputs(self) -> dict:
        return dict(zip(OUTPUTS, self._out().reshape(len(OUTPUTS), self.n)))

    def compliance(self) -> np.ndarray:
        C = np.zeros((self.n, self.n))
        C[self._pattern.rows, self._pattern.cols] = self._C()
        return C

    def step(self, k, x, F=None) -> bool:
        self.set_x(x)
        ok = self.inst.do_step(k * DT, DT)
        if F is not None:
            self.set_F(F)
        return ok

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.inst.free()


def first_shift_step() -> int:
    """The step at which the window with PARAMS first shifts, from the in-process model."""
    model = in_process()
    k = 0
    while min(x_at(k)) - model.x0 < model.window.buffer_length + model.window.cycle_length - 1e-9:
        k += 1
    return k


# -- build --------------------------------------------------------------------------------------
def test_track_fmu_builds_and_validates(build):
    assert validate_fmu(str(build("track"))) == []


# pythonfmu imports a slave by its script's module name (``vtim_track_slave``) into the one
# interpreter of the process, so a second track FMU built with other options runs the first
# one's class; fmu_build gives each set of build options its own module name (tested below).
_CHILD = """
import json, os, sys
import numpy as np
sys.path.insert(0, sys.argv[1])
from test_track_fmu import DT, SPEED, Track
from fmu_track.model import SlabTrack
result = []
for path in sys.argv[2:]:
    with Track(path) as track:
        row = {"n": track.n, "z32": track.inst.has("contact[32].z"),
               "c32": track.inst.has("contact[32].compliance[32]"), "z33": track.inst.has("contact[33].z")}
        if track.n == 32 and row["z32"]:
            x, F = track.x0, track.F0 * (1 + 0.01 * np.arange(32))
            track.set_F(F)
            track.start()
            model = SlabTrack(x, reach=int(track.inst.get_value("compliance_reach")))  # (contacts 0.61 m apart)
            model.static(F)
            rel = lambda a, b: float(np.max(np.abs(a - b)) / np.max(np.abs(b)))
            row["static"] = rel(track.z(), model.contact_response()["z"])
            track.step(0, x + SPEED * DT, 1.1 * F)
            model.predict(x + SPEED * DT, DT)
            row["step"] = rel(track.z(), model.contact_response(1.1 * F)["z"])
            row["compliance"] = rel(track.compliance(), model.compliance)
        result.append(row)
print(json.dumps(result))
sys.stdout.flush()
os._exit(0)
"""


def _in_child(*paths):
    import json
    import subprocess
    import sys
    from pathlib import Path

    here = str(Path(__file__).resolve().parent)
    done = subprocess.run([sys.executable, "-c", _CHILD, here, *map(str, paths)],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_track_fmu_with_32_contacts(build):
    (row,) = _in_child(build("track", n_contacts=32))
    assert row["n"] == 32 and row["z32"] and row["c32"] and not row["z33"]
    assert row["static"] < 1e-12 and row["step"] < 1e-12 and row["compliance"] < 1e-12


def test_two_builds_with_different_contact_counts_coexist_in_one_process(build):
    rows = _in_child(build("track"), build("track", n_contacts=32))
    assert [row["n"] for row in rows] == [4, 32]


# -- agreement with the in-process model ---------------------------------------------------------
def test_moving_loads_through_fmi_agree_with_the_model_in_process(build):
    steps = 300
    model = in_process()
    model.static(np.full(4, P0))
    with Track(build("track"), **PARAMS) as track:
        track.start()
        start = track.outputs()
        ref = model.contact_response()
        for name in OUTPUTS:  # the static start, before any doStep
            np.testing.assert_allclose(start[name], ref[name], rtol=1e-12, atol=0)
        got = {name: [] for name in OUTPUTS}
        want = {name: [] for name in OUTPUTS}
        windows = []
        for k in range(steps):
            F = forces(k)
            assert track.step(k, x_at(k), F)
            model.predict(x_at(k), DT)
            ref = model.contact_response(F)
            model.commit(F)
            out = track.outputs()
            for name in OUTPUTS:
                got[name].append(out[name])
                want[name].append(ref[name])
            windows.append(track.window_start()[0])
            assert windows[-1] == model.x0
    assert len(set(windows)) >= 2, "the run must include a window shift"
    assert first_shift_step() < steps
    for name in OUTPUTS:
        g, w = np.array(got[name]), np.array(want[name])
        peak = np.max(np.abs(w))
        assert peak > 0
        assert np.max(np.abs(g - w)) < 1e-12 * peak, name


# -- rollback ------------------------------------------------------------------------------------
@pytest.mark.parametrize("direct_feedthrough", [True, False])
@pytest.mark.parametrize("across_shift", [False, True])
def test_rollback_reproduces_the_step_exactly(build, direct_feedthrough, across_shift):
    k_state = first_shift_step() if across_shift else 20
    with Track(build("track"), direct_feedthrough=direct_feedthrough, **PARAMS) as track:
        inst = track.inst
        track.start()
        for k in range(k_state):
            if direct_feedthrough:
                track.step(k, x_at(k), forces(k))
            else:
                track.set_F(forces(k))
                track.step(k, x_at(k))
        before = track.window_start()[0]

        def step_and_read():
            F = forces(k_state) * 1.1
            if direct_feedthrough:
                assert track.step(k_state, x_at(k_state), F)
            else:
                track.set_F(F)
                assert track.step(k_state, x_at(k_state))
            return np.concatenate([track._out(), track._C(), track.window_start()])

        state = inst.get_state()
        blob = inst._fmu.serializeFMUstate(state)  # FmuInstance has no wrapper for serialisation
        first = step_and_read()
        assert (first[-1] != before) == across_shift  # the step does (not) shift the window
        inst.set_state(state)
        np.testing.assert_array_equal(step_and_read(), first)
        restored = inst._fmu.deSerializeFMUstate(blob)
        step_and_read()  # move on, then go back through the serialised (JSON) copy
        inst.set_state(restored)
        np.testing.assert_array_equal(step_and_read(), first)
        inst.free_state(state)
        inst.free_state(restored)


# -- direct feedthrough --------------------------------------------------------------------------
def test_outputs_depend_on_forces_set_after_the_step_through_the_compliance(build):
    model = in_process()
    model.static(np.full(4, P0))
    with Track(build("track"), **PARAMS) as track:
        track.start()
        for k in range(12):
            assert track.step(k, x_at(k))
            model.predict(x_at(k), DT)
            F = P0 * np.array([1.1, 0.8, 1.3, 0.95]) * (1 + 0.01 * k)  # any forces, set after doStep
            track.set_F(F)
            ref = model.contact_response(F)
            # the master's read (rail z alone) first, then everything: the FMU computes its
            # outputs only as far as a read needs, and must complete them for the next one
            np.testing.assert_allclose(track.z(), ref["z"], rtol=1e-12, atol=1e-15 * np.abs(ref["z"]).max())
            out = track.outputs()
            for name in OUTPUTS:
                np.testing.assert_allclose(out[name], ref[name], rtol=1e-12, atol=1e-15 * np.abs(ref[name]).max())
            model.commit(F)
        C = track.compliance()
        np.testing.assert_allclose(C, model.compliance, rtol=1e-12)
        # finite difference in F through FMI; z is affine in F, so a large ΔF only helps
        dF = 1e4
        base = track.outputs()
        fd = {name: np.empty((4, 4)) for name in ("z", "vz", "az")}
        for j in range(4):
            track.set_F(F + dF * np.eye(4)[j])
            out = track.outputs()
            for name in fd:
                fd[name][:, j] = (out[name] - base[name]) / dF
        track.set_F(F)
        np.testing.assert_array_equal(track.z(), base["z"])  # setting F back restores z
        np.testing.assert_array_equal(track.outputs()["z"], base["z"])
        diag = np.min(np.diag(C))
        assert diag > 0
        assert np.max(np.abs(fd["z"] - C)) < 1e-7 * diag
        assert np.max(np.abs(C - C.T)) < 1e-10 * diag  # C = S K_eff⁻¹ Sᵀ is symmetric
        # Newmark's update (the default generalised-α's β, γ): v₁ and a₁ follow u₁ with
        # factors γ/(βΔt) and 1/(βΔt²) (2/Δt and 4/Δt² for the average acceleration)
        p = generalized_alpha(MeshParams().rho_infinity)
        rate_v, rate_a = p["gamma"] / (p["beta"] * DT), 1 / (p["beta"] * DT**2)
        assert np.max(np.abs(fd["vz"] - rate_v * C)) < 1e-7 * rate_v * diag
        assert np.max(np.abs(fd["az"] - rate_a * C)) < 1e-7 * rate_a * diag


def test_without_direct_feedthrough_the_step_uses_the_forces_set_before_it(build):
    model = in_process()
    model.static(np.full(4, P0))
    with Track(build("track"), direct_feedthrough=False, **PARAMS) as track:
        track.start()
        for k in range(40):
            F = forces(k)
            track.set_F(F)
            assert track.step(k, x_at(k))
            model.predict(x_at(k), DT)
            model.commit(F)
            ref = model.contact_response()
            out = track.outputs()
            for name in OUTPUTS:
                np.testing.assert_allclose(out[name], ref[name], rtol=1e-12, atol=1e-15 * np.abs(ref[name]).max())
        np.testing.assert_array_equal(track.compliance(), np.zeros((4, 4)))
        track.set_F(2 * F)  # no feedthrough: forces set after the step do not change the outputs
        np.testing.assert_array_equal(track.outputs()["z"], out["z"])


# -- bad input -----------------------------------------------------------------------------------
@pytest.mark.parametrize("parameters, fragment", [
    ({"pad_stiffness": -60e6}, "pad_stiffness = -60000000.0"),
    ({"element_length": 0.3}, "element_length = 0.3"),  # does not divide 0.65 m
    ({"cycle_length": 5.0}, "cycle_length = 5.0"),  # not a whole number of 6.5 m slab pitches
])
def test_bad_parameter_is_fatal_and_named_in_the_log(build, parameters, fragment):
    track = Track(build("track"), **parameters)
    try:
        # pythonfmu turns the slave's exception into fmi2Fatal; the slave logged fmi2Error first
        with pytest.raises(FmuError, match="fatal") as err:
            track.start()
        assert fragment in str(err.value)
        assert any(r.status == 3 and fragment in r.message for r in track.inst.log)  # 3 = fmi2Error
    finally:
        track.inst.free()  # after fmi2Fatal, free() makes no FMI call (pythonfmu would corrupt the heap)


@pytest.mark.parametrize("direct_feedthrough", [True, False])
@pytest.mark.parametrize("bad_x, fragment", [
    (X_START + np.array([0.0, 1000.0, 0.0, 0.0]), "contact[2].x = 1097.5 m is outside"),  # far ahead
    (X_START + np.array([0.0, 0.0, -90.0, 0.0]), "contact[3].x = -7.5 m is outside"),  # behind
    (X_START + 50.0, "contact[1].x = 150.0 m is outside"),  # a jump that would also shift the window
])
def test_contact_outside_the_window_is_discarded_and_changes_nothing(build, direct_feedthrough, bad_x, fragment):
    with Track(build("track"), direct_feedthrough=direct_feedthrough) as track:
        inst = track.inst
        track.start()
        for k in range(3):
            track.step(k, x_at(k), forces(k))
        state = inst.get_state()
        assert track.step(3, bad_x) is False  # fmi2Discard
        assert any(r.status == 3 and fragment in r.message for r in inst.log), [str(r) for r in inst.log]
        assert track.step(3, x_at(3), forces(3))  # the refused step changed nothing: it can be retried
        retried = np.concatenate([track._out(), track._C(), track.window_start()])
        inst.set_state(state)
        assert track.step(3, x_at(3), forces(3))
        np.testing.assert_array_equal(np.concatenate([track._out(), track._C(), track.window_start()]), retried)
        inst.free_state(state)


def test_without_feedthrough_a_nan_force_is_refused_before_the_window_shifts(build):
    """Without feedthrough the forces are committed after the predict, which may shift the
    window: they are checked first, so the refused step leaves the window where it was."""
    k_shift = first_shift_step()
    with Track(build("track"), direct_feedthrough=False, **PARAMS) as track:
        track.start()
        for k in range(k_shift):
            track.set_F(forces(k))
            assert track.step(k, x_at(k))
        start, before = track.window_start()[0], track._out()
        track.set_F(forces(k_shift) * np.array([1.0, 1.0, np.nan, 1.0]))
        assert track.step(k_shift, x_at(k_shift)) is False  # fmi2Discard
        assert any(r.status == 3 and "contact[3].force = nan" in r.message for r in track.inst.log)
        assert track.window_start()[0] == start
        np.testing.assert_array_equal(track._out(), before)
        track.set_F(forces(k_shift))
        assert track.step(k_shift, x_at(k_shift))  # the retried step shifts, as it would have
        assert track.window_start()[0] > start


def test_nan_force_is_discarded_and_named_in_the_log(build):
    with Track(build("track")) as track:
        inst = track.inst
        track.start()
        assert track.step(0, x_at(0), forces(0))
        inst.set_value("contact[3].force", float("nan"))
        state = inst.get_state()
        assert track.step(1, x_at(1)) is False  # fmi2Discard
        assert any(r.status == 3 and "contact[3].force = nan" in r.message for r in inst.log)
        track.set_F(forces(0))
        assert track.step(1, x_at(1), forces(1))  # the refused step changed nothing: it can be retried
        retried = track._out()
        inst.set_state(state)
        track.set_F(forces(0))
        assert track.step(1, x_at(1), forces(1))
        np.testing.assert_array_equal(track._out(), retried)
        inst.free_state(state)
