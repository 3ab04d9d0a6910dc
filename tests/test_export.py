"""The track FMU with the contact inside (``vtim build track --contact hertz``) and the system
files (``vtim export osp|ssp``), without libcosim (tests/test_libcosim.py runs them there).

* the FMU passes ``fmpy validate`` and carries no part of the orchestrator package under its
  real name;
* in process, the slave starts in static equilibrium under the static loads it reads: forces
  out = static loads, and a car at rest on a perfect rail stays there (closed form: nothing
  moves);
* under fmpy's generic ``simulate_fmu`` (validating it; inputs from a table) the FMU reproduces
  the slave stepped in process; fmpy's own SSP master (``fmpy.ssp.simulation.simulate_ssp``: sets
  no inputs before the first step, accumulates t += dt) runs the exported car + track, and its
  forces follow ``vtim run``;
* bad input: a wrong ``--dest``, an unknown format.
"""
import json
import subprocess
import sys
import zipfile

import numpy as np
import pytest

from fmu_track.vtim_track_contact_slave import VtimTrackContact
from fmu_vehicle import Car
from orchestrator.coupling.driver import make_in_process_slave


def vtim(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "orchestrator.cli", *args], capture_output=True, text=True,
                          timeout=900, cwd=cwd)


def test_track_contact_fmu_passes_fmpy_validate_and_bundles_no_orchestrator(build):
    from fmpy.validation import validate_fmu

    path = build("track-contact")
    assert path.name == "track-contact.fmu"
    assert validate_fmu(str(path)) == []
    names = zipfile.ZipFile(path).namelist()
    assert not [n for n in names if n.startswith("resources/orchestrator")]
    assert "resources/fmu_track/contact.py" in names  # the Hertz law the master uses too, in its own package


def test_build_track_with_contact_hertz_on_the_command_line(tmp_path):
    done = vtim("build", "track", "--contact", "hertz", "--dest", str(tmp_path))
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "track-contact.fmu").exists()


def _slave(n_contacts=4, **parameters):
    slave, names = make_in_process_slave(VtimTrackContact, parameters, {"n_contacts": n_contacts})
    return slave, names


def _car_inputs(names, car, static=True):
    x = car.wheelset_x(0.0)
    for i in range(car.n_wheelsets):
        names[f"wheelset[{i + 1}].x"].setter(x[i])
        names[f"wheelset[{i + 1}].static_load"].setter(car.static_loads[i])


def test_static_start_outputs_the_static_loads_and_a_car_at_rest_stays_at_rest():
    """Perfect rail, a standing car held at its static position (x fixed, z = vz = az = 0): the
    track solved statically under the loads is in equilibrium, so the forces stay the static
    loads and the rail stays where the static solve put it (to round-off)."""
    car = Car()
    slave, names = _slave()
    _car_inputs(names, car)
    slave.exit_initialization_mode()
    forces = lambda: np.array([names[f"wheelset[{i + 1}].force"].getter() for i in range(4)])  # noqa: E731
    rail = lambda: np.array([names[f"contact[{i + 1}].z"].getter() for i in range(4)])  # noqa: E731
    np.testing.assert_array_equal(forces(), car.static_loads)
    z0 = rail()
    assert np.all(z0 > 2e-4)  # the static solve loaded the rail (about 1 mm under a car)
    for k in range(50):
        assert slave.do_step(k * 1e-4, 1e-4)
    np.testing.assert_allclose(forces(), car.static_loads, rtol=1e-9)
    np.testing.assert_allclose(rail(), z0, rtol=1e-9)


