"""FMUs vtim did not write, and tracks with more contacts than the vehicle has wheelsets.

* A vehicle FMU written outside the package (built here with pythonfmu: INTERFACE.md names, no
  compliance outputs): with state support it runs with no coupling named, by rollback (and
  summary.json says so), and the mean force equals its static load within 0.1 % (its wheelsets
  carry a sprung mass on a damped primary suspension: on a perfect rail the mean contact force
  over T is the load minus the momentum change over T, small once the start-up bounce has been
  damped; a wrong static offset or a lagging force would show as a mean off by more); without state
  support ``auto`` runs it against the track FMU with the contact inside (contact-fmu), with the
  same mean, and naming rollback is refused up front with exit 2 naming state support and the
  schemes that would run it. Its two wheelsets also show that a 2-wheelset vehicle runs on the
  default (4-contact) track.
* The built-in car on a track built with ``--n-contacts 8``: spare contacts ride with the
  vehicle, unloaded, and the forces equal those on the 4-contact track within 1 N over 100 m.
* ``model = "train"`` with 8 cars runs from the default start on the default irregularity (the
  rail profile starts behind its rearmost wheelset).
* ``[vehicle] parameters = { M_c = -1.0 }``: exit 2, and the one line carries the FMU's reason.

Every run is a ``vtim run`` child process (pythonfmu FMUs can abort a normal interpreter exit).
"""
import json
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

STATIC_LOAD = 111_000.0  # N per wheelset of the foreign vehicle
FOREIGN_VEHICLE = '''
import json
import numpy as np
from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Integer, Real

LOAD, OFFSETS = {load}, (0.0, -2.5)
# per wheelset: wheel mass on the rail, the sprung mass it carries on a primary spring-damper
M = np.diag([1650.0, {load} / 9.81 - 1650.0])
K = 2.36e6 * np.array([[1.0, -1.0], [-1.0, 1.0]])
C = 8.0e4 * np.array([[1.0, -1.0], [-1.0, 1.0]])


class {name}(Fmi2Slave):
    """Two wheelsets, each a wheel mass carrying a sprung mass on a spring-damper, displacements
    from static equilibrium: M u'' + C u' + K u = (P - F, 0). Newmark, average acceleration;
    the force set before doStep acts at the step's end."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.speed, self.x_start, self.t = 97.0, 0.0, 0.0
        self.state = np.zeros((3, 2, 2))  # u, v, a of (wheel, sprung mass), per wheelset
        self.force = np.full(2, LOAD)
        self.register_variable(Integer("n_wheelsets", causality=Fmi2Causality.calculatedParameter,
                                       variability=Fmi2Variability.fixed, initial=Fmi2Initial.calculated,
                                       getter=lambda: 2))
        for name in ("speed", "x_start"):
            self.register_variable(Real(name, causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed))
        for i in range(2):
            w = f"wheelset[{{i + 1}}]"
            self.register_variable(Real(f"{{w}}.force", causality=Fmi2Causality.input, start=LOAD,
                                        getter=lambda i=i: self.force[i],
                                        setter=lambda v, i=i: self.force.__setitem__(i, v)))
            outputs = {{"x": lambda i=i: self.x_start + OFFSETS[i] + self.speed * self.t,
                       "z": lambda i=i: self.state[0, i, 0], "vz": lambda i=i: self.state[1, i, 0],
                       "static_load": lambda: LOAD}}
            for field, getter in outputs.items():
                self.register_variable(Real(f"{{w}}.{{field}}", causality=Fmi2Causality.output,
                                            initial=Fmi2Initial.exact, start=0.0, getter=getter))

    def do_step(self, current_time, step_size):
        h = step_size
        K_eff = K + (2.0 / h) * C + (4.0 / h ** 2) * M
        for i in range(2):
            u, v, a = self.state[:, i]
            f = np.array([LOAD - self.force[i], 0.0])
            du = np.linalg.solve(K_eff, f - K @ u + C @ v + M @ ((4.0 / h) * v + a))
            v1 = (2.0 / h) * du - v
            a1 = (4.0 / h ** 2) * du - (4.0 / h) * v - a
            self.state[:, i] = u + du, v1, a1
        self.t = current_time + step_size
        return True

    def _get_fmu_state(self):
        return {{"state": self.state.copy(), "force": self.force.copy(), "t": self.t}}

    def _set_fmu_state(self, state):
        self.state, self.force, self.t = np.array(state["state"]), np.array(state["force"]), state["t"]

    @staticmethod
    def _fmu_state_to_bytes(state):
        return json.dumps(state, default=lambda a: a.tolist()).encode()

    @staticmethod
    def _fmu_state_from_bytes(data):
        return json.loads(bytes(data).decode())
'''


def foreign_vehicle(folder: Path, state: bool) -> Path:
    """Build the foreign vehicle with pythonfmu in a fresh interpreter: in this one, after a
    pythonfmu FMU ran in process, ``import pythonfmu`` can find the copy inside that FMU's
    resources, which has no binaries, and the FMU would be built without them."""
    name = "ForeignVehicleState" if state else "ForeignVehicleNoState"
    script = folder / f"test_foreign_{name.lower()}.py"
    script.write_text(FOREIGN_VEHICLE.format(load=STATIC_LOAD, name=name))
    build = ("import sys; from pythonfmu.builder import FmuBuilder; "
             "print(FmuBuilder.build_FMU(sys.argv[1], dest=sys.argv[2], canGetAndSetFMUstate=sys.argv[3] == '1', "
             "canSerializeFMUstate=sys.argv[3] == '1'))")
    done = subprocess.run([sys.executable, "-c", build, str(script), str(folder), "1" if state else "0"],
                          capture_output=True, text=True, check=True)
    return Path(done.stdout.strip().splitlines()[-1])