def test_irregularity_record_by_path_is_what_the_rail_outputs_show(tmp_path):
    """A two-column record (x, r in m) named by ``irregularity_file``: the offset takes r at the
    start into account and ``contact[i].irregularity`` is the record interpolated linearly at
    the contacts; a missing file is refused, naming the parameter."""
    car = Car()
    record = tmp_path / "rail.txt"
    xs = np.linspace(-100.0, 100.0, 2001)
    np.savetxt(record, np.column_stack([xs, 1e-3 * np.sin(xs / 3.0)]))
    slave, names = _slave(irregularity_file=str(record))
    _car_inputs(names, car)
    slave.exit_initialization_mode()
    r = np.array([names[f"contact[{i + 1}].irregularity"].getter() for i in range(4)])
    np.testing.assert_allclose(r, np.interp(car.wheelset_x(0.0), xs, 1e-3 * np.sin(xs / 3.0)), rtol=0, atol=1e-15)
    np.testing.assert_array_equal([names[f"wheelset[{i + 1}].force"].getter() for i in range(4)], car.static_loads)
    missing, names = _slave(irregularity_file=str(tmp_path / "none.txt"))
    _car_inputs(names, car)
    with pytest.raises(ValueError, match="irregularity_file"):
        missing.exit_initialization_mode()


def test_spare_contacts_ride_with_the_rear_wheelset_unloaded():
    car = Car()
    slave, names = _slave(n_contacts=6)
    _car_inputs(names, car)
    slave.exit_initialization_mode()
    assert slave._n == 4
    assert names["wheelset[5].force"].getter() == 0.0 and names["wheelset[6].force"].getter() == 0.0
    assert slave.model.geometry.x[4] == slave.model.geometry.x[5] == min(car.wheelset_x(0.0))
    assert slave.do_step(0.0, 1e-4)                   # and through a step (the wheels stand: x_end = x)
    assert slave.model.geometry.x[4] == slave.model.geometry.x[5] == min(car.wheelset_x(0.0))
    assert names["wheelset[5].force"].getter() == 0.0 and names["wheelset[6].force"].getter() == 0.0


def test_get_real_reads_any_mix_of_variables_in_one_pass():
    """libcosim's last-value observer asks for every Real variable, parameters included: the
    answer equals the variables' own getters, and the output table is not recomputed per variable."""
    car = Car()
    slave, names = _slave()
    _car_inputs(names, car)
    slave.exit_initialization_mode()
    assert slave.do_step(0.0, 1e-4)
    reals = [var for var in slave.vars.values() if type(var).__name__ == "Real"]
    refs = [var.value_reference for var in reals]
    np.testing.assert_array_equal(slave.get_real(refs), [float(var.getter()) for var in reals])


def test_track_get_real_of_every_variable_computes_the_outputs_once():
    """The plain track FMU under a master that reads every Real variable (libcosim's observer):
    one read gives what the getters give, and computes the contact response once, not once per
    output."""
    from fmu_track.vtim_track_slave import VtimTrack

    car = Car()
    slave, names = make_in_process_slave(VtimTrack, {}, {"n_contacts": 4})
    for i, (x, load) in enumerate(zip(car.wheelset_x(0.0), car.static_loads)):
        names[f"contact[{i + 1}].x"].setter(x)
        names[f"contact[{i + 1}].force"].setter(load)
    slave.exit_initialization_mode()
    assert slave.do_step(0.0, 1e-4)
    calls = []
    response = slave.model.write_response  # (the whole table of outputs, in one call)
    slave.model.write_response = lambda *a, **k: calls.append(1) or response(*a, **k)
    reals = [var for var in slave.vars.values() if type(var).__name__ == "Real"]
    values = slave.get_real([var.value_reference for var in reals])
    assert len(calls) == 1
    np.testing.assert_array_equal(values, [float(var.getter()) for var in reals])


_SIMULATE_FMU = """
import json, os, sys
import numpy as np
from fmpy import simulate_fmu
spec = json.loads(sys.argv[1])
columns = [("time", np.float64)] + [(key, np.float64) for key in spec["inputs"]]
table = np.array(list(zip(spec["time"], *spec["inputs"].values())), dtype=columns)
result = simulate_fmu(spec["path"], start_time=0.0, stop_time=spec["time"][-1], step_size=spec["dt"],
                      output_interval=spec["dt"], input=table, output=spec["outputs"], validate=True)
print(json.dumps({key: result[key].tolist() for key in spec["outputs"]}))
sys.stdout.flush()
os._exit(0)
"""


def test_track_contact_fmu_under_fmpy_simulate_fmu_follows_the_slave_step_for_step(build):
    """fmpy's generic loop (validates the FMU, applies the inputs of t before doStep(t), also in
    initialisation): the car's wheelsets at speed over a perfect rail, held at z = 0. The FMU
    reproduces the slave stepped in process with the same inputs, to round-off."""
    car, dt, steps = Car(), 1e-4, 100
    times = dt * np.arange(steps + 1)
    x = np.array([car.wheelset_x(t) for t in times])
    inputs = {**{f"wheelset[{i + 1}].x": x[:, i].tolist() for i in range(4)},
              **{f"wheelset[{i + 1}].static_load": [float(car.static_loads[i])] * (steps + 1) for i in range(4)}}
    outputs = [f"wheelset[{i + 1}].force" for i in range(4)]
    spec = {"path": str(build("track-contact")), "dt": dt, "time": times.tolist(), "inputs": inputs,
            "outputs": outputs}
    done = subprocess.run([sys.executable, "-c", _SIMULATE_FMU, json.dumps(spec)], capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    got = np.column_stack([json.loads(done.stdout.strip().splitlines()[-1])[name] for name in outputs])
    slave, names = _slave()
    expected = []
    for k, t in enumerate(times):  # fmpy: the inputs of t_{k-1} before doStep(t_{k-1}), recorded at t_k
        for name, values in inputs.items():
            names[name].setter(values[max(k - 1, 0)])
        if k == 0:
            slave.exit_initialization_mode()
        else:
            assert slave.do_step(times[k - 1], dt)
        expected.append([names[name].getter() for name in outputs])
    expected = np.array(expected)
    assert np.ptp(expected) > 100.0  # the moving loads made the forces vary (sleeper passing)
    np.testing.assert_allclose(got, expected, rtol=1e-12)


@pytest.fixture(scope="module")
def short_scenario(tmp_path_factory):
    path = tmp_path_factory.mktemp("export") / "short.toml"
    path.write_text("[run]\nduration_s = 0.2\n\n[output]\nplots = false\n")
    return path


_SIMULATE_SSP = """
import json, os, sys
from fmpy.ssp.simulation import simulate_ssp
result = simulate_ssp(sys.argv[1], stop_time=float(sys.argv[2]), step_size=float(sys.argv[3]))
names = [f"track.wheelset[{i}].force" for i in range(1, 5)]
print(json.dumps({"t": result["time"].tolist(), **{n: result[n].tolist() for n in names}}))
sys.stdout.flush()
os._exit(0)
"""


def test_fmpy_simulate_ssp_runs_the_exported_car_and_track_like_vtim_run(short_scenario, build, tmp_path):
    """fmpy's SSP loop is a plain parallel fixed-step master that sets nothing before the first
    step: the track starts statically at the first step it sees the vehicle's static loads (one
    step late, with the wheels given no force for 0.1 ms). After 0.1 s its forces are those of
    vtim run within 0.5 % of the peak (achieved 66 N = 0.051 %: the one step late at the start,
    whose transient has not died out by 0.1 s; margin 10×, within issue 29's 20×)."""
    import h5py

    build("car"), build("track")
    dest = tmp_path / "short.ssp"
    assert vtim("export", "ssp", str(short_scenario), "--dest", str(dest)).returncode == 0
    done = subprocess.run([sys.executable, "-c", _SIMULATE_SSP, str(dest), "0.2", "1e-4"], capture_output=True,
                          text=True, timeout=900)
    assert done.returncode == 0, done.stderr[-2000:]
    result = json.loads(done.stdout.strip().splitlines()[-1])
    F = np.column_stack([result[f"track.wheelset[{i}].force"] for i in range(1, 5)])
    t = np.array(result["t"])
    run = vtim("run", str(short_scenario), "--out", str(tmp_path / "run"), "--no-progress")
    assert run.returncode == 0, run.stderr[-1000:]
    with h5py.File(tmp_path / "run" / "results.h5", "r") as f:
        t_ref, F_ref = f["t"][:], f["force"][:]
    # simulate_ssp records after each step at the step's start time: its row k is at t_ref[k]
    n = min(len(t), len(t_ref))
    after = t_ref[:n] >= 0.1
    error = np.abs(F[:n][after] - F_ref[:n][after]).max()
    print(f"\nfmpy simulate_ssp: max |F - F(vtim run)| after 0.1 s = {error:.1f} N "
          f"({100 * error / np.abs(F_ref).max():.3f} % of the peak)")
    assert error <= 0.005 * np.abs(F_ref).max()   # achieved 0.051 %: margin 10×


def test_export_maps_any_irregularity_and_the_contact_table(build, tmp_path):
    """A harmonic rail and a wheel radius from the scenario: the track FMU carries the
    irregularity's own values on its 1 cm grid, covering every wheelset from the start to the
    end of the run, and the system file sets the contact law's parameters."""
    import io
    import xml.etree.ElementTree as ET

    from orchestrator.excitation import harmonic

    build("car")
    scenario = tmp_path / "harmonic.toml"
    scenario.write_text('[run]\ndistance_m = 20.0\n[irregularity]\ntype = "harmonic"\namplitude_m = 1e-4\n'
                        'wavelength_m = 7.0\n[contact]\nwheel_radius_m = 0.46\n')
    done = vtim("export", "osp", str(scenario), "--dest", str(tmp_path / "osp"))
    assert done.returncode == 0, done.stderr
    with zipfile.ZipFile(tmp_path / "osp" / "track-contact.fmu") as fmu:
        data = np.load(io.BytesIO(fmu.read("resources/irregularity.npz")))
        x, r = data["x"], data["r"]
    np.testing.assert_allclose(np.diff(x), 0.01, rtol=1e-9)
    assert x[0] <= min(Car().wheelset_x(0.0)) - 30.0 and x[-1] >= 20.0 + 50.0
    np.testing.assert_array_equal(r, harmonic(1e-4, 7.0).at(x))
    ns = {"o": "http://opensimulationplatform.com/MSMI/OSPSystemStructure"}
    root = ET.parse(tmp_path / "osp" / "OspSystemStructure.xml").getroot()
    track = [s for s in root.find("o:Simulators", ns) if s.get("name") == "track"][0]
    start = {v.get("variable"): v[0].get("value") for v in track.find("o:InitialValues", ns)}
    assert float(start["wheel_radius"]) == 0.46


def test_export_refuses_bad_destinations(tmp_path):
    (tmp_path / "taken").mkdir()
    done = vtim("export", "osp", "--dest", str(tmp_path / "taken"))
    assert done.returncode == 2 and "exists already" in done.stderr and len(done.stderr.strip().splitlines()) == 1
    done = vtim("export", "ssp", "--dest", str(tmp_path / "system.zip"))
    assert done.returncode == 2 and "ends in .ssp" in done.stderr
    assert not (tmp_path / "system.zip").exists()


EXPORTED = """[run]
distance_m = 20.0
speed_kmh = 300
dt_s = 2e-4
x_start_m = 4.0
[vehicle]
parameters = { M_c = 32500.0, k_s = 0.85e6 }
[track]
parameters = { pad_stiffness = 6.5e7, subgrade_damping = 9.2e4 }
[contact]
wheel_radius_m = 0.45
[irregularity]
type = "harmonic"
amplitude_m = 1e-4
wavelength_m = 7.0
"""


def _variables(fmu) -> dict:
    from fmpy import read_model_description

    return {v.name: v for v in read_model_description(str(fmu), validate=False).modelVariables}


def _expected_connections(vehicle: dict, track: dict) -> set:
    """INTERFACE.md: each vehicle output goes to the track input of the same name, and each
    track output to the vehicle input of the same name; nothing else."""
    forward = {("vehicle", n, "track", n) for n, v in vehicle.items()
               if v.causality == "output" and n in track and track[n].causality == "input"}
    back = {("track", n, "vehicle", n) for n, v in track.items()
            if v.causality == "output" and n in vehicle and vehicle[n].causality == "input"}
    return forward | back


def _check_system(connections: list, start: dict, fmus: dict, scenario, n: int = 4) -> None:
    vehicle, track = _variables(fmus["vehicle"]), _variables(fmus["track"])
    assert len(connections) == len(set(connections))                      # each once
    assert set(connections) == _expected_connections(vehicle, track)
    assert n == sum(1 for name in vehicle if name.endswith(".force") and vehicle[name].causality == "input")
    inputs = {(b, vb) for _, _, b, vb in connections}
    for i in range(1, n + 1):                                            # nothing a wheelset needs is left open
        for signal in ("x", "z", "vz", "static_load", "az", *(f"compliance[{k}]" for k in range(1, n + 1))):
            if f"wheelset[{i}].{signal}" in vehicle and f"wheelset[{i}].{signal}" in track:
                assert ("track", f"wheelset[{i}].{signal}") in inputs, (i, signal)
        assert ("vehicle", f"wheelset[{i}].force") in inputs
    # every start value: a parameter of its FMU, with the scenario's value
    expected = {"vehicle": {"speed": scenario.vehicle_speed, "x_start": scenario.x_start_m,
                            **scenario.vehicle_parameters, "direct_feedthrough": True},
                "track": {**scenario.track_parameters, "wheel_radius": scenario.wheel_radius_m,
                          "irregularity_speed": scenario.irregularity_speed, "speed": scenario.vehicle_speed}}
    for name, values in expected.items():
        for variable, value in values.items():
            assert variable in start[name], (name, variable)
            assert start[name][variable] == pytest.approx(value, rel=1e-15, abs=0), (name, variable)
    variables = {"vehicle": vehicle, "track": track}
    for name, values in start.items():
        for variable in values:
            assert variables[name][variable].causality == "parameter", (name, variable)
    assert set(start["vehicle"]) == set(expected["vehicle"])
    assert set(start["track"]) - set(expected["track"]) <= {"law", "rail_head_radius", "youngs_modulus",
                                                              "poisson_ratio", "master_order"}  # the law's other fields
    assert start["track"]["master_order"] == "parallel"  # the master vtim export writes for (--master-order)


def _value(text: str):
    """A start value as written: true/false, a number, else the text."""
    if text in ("true", "false"):
        return text == "true"
    try:
        return float(text)
    except ValueError:
        return text


OSP = "http://opensimulationplatform.com/MSMI/OSPSystemStructure"


def _osp_system(folder):
    """(root, {simulator: FMU path}, {simulator: start values}, connections) of folder/OspSystemStructure.xml."""
    import xml.etree.ElementTree as ET

    ns = {"o": OSP}
    root = ET.parse(folder / "OspSystemStructure.xml").getroot()
    fmus, start = {}, {}
    for sim in root.find("o:Simulators", ns):
        fmus[sim.get("name")] = folder / sim.get("source")
        start[sim.get("name")] = {v.get("variable"): _value(v[0].get("value")) for v in sim.find("o:InitialValues", ns)}
    connections = [tuple(x for v in c.findall("o:Variable", ns) for x in (v.get("simulator"), v.get("name")))
                   for c in root.find("o:Connections", ns)]
    return root, fmus, start, connections


def test_export_connects_the_track_band_of_a_vehicle_with_full_matrices(build, tmp_path):
    """A 2-car train FMU with every compliance entry (8 × 8, built with compliance_reach 7), given
    as a file: the exported track with contact takes the default reach 3, so the system connects
    the 8 × 8 entries with |i − k| <= 3 and leaves the vehicle's others unconnected; every
    connection checked against the two FMUs' variables. A built-in train's build option
    compliance_reach is the track's too."""
    from orchestrator.scenario import from_toml

    def compliance(pairs):
        return {f"wheelset[{i}].compliance[{k}]" for i, k in pairs}

    every = {(i, k) for i in range(1, 9) for k in range(1, 9)}
    for name, vehicle, reach in (("file", f'model = "{build("train", n_cars=2, compliance_reach=7)}"', 3),
                                 ("built-in", 'model = "train"\nbuild = { n_cars = 2, compliance_reach = 1 }', 1)):
        path = tmp_path / f"{name}.toml"
        path.write_text(EXPORTED.replace("[vehicle]\n", f"[vehicle]\n{vehicle}\n"))
        done = vtim("export", "osp", str(path), "--dest", str(tmp_path / name))
        assert done.returncode == 0, done.stderr
        _, fmus, start, connections = _osp_system(tmp_path / name)
        _check_system(connections, start, fmus, from_toml(path), n=8)
        band = compliance((i, k) for i, k in every if abs(i - k) <= reach)
        assert {va for _, va, _, _ in connections if ".compliance[" in va} == band
        offered = {n for n, v in _variables(fmus["vehicle"]).items() if ".compliance[" in n and v.causality == "output"}
        assert offered == (compliance(every) if name == "file" else band)
        assert {n for n in _variables(fmus["track"]) if ".compliance[" in n} == band


def test_exported_systems_connect_every_signal_and_start_every_value_of_the_scenario(build, tmp_path):
    """The generated files checked in full, not for loading: every connection of the OSP and
    the SSP system against the two FMUs' own variables (name to name, each once, none missing),
    every start value against the scenario, the step size and the stop time."""
    import xml.etree.ElementTree as ET

    from orchestrator.scenario import from_toml

    build("car"), build("track")
    path = tmp_path / "exported.toml"
    path.write_text(EXPORTED)
    scenario = from_toml(path)
    assert vtim("export", "osp", str(path), "--dest", str(tmp_path / "osp")).returncode == 0
    assert vtim("export", "ssp", str(path), "--dest", str(tmp_path / "system.ssp")).returncode == 0

    root, fmus, start, connections = _osp_system(tmp_path / "osp")
    _check_system(connections, start, fmus, scenario)
    assert float(root.find(f"{{{OSP}}}BaseStepSize").text) == scenario.dt_s

    with zipfile.ZipFile(tmp_path / "system.ssp") as ssp:
        ssp.extractall(tmp_path / "ssp")
    s = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
         "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
         "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations"}
    root = ET.parse(tmp_path / "ssp" / "SystemStructure.ssd").getroot()
    fmus, start = {}, {}
    for comp in root.iter(f"{{{s['ssd']}}}Component"):
        fmus[comp.get("name")] = tmp_path / "ssp" / comp.get("source")
        start[comp.get("name")] = {p.get("name"): _value(p[0].get("value")) for p in comp.iter(f"{{{s['ssv']}}}Parameter")}
        connectors = {c.get("name"): c.get("kind") for c in comp.iter(f"{{{s['ssd']}}}Connector")}
        variables = _variables(fmus[comp.get("name")])
        assert all(variables[n].causality == kind for n, kind in connectors.items())
    connections = [(c.get("startElement"), c.get("startConnector"), c.get("endElement"), c.get("endConnector"))
                   for c in root.iter(f"{{{s['ssd']}}}Connection")]
    _check_system(connections, start, fmus, scenario)
    step = next(root.iter(f"{{{s['osp']}}}FixedStepAlgorithm")).get("baseStepSize")
    assert float(step) == scenario.dt_s
    stop = float(next(root.iter(f"{{{s['ssd']}}}DefaultExperiment")).get("stopTime"))
    assert stop == pytest.approx(scenario.steps * scenario.dt_s, rel=1e-12)