def vtim_run(tmp_path: Path, name: str, text: str) -> subprocess.CompletedProcess:
    scenario = tmp_path / f"{name}.toml"
    scenario.write_text(text + "\n[output]\nplots = false\n")
    return subprocess.run([sys.executable, "-m", "orchestrator.cli", "run", str(scenario), "--out",
                           str(tmp_path / name), "--no-progress"], capture_output=True, text=True, timeout=900)


def forces(folder: Path) -> np.ndarray:
    with h5py.File(folder / "results.h5", "r") as f:
        return f["force"][:]


@pytest.fixture(scope="module")
def foreign(tmp_path_factory):
    folder = tmp_path_factory.mktemp("foreign")
    return {"state": foreign_vehicle(folder, True), "no-state": foreign_vehicle(folder, False)}


def test_foreign_vehicle_with_state_runs_by_rollback_when_no_coupling_is_named(foreign, build, tmp_path):
    build("track")
    done = vtim_run(tmp_path, "rollback", f'[vehicle]\nmodel = "{foreign["state"]}"\n'
                                          '[run]\ndistance_m = 50.0\n[irregularity]\ntype = "none"\n')
    assert done.returncode == 0, done.stderr[-2000:]
    summary = json.loads((tmp_path / "rollback" / "summary.json").read_text())
    assert summary["coupling"] == "rollback"
    F = forces(tmp_path / "rollback")
    assert F.shape[1] == 2  # a 2-wheelset vehicle on the default 4-contact track
    mean = F[len(F) // 10:].mean(axis=0)
    print(f"\nforeign vehicle by rollback: mean force / static load - 1 = {mean / STATIC_LOAD - 1}")
    np.testing.assert_allclose(mean, STATIC_LOAD, rtol=1e-3)


def test_foreign_vehicle_without_state_runs_by_contact_fmu_and_rollback_is_refused(foreign, build, tmp_path):
    """No compliance outputs and no state support: ``auto`` falls back to the track FMU with the
    contact inside (contact-fmu), and the mean force is the static load as by rollback; naming
    rollback is refused up front, naming state support and the schemes that would run it."""
    build("track")
    done = vtim_run(tmp_path, "auto", f'[vehicle]\nmodel = "{foreign["no-state"]}"\n'
                                      '[run]\ndistance_m = 50.0\n[irregularity]\ntype = "none"\n')
    assert done.returncode == 0, done.stderr[-2000:]
    assert json.loads((tmp_path / "auto" / "summary.json").read_text())["coupling"] == "contact-fmu"
    F = forces(tmp_path / "auto")
    mean = F[len(F) // 10:].mean(axis=0)
    print(f"\nforeign vehicle by contact-fmu: mean force / static load - 1 = {mean / STATIC_LOAD - 1}")
    np.testing.assert_allclose(mean, STATIC_LOAD, rtol=1e-3)
    done = vtim_run(tmp_path, "rollback", f'[vehicle]\nmodel = "{foreign["no-state"]}"\n[run]\ncoupling = "rollback"\n')
    assert done.returncode == 2, done.stderr[-2000:]
    line = done.stderr.strip()
    assert len(line.splitlines()) == 1
    assert "canGetAndSetFMUstate" in line and "contact-fmu" in line and "jacobi" in line, line
    assert not (tmp_path / "rollback").exists()


def test_car_on_an_8_contact_track_equals_the_4_contact_track(build, tmp_path):
    eight = build("track", n_contacts=8)
    build("car"), build("track")
    runs = {}
    for name, track in (("four", ""), ("eight", f'[track]\nfmu = "{eight}"\n')):
        done = vtim_run(tmp_path, name, f"[run]\ndistance_m = 100.0\n{track}")
        assert done.returncode == 0, done.stderr[-2000:]
        runs[name] = forces(tmp_path / name)
    difference = np.abs(runs["eight"] - runs["four"]).max()
    print(f"\ncar on 8 vs 4 contacts over 100 m: max force difference {difference:.3g} N")
    # the spare contacts carry exactly nothing: achieved 0 N, so bit for bit (issue 29: a tolerance
    # within 20× of what is achieved; it was 1 N)
    assert runs["eight"].shape == runs["four"].shape and difference == 0.0


def test_train_of_8_cars_runs_from_the_default_start(build, tmp_path):
    build("train", n_cars=8), build("track", n_contacts=32)
    done = vtim_run(tmp_path, "train", '[vehicle]\nmodel = "train"\nbuild = { n_cars = 8 }\n[run]\ndistance_m = 3.0\n')
    assert done.returncode == 0, done.stderr[-2000:]
    F = forces(tmp_path / "train")
    assert F.shape[1] == 32 and np.all(F > 0.5 * STATIC_LOAD)


def test_bad_vehicle_parameter_reaches_the_one_line_error_with_the_fmus_reason(build, tmp_path):
    build("car"), build("track")
    done = vtim_run(tmp_path, "bad", "[vehicle]\nparameters = { M_c = -1.0 }\n")
    assert done.returncode == 2, done.stderr[-2000:]
    line = done.stderr.strip()
    assert len(line.splitlines()) == 1
    assert "M_c = -1.0" in line and "vehicle" in line, line
    assert not (tmp_path / "bad").exists()
