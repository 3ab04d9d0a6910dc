"""The native FMUs (docs/native-fmus.md): C FMUs with no Python at run time, checked against
their pythonfmu twins.

Only native FMUs are loaded in this process (they hold no Python, so the interpreter-exit abort
of pythonfmu FMUs cannot happen); every run with a pythonfmu FMU goes through ``vtim run`` in a
subprocess. Skipped where no C compiler is found.
"""
from __future__ import annotations

import importlib.util
import json
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import h5py
import numpy as np
import pytest

from orchestrator.errors import BuildError, FmuError
from orchestrator.fmus import native_build
from orchestrator.fmus.build import ensure_built
from orchestrator.fmus.instance import FmuInstance

try:
    native_build.compiler()
except BuildError:
    pytest.skip("no C compiler: native FMUs cannot be built", allow_module_level=True)

ROOT = Path(__file__).resolve().parent.parent
MODELS = list(native_build.NATIVE)
VEHICLES = [name for name in MODELS if native_build.NATIVE[name].package == "fmu_vehicle"]
STEPS = 1000  # of the default scenario: 1,000 × 0.1 ms at 350 km/h
DT = 1e-4


@pytest.fixture(scope="module")
def native():
    return native_build.ensure_built_native


def _vtim(*args, cwd):
    return subprocess.run([sys.executable, "-m", "orchestrator.cli", *args], capture_output=True, text=True, cwd=cwd,
                          timeout=600)


@pytest.fixture(scope="module")
def default_runs(tmp_path_factory):
    """``vtim run`` of the default scenario over 1,000 steps: ``python`` (--fmus python),
    ``native-car`` (the native car with the pythonfmu track, given as a file) and ``native``
    (--fmus native: the native car and the native track)."""
    folder = tmp_path_factory.mktemp("native_runs")
    distance = STEPS * DT * 350 / 3.6
    (folder / "car.toml").write_text(f'[track]\nfmu = "{ensure_built("track", n_contacts=4)}"\n'
                                     f'[run]\ndistance_m = {distance!r}\n')
    runs = {}
    for label, args in (("python", ["--distance", repr(distance), "--fmus", "python"]),
                        ("native-car", ["car.toml", "--fmus", "native"]),
                        ("native", ["--distance", repr(distance), "--fmus", "native"])):
        done = _vtim("run", *args, "--no-progress", "--out", str(folder / label), cwd=folder)
        assert done.returncode == 0, done.stderr
        runs[label] = folder / label
    return runs


def _datasets(folder: Path) -> dict[str, np.ndarray]:
    with h5py.File(folder / "results.h5") as f:
        return {name: f[name][()] for name in f}


def _close(a: np.ndarray, b: np.ndarray, rel: float) -> bool:
    """Within ``rel`` of the largest magnitude (exact where both are zero); NaN where the other
    is NaN (a quantity the vehicle does not have, such as the moving loads' car body)."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if a.shape != b.shape or not np.array_equal(np.isnan(a), np.isnan(b)):
        return False
    a, b = a[~np.isnan(b)], b[~np.isnan(b)]
    scale = np.max(np.abs(b), initial=0.0)
    return bool(np.max(np.abs(a - b), initial=0.0) <= rel * scale)


# -- what the FMU holds -------------------------------------------------------------------------
@pytest.mark.parametrize("name", MODELS)
def test_native_fmu_holds_no_python(name, native, tmp_path):
    """A native FMU holds its description and one binary, no .py file; the binary does not link
    libpython (readelf -d lists what the loader needs)."""
    fmu = native(name)
    names = zipfile.ZipFile(fmu).namelist()
    assert not [n for n in names if n.endswith((".py", ".pyc"))]
    binary = f"binaries/linux64/{native_build.model_identifier(name)}.so"
    windows = [f"binaries/win64/{native_build.model_identifier(name)}.dll"] if native_build.cross_compilers() else []
    assert sorted(names) == sorted(["modelDescription.xml", binary, *windows])
    if shutil.which("readelf") is None:
        pytest.skip("readelf not found")
    zipfile.ZipFile(fmu).extract(binary, tmp_path)
    needed = subprocess.run(["readelf", "-d", str(tmp_path / binary)], capture_output=True, text=True, check=True).stdout
    assert "NEEDED" in needed and "libpython" not in needed


@pytest.mark.parametrize("name", MODELS)
def test_native_fmu_passes_the_fmi_checkers(name, native):
    """fmpy's validation and fmu-manipulation-toolbox's checker (schema and semantics)."""
    from fmpy.validation import validate_fmu

    fmu = native(name)
    assert validate_fmu(str(fmu)) == []
    fmutool = shutil.which("fmutool", path=str(Path(sys.executable).parent)) or shutil.which("fmutool")
    if fmutool is None:
        pytest.skip("fmu-manipulation-toolbox not installed (pip install fmu-manipulation-toolbox)")
    done = subprocess.run([fmutool, "-input", str(fmu), "-check"], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stdout + done.stderr
    assert "No semantic error" in done.stdout + done.stderr


def _variables(fmu: Path) -> list[dict]:
    root = ET.fromstring(zipfile.ZipFile(fmu).read("modelDescription.xml"))
    out = []
    for var in root.find("ModelVariables"):
        typed = next(iter(var))
        out.append({**var.attrib, "type": typed.tag, **{f"type.{k}": v for k, v in typed.attrib.items()}})
    return out


@pytest.mark.parametrize("name", MODELS)
def test_native_description_is_the_twins(name, native):
    """Every variable of the native FMU has its pythonfmu twin's name, value reference,
    causality, variability, initial, description and unit, and the same start value (the twin
    writes 16 digits)."""
    ours, twins = _variables(native(name)), _variables(ensure_built(name))
    assert len(ours) == len(twins)
    for a, b in zip(ours, twins):
        start_a, start_b = a.pop("type.start", None), b.pop("type.start", None)
        assert a == b
        if a["type"] == "Real" and start_b is not None:
            assert float(f"{float(start_a):.16g}") == float(start_b), a["name"]
        else:
            assert start_a == start_b, a["name"]


def test_a_drifted_variable_table_is_refused(native, tmp_path):
    """The build compares the compiled table with the twin's: a renamed variable is named."""
    fmu = native("car")
    zipfile.ZipFile(fmu).extract("binaries/linux64/vtim_car_native.so", tmp_path)
    table = native_build.variable_table(tmp_path / "binaries/linux64/vtim_car_native.so")
    twin = ET.fromstring(zipfile.ZipFile(ensure_built("car")).read("modelDescription.xml"))
    native_build.check_against_twin(table, twin, "car")
    table[3] = ("J_car",) + table[3][1:]
    with pytest.raises(BuildError, match=r"value reference 3: name 'J_car' vs 'J_c'"):
        native_build.check_against_twin(table, twin, "car")


# -- FMI behaviour ------------------------------------------------------------------------------
def _started(fmu: Path, name: str = "x", **parameters) -> FmuInstance:
    inst = FmuInstance(fmu, name)
    inst.initialize(**parameters)
    inst.exit_initialization()
    return inst


def _forces(inst: FmuInstance, k: int) -> np.ndarray:
    n = inst.get_value("n_wheelsets")
    loads = np.array([inst.get_value(f"wheelset[{i + 1}].static_load") for i in range(n)])
    return loads * (1.0 + 0.2 * np.sin(0.05 * k + np.arange(n)))


def _outputs(inst: FmuInstance):
    return inst.real_getter([v.name for v in inst.model_description.modelVariables if v.causality == "output"])


def _steps(inst: FmuInstance, first: int, count: int) -> np.ndarray:
    names = [f"wheelset[{i + 1}].force" for i in range(inst.get_value("n_wheelsets"))]
    set_forces, read = inst.real_setter(names), _outputs(inst)
    rows = []
    for k in range(first, first + count):
        assert inst.do_step(k * DT, DT)
        set_forces(_forces(inst, k))
        rows.append(read())
    return np.array(rows)


@pytest.mark.parametrize("name", VEHICLES)
def test_state_get_set_serialise_round_trip_bit_for_bit(name, native):
    """After a restored state (by fmi2SetFMUstate and through serialised bytes) the FMU
    repeats its steps bit for bit, and serialising again gives the same bytes."""
    with _started(native(name)) as inst:
        _steps(inst, 0, 20)
        state = inst.get_state()
        data = inst.serialized_state()
        first = _steps(inst, 20, 20)
        inst.set_state(state)
        again = _steps(inst, 20, 20)
        inst.restore_serialized(data)
        assert inst.serialized_state() == data
        restored = _steps(inst, 20, 20)
        inst.free_state(state)
    assert first.tobytes() == again.tobytes() == restored.tobytes()


def _last_error(inst: FmuInstance) -> str:
    return inst.errors()[-1].message


def test_bad_input_is_refused_with_a_message(native):
    """Wrong state, a bad parameter, a parameter after initialisation, an output set, a
    non-finite force, a foreign state: fmi2Error or fmi2Discard with a message naming it,
    never a crash; a refused step changes nothing."""
    fmu = native("car")
    inst = FmuInstance(fmu, "early")
    with pytest.raises(FmuError, match="fmi2DoStep is not allowed in instantiated"):
        inst._call("doStep", 0.0, DT)
    inst.free()

    inst = FmuInstance(fmu, "bad")
    inst.initialize(M_c=-1.0)
    with pytest.raises(FmuError, match=r"M_c = -1 kg is not allowed; it must be > 0"):
        inst.exit_initialization()
    inst.free()

    with _started(fmu, "late") as inst, _started(fmu, "twin") as twin:
        with pytest.raises(FmuError, match="k_p cannot be set: it is a parameter, settable only before"):
            inst.set_value("k_p", 1.0e6)
        with pytest.raises(FmuError):
            inst._call("setReal", [inst.vr("carbody.z")], [1.0])
        assert "carbody.z cannot be set: it is an output" in _last_error(inst)
        _steps(inst, 0, 5)
        _steps(twin, 0, 5)
        good = _forces(inst, 4)[1]
        inst.set_value("wheelset[2].force", float("nan"))
        assert not inst.do_step(5 * DT, DT)  # fmi2Discard
        assert "wheelset[2].force = nan N is not allowed; a finite force is required" in _last_error(inst)
        inst.set_value("wheelset[2].force", good)
        assert _steps(inst, 5, 3).tobytes() == _steps(twin, 5, 3).tobytes()  # the refused step changed nothing
        with pytest.raises(FmuError, match="not a serialised state of vtim_car_native"):
            inst.restore_serialized(b"\0" * 64)


# -- against the pythonfmu twin -----------------------------------------------------------------
def test_c_harness_runs_the_native_car_as_vtim_runs_the_pythonfmu_car(native, default_runs, tmp_path):
    """tests/native/harness.c, a C master without Python, dlopens the native car and steps it
    with the contact forces of ``vtim run`` (pythonfmu car and track, 1,000 steps of the default
    scenario): its wheelset displacements and car-body acceleration equal the run's within
    1e-12 relative. The harness itself links no libpython."""
    harness = _compile("harness.c", tmp_path / "harness")
    library, guid, vr = _unpacked(native("car"), tmp_path / "car")
    run = _datasets(default_runs["python"])
    force = run["force"]
    outputs = [f"wheelset[{i}].z" for i in range(1, 5)] + ["carbody.az"]
    lines = [f"real {vr['speed']} {350 / 3.6!r}", f"real {vr['x_start']} 0.0",
             f"run {DT!r} {len(force)} 4 {len(outputs)}",
             " ".join(vr[f"wheelset[{i}].force"] for i in range(1, 5)), " ".join(vr[n] for n in outputs)]
    lines += [" ".join(repr(float(f)) for f in row) for row in force]
    (tmp_path / "script.txt").write_text("\n".join(lines) + "\n")
    done = subprocess.run([str(harness), str(library), guid, str(tmp_path / "script.txt"),
                           str(tmp_path / "out.txt")], capture_output=True, text=True, timeout=60, env={})
    assert done.returncode == 0, done.stderr
    out = np.loadtxt(tmp_path / "out.txt")
    assert out.shape == (STEPS, 5)
    assert _close(out[:, :4], run["wheel_z"], 1e-12)
    assert _close(out[:, 4], run["carbody_az"], 1e-12)
    assert np.max(np.abs(run["carbody_az"])) > 0  # (the car moved: the comparison means something)


def _compile(source: str, target: Path, *includes: Path) -> Path:
    done = subprocess.run([*native_build.compiler(), "-O2", "-std=c99", f"-I{native_build.fmi_headers()}",
                           *(f"-I{i}" for i in includes), str(ROOT / "tests/native" / source), "-o", str(target),
                           "-ldl", "-lm"], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    if shutil.which("readelf"):
        assert "libpython" not in subprocess.run(["readelf", "-d", str(target)], capture_output=True, text=True).stdout
    return target


def _unpacked(fmu: Path, folder: Path) -> tuple[Path, str, dict[str, str]]:
    """(binary, GUID, value reference by name) of an FMU unzipped into ``folder``."""
    zipfile.ZipFile(fmu).extractall(folder)
    root = ET.fromstring((folder / "modelDescription.xml").read_bytes())
    library = folder / "binaries/linux64" / f"{root.find('CoSimulation').get('modelIdentifier')}.so"
    return library, root.get("guid"), {v.get("name"): v.get("valueReference") for v in root.find("ModelVariables")}


def test_c_master_couples_native_car_and_track_as_vtim_run(native, default_runs, tmp_path):
    """tests/native/couple.c, a C master without Python, dlopens the native car and the native
    track and solves the Hertz contact itself (fmu_track/contact_core.h), as vtim's feedthrough
    scheme does, over 1,000 steps of the default scenario (the irregularity under the wheels
    given per step). Its forces are those of ``vtim run --fmus native`` (achieved: the same bits)
    and within 1e-12 of ``vtim run --fmus python`` on the pythonfmu FMUs."""
    from fmu_vehicle.parameters import CarParams
    from orchestrator.run import profile_behind_m
    from orchestrator.scenario import Scenario, check_before_run

    master = _compile("couple.c", tmp_path / "couple", ROOT / "fmu_track")
    car, car_guid, cv = _unpacked(native("car"), tmp_path / "car")
    track, track_guid, tv = _unpacked(native("track"), tmp_path / "track")
    n = 4
    w = [f"wheelset[{i}]" for i in range(1, n + 1)]
    k = [f"contact[{i}]" for i in range(1, n + 1)]
    names = ([cv[f"{a}.x"] for a in w] + [cv[f"{a}.z"] for a in w]
             + [cv[f"{a}.compliance[{j}]"] for a in w for j in range(1, n + 1)] + [cv[f"{a}.force"] for a in w]
             + [cv[f"{a}.static_load"] for a in w] + [tv[f"{a}.x"] for a in k] + [tv[f"{a}.force"] for a in k]
             + [tv[f"{a}.z"] for a in k] + [tv[f"{a}.compliance[{j}]"] for a in k for j in range(1, n + 1)])
    run, native_run = _datasets(default_runs["python"]), _datasets(default_runs["native"])
    scenario = Scenario(distance_m=STEPS * DT * 350 / 3.6)
    hertz = scenario.hertz()
    x0 = 0.0 - np.array(CarParams().wheelset_offsets)
    r0 = check_before_run(scenario, behind_m=profile_behind_m(x0), rear_x=float(min(x0))).at(x0)
    delta0 = hertz.compression(np.full(n, CarParams().static_wheelset_load))
    lines = [" ".join(names), f"{hertz.coefficient!r} {DT!r} {STEPS} 1e-09 30",
             " ".join(repr(float(v)) for v in (*delta0, *r0))]
    lines += [" ".join(repr(float(v)) for v in row) for row in run["irregularity"]]
    (tmp_path / "script.txt").write_text("\n".join(lines) + "\n")
    done = subprocess.run([str(master), str(car), car_guid, str(track), track_guid, str(tmp_path / "script.txt"),
                           str(tmp_path / "forces.txt")], capture_output=True, text=True, timeout=120, env={})
    assert done.returncode == 0, done.stderr
    forces = np.loadtxt(tmp_path / "forces.txt")
    assert forces.shape == (STEPS, n)
    assert _close(forces, native_run["force"], 1e-12)
    assert _close(forces, run["force"], 1e-12)
    assert np.ptp(run["force"]) > 1e3  # (the irregularity drives the forces: the comparison means something)


def test_vtim_run_native_car_equals_python(default_runs):
    """``vtim run --fmus native`` with the native car and the pythonfmu track gives every
    dataset of results.h5 within 1e-12 relative of ``--fmus python`` (achieved: the same bits,
    as both cars run newmark_core.h and affine.h); summary.json's figures too."""
    python, ours = _datasets(default_runs["python"]), _datasets(default_runs["native-car"])
    assert python.keys() == ours.keys() and len(python["t"]) == STEPS
    for name in python:
        assert _close(ours[name], python[name], 1e-12), name
    summaries = [json.loads((default_runs[k] / "summary.json").read_text()) for k in ("python", "native-car")]
    for key in ("wheel_rail_force_max_N", "wheel_rail_force_min_N", "carbody_acceleration_max_m_s2"):
        assert summaries[1][key] == pytest.approx(summaries[0][key], rel=1e-12)


def test_vtim_run_all_native_equals_python(default_runs):
    """``vtim run --fmus native`` with the native car and the native track: the contact forces,
    the displacements, the rail's velocity and acceleration and the car body within 1e-12
    relative of ``--fmus python`` (the native track's set-up rounds as the Python one's and both
    step by track_core.h: docs/native-track.md)."""
    python, ours = _datasets(default_runs["python"]), _datasets(default_runs["native"])
    assert python.keys() == ours.keys()
    for name in python:
        assert _close(ours[name], python[name], 1e-12), name


MIXED_TRAIN = ('[vehicle.parameters]\ncoupler_k = 2.0e5\ncoupler_c = 2.0e4\n"car[2].M_c" = 36000.0\n'
               '"car[2].M_t" = 4800.0\n"car[2].J_t" = 4.2e3\n"car[2].k_p" = 2.8e6\n"car[3].c_s" = 1.2e5\n')
"""A train of three different cars (a motor car between trailers) joined by couplers (docs/trains.md)."""


@pytest.mark.parametrize("vehicle, contacts, parameters", [("train", 12, ""), ("train", 12, MIXED_TRAIN),
                                                           ("moving-loads", 4, "")],
                         ids=["train", "mixed-coupled-train", "moving-loads"])
def test_vtim_run_native_equals_python_for_the_other_vehicles(vehicle, contacts, parameters, tmp_path):
    """The train of 3 cars (identical and uncoupled; different cars with couplers, banded
    compliance of reach 3) and the moving loads (diagonal compliance), native, on the pythonfmu
    track: as the car, over 300 steps."""
    track = ensure_built("track", n_contacts=contacts)
    (tmp_path / "s.toml").write_text(f'[vehicle]\nmodel = "{vehicle}"\n{parameters}[track]\nfmu = "{track}"\n'
                                     f'[run]\ndistance_m = {300 * DT * 350 / 3.6!r}\n[output]\nplots = false\n')
    results = {}
    for kind in ("python", "native"):
        done = _vtim("run", "s.toml", "--fmus", kind, "--no-progress", "--out", kind, cwd=tmp_path)
        assert done.returncode == 0, done.stderr
        results[kind] = _datasets(tmp_path / kind)
    for name in results["python"]:
        assert _close(results["native"][name], results["python"][name], 1e-12), name
    if parameters:  # (the cars' own parameters and the couplers act: the comparison means something)
        (tmp_path / "plain.toml").write_text((tmp_path / "s.toml").read_text().replace(parameters, ""))
        done = _vtim("run", "plain.toml", "--fmus", "native", "--no-progress", "--out", "plain", cwd=tmp_path)
        assert done.returncode == 0, done.stderr
        plain = _datasets(tmp_path / "plain")
        assert not _close(results["native"]["force"], plain["force"], 1e-6)


_TWINS = """
import os, sys
import numpy as np
from orchestrator.fmus.build import ensure_built
from orchestrator.fmus.instance import FmuInstance
from orchestrator.fmus.native_build import ensure_built_native
options, parameters = dict(n_cars=3, compliance_reach=int(sys.argv[2])), eval(sys.argv[3])
runs = []
for path in (ensure_built("train", **options), ensure_built_native("train", **options)):
    with FmuInstance(path, "train") as inst:
        outputs = [v.name for v in inst.model_description.modelVariables if v.causality == "output"]
        inst.initialize(**parameters)
        inst.exit_initialization()
        write, read = inst.real_setter([f"wheelset[{i}].force" for i in range(1, 13)]), inst.real_getter(outputs)
        rows = [read()]
        for k in range(300):
            assert inst.do_step(k * 1e-4, 1e-4)
            write(1.1e5 * (1 + 0.1 * np.sin(0.05 * k + np.arange(12))))
            rows.append(read())
        runs.append(np.array(rows))
np.save(sys.argv[1], np.array(runs))
sys.stdout.flush()
os._exit(0)
"""


@pytest.mark.parametrize("reach", [3, 1])
def test_native_train_of_different_coupled_cars_equals_its_twin_output_by_output(reach, tmp_path):
    """The native train and the pythonfmu train (3 cars, car 2 a heavier motor car, car 3 with
    stiffer secondary damping, couplers; compliance_reach 3 and 1): every output (wheelset z,
    vz, az, static loads, the banded compliance, car bodies, bogies) at the start and over 300
    steps with forces varying per wheelset within 1e-12 of the output's peak (in a subprocess:
    the pythonfmu FMU runs numpy)."""
    parameters = {"coupler_k": 2.0e5, "coupler_c": 2.0e4, "car[2].M_c": 36000.0, "car[2].M_t": 4800.0,
                  "car[2].J_t": 4.2e3, "car[2].k_p": 2.8e6, "car[3].c_s": 1.2e5}
    done = subprocess.run([sys.executable, "-c", _TWINS, str(tmp_path / "runs.npy"), str(reach), repr(parameters)],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    python, ours = np.load(tmp_path / "runs.npy")
    band = 12 * (2 * reach + 1) - reach * (reach + 1)  # compliance entries |i - k| <= reach
    assert python.shape[1] == 24 + band + 36 + 24  # x, z, the band, vz, az, static loads, car bodies and bogies
    peak = np.maximum(np.max(np.abs(python), axis=0), 1e-300)
    assert np.max(np.abs(ours - python) / peak) <= 1e-12
    static = python[0, 48 + band:60 + band]  # (the comparison means something: car 2's own masses act, and it moves)
    assert static[4] > static[0] == static[8] and np.ptp(python[:, 12:24]) > 1e-6


def test_native_track_state_round_trips_bit_for_bit(native):
    """The native track (its window on the heap): get/set/serialise state, across CCM shifts."""
    with FmuInstance(native("track"), "track") as inst:
        x0 = -np.array([0.0, 2.5, 17.5, 20.0])
        xs = [f"contact[{j}].x" for j in range(1, 5)]
        inst.initialize(**dict(zip(xs, x0.tolist())), **{f"contact[{j}].force": 1.1e5 for j in range(1, 5)})
        inst.exit_initialization()
        write = inst.real_setter(xs + [f"contact[{j}].force" for j in range(1, 5)])
        read = _outputs(inst)

        def steps(first, count):
            rows = []
            for k in range(first, first + count):
                assert inst.do_step(k * 1e-3, 1e-3)
                write(np.concatenate([x0 + 97.2 * (k + 1) * 1e-3, 1.1e5 * (1 + 0.1 * np.sin(0.3 * k + np.arange(4)))]))
                rows.append(read())
            return np.array(rows)

        steps(0, 30)
        start = inst.get_value("window_start")
        data = inst.serialized_state()
        first = steps(30, 80)  # 7.8 m: past a shift of the 6.5 m cycle
        inst.restore_serialized(data)
        again = steps(30, 80)
        assert inst.get_value("window_start") > start  # (the window shifted)
    assert first.tobytes() == again.tobytes()


@pytest.mark.parametrize("fmi", [2, 3])
def test_native_track_reads_of_some_outputs_equal_reads_of_all(fmi):
    """The native track calculates its outputs in blocks (rail z, vz, az and window_start; slab
    and CSL z; the compliance band), each at the first read of one of them after a step or a set.
    One instance reads everything after every change; its twin reads a different part each step,
    between two sets of the forces: every value it reads is the same bits as the first's."""
    m = 8
    fmu, fmu2 = (native_build.ensure_built_native("track", v, n_contacts=m, compliance_reach=2) for v in (fmi, 2))
    with zipfile.ZipFile(fmu2) as z:  # (the scalars' names, as FmuInstance addresses FMI 3.0 arrays too)
        names = [v.get("name") for v in ET.fromstring(z.read("modelDescription.xml")).iter("ScalarVariable")]
    outputs = [name for name in names if name.startswith("contact[") and not name.endswith((".x", ".force"))]
    outputs.append("window_start")
    parts = [[n for n in outputs if n.endswith((".z", ".vz", ".az"))], [n for n in outputs if n.endswith("slab_z")],
             [n for n in outputs if "compliance" in n], [n for n in outputs if n.endswith("csl_z")] + ["window_start"]]
    assert sum(map(len, parts)) == len(outputs) and len(parts[2]) == m * 5 - 6  # (the band of reach 2)
    x0 = -2.5 * np.arange(m)
    xs, fs = [f"contact[{j}].x" for j in range(1, m + 1)], [f"contact[{j}].force" for j in range(1, m + 1)]
    with FmuInstance(fmu, "all") as full, FmuInstance(fmu, "parts") as part:
        for inst in (full, part):
            inst.initialize(**dict(zip(xs, x0.tolist())), **dict.fromkeys(fs, 1.1e5))
            inst.exit_initialization()
        write = {inst: inst.real_setter(xs + fs) for inst in (full, part)}
        force = {inst: inst.real_setter(fs) for inst in (full, part)}
        read_all = {inst: inst.real_getter(outputs) for inst in (full, part)}
        read_part = [part.real_getter(p) for p in parts]
        index = [[outputs.index(n) for n in p] for p in parts]
        start = full.get_value("window_start")
        for k in range(80):  # 7.8 m: past a shift of the 6.5 m cycle's window
            inputs = np.concatenate([x0 + 97.2 * (k + 1) * 1e-3, 1.1e5 * (1 + 0.1 * np.sin(0.3 * k + np.arange(m)))])
            for inst in (full, part):
                assert inst.do_step(k * 1e-3, 1e-3)
                write[inst](inputs)
            reference = read_all[full]()
            for q in (k % 4, (k + 1) % 4):  # two parts, then new forces, then everything
                assert read_part[q]().tobytes() == reference[index[q]].tobytes(), (k, q)
            new = inputs[m:] * (1 + 0.05 * np.cos(k + np.arange(m)))
            for inst in (full, part):
                force[inst](new)
            assert read_part[k % 4]().tobytes() == read_all[full]()[index[k % 4]].tobytes(), k
            assert read_all[part]().tobytes() == read_all[full]().tobytes(), k
            assert np.ptp(reference[index[1]]) > 0 and np.any(reference[index[2]] != 0)  # (a loaded, moving track)
        assert full.get_value("window_start") > start


_BIG_TRAIN = """
import os, sys
from orchestrator.fmus.instance import FmuInstance
from orchestrator.fmus.native_build import ensure_built_native
for fmi in (2, 3):
    with FmuInstance(ensure_built_native("train", fmi, n_cars=16, compliance_reach=3), "train") as inst:
        inst.initialize()
        inst.exit_initialization()
        assert inst.do_step(0.0, 1e-4)
        print(fmi, inst.get_value("wheelset[64].z"))
sys.stdout.flush()
os._exit(0)
"""


def test_native_train_of_16_cars_instantiates_on_an_8_mb_stack():
    """A 16-car train's instance holds megabytes (its step operators in ModelData): fmi2Instantiate
    and fmi3InstantiateCoSimulation make it on the heap only. (A copy of it on the stack overflowed
    the 8 MB default stack: SIGSEGV.)"""
    import resource

    def stack_8_mb():
        resource.setrlimit(resource.RLIMIT_STACK, (8 << 20, resource.getrlimit(resource.RLIMIT_STACK)[1]))

    done = subprocess.run([sys.executable, "-c", _BIG_TRAIN], capture_output=True, text=True, preexec_fn=stack_8_mb)
    assert done.returncode == 0, (done.returncode, done.stderr[-800:])
    assert [line.split()[0] for line in done.stdout.split("\n") if line] == ["2", "3"]


_LIBCOSIM = """
import os, sys, json
import numpy as np
from orchestrator.export import libcosim_run
r = libcosim_run(sys.argv[1], 300, "track", ("wheelset[1].force", "wheelset[4].force", "contact[1].z"))
np.save(sys.argv[2], np.array([r[k] for k in ("wheelset[1].force", "wheelset[4].force", "contact[1].z")]))
sys.stdout.flush()
os._exit(0)
"""


def test_exported_native_system_runs_in_libcosim_as_the_pythonfmu_one(tmp_path):
    """``vtim export osp --native`` (the native car and the native track with contact, its
    irregularity bundled as resources/irregularity.bin) runs in libcosim and gives the forces
    and rail displacements of the pythonfmu system within 1e-12 relative."""
    pytest.importorskip("libcosimpy")
    results = []
    for flags in ([], ["--native"]):
        dest = tmp_path / ("native" if flags else "python")
        done = _vtim("export", "osp", *flags, "--dest", str(dest), cwd=tmp_path)
        assert done.returncode == 0, done.stderr
        if flags:
            dll = bool(native_build.cross_compilers())  # (where mingw-w64 is installed: the Windows DLL too)
            assert zipfile.ZipFile(dest / "vehicle-car.fmu").namelist() == [
                "modelDescription.xml", "binaries/linux64/vtim_car_native.so"] + ["binaries/win64/vtim_car_native.dll"] * dll
            assert sorted(zipfile.ZipFile(dest / "track-contact.fmu").namelist()) == [
                "binaries/linux64/vtim_track_contact_native.so"] + ["binaries/win64/vtim_track_contact_native.dll"] * dll + [
                "modelDescription.xml", "resources/irregularity.bin"]
        done = subprocess.run([sys.executable, "-c", _LIBCOSIM, str(dest / "OspSystemStructure.xml"),
                               str(dest / "out.npy")], capture_output=True, text=True, timeout=300)
        assert done.returncode == 0, done.stderr
        results.append(np.load(dest / "out.npy"))
    for python, ours in zip(*results):
        assert _close(ours, python, 1e-12)


@pytest.mark.parametrize("args, message", [
    (["run", "s.toml"], 'vtim: error: run.fmus = "java" is not allowed: choose one of python, native'),
    (["build", "--native", "tram", "--dest", "out"],
     "vtim: error: unknown FMU 'tram'; the native FMUs are track, track-contact, car, train, moving-loads"),
])
def test_bad_choice_of_kind_is_one_line_and_exit_2(args, message, tmp_path):
    """A kind that does not exist, or a native FMU that does not exist: exit 2, one line,
    nothing written."""
    (tmp_path / "s.toml").write_text('[run]\nfmus = "java"\n')
    done = _vtim(*args, cwd=tmp_path)
    assert done.returncode == 2
    assert done.stderr.strip() == message
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.toml"]


def test_exported_native_system_runs_in_ecos_without_python(tmp_path):
    """``ecos simulate`` (the command line of the ecospy wheel, a C++ program) runs the exported
    native SSP with no Python preloaded, applying its parameter set ``scenario`` (the native FMUs'
    own start values are their binaries' defaults: the track with contact's ``speed`` among them
    is the scenario's only in the set). The force of wheelset 1 from the first step, of the peak
    of ``vtim run --fmus native``: within 2e-3 over the first 1 ms (achieved 1.6e-4, margin 13×),
    1e-4 (the issue's 0.01 %) over 1-10 ms (achieved 6.9e-6, margin 15×) and 1e-5 after (achieved
    7.3e-7, margin 14×; 1.0e-7 after 0.1 s)."""
    spec = importlib.util.find_spec("ecospy")
    if spec is None:
        pytest.skip("ecospy not installed (pip install ecospy tbb)")
    binary = Path(spec.origin).parent / "binaries" / "ecos"
    lib = Path(sys.prefix) / "lib"
    if not binary.exists() or not list(lib.glob("libtbb.so.12*")):
        pytest.skip("ecos binary or libtbb.so.12 missing (pip install tbb)")
    ecos = tmp_path / "ecos"
    shutil.copyfile(binary, ecos)
    ecos.chmod(0o755)  # (the wheel ships it without the execute bit)
    steps = 2000
    done = _vtim("export", "ssp", "--native", "--dest", "sys.ssp", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    done = subprocess.run([str(ecos), "simulate", "--path", "sys.ssp", "--stepSize", "0.0001", "--stopTime",
                           str(steps * DT), "--parameterSet", "scenario", "-l", "warn"],
                          capture_output=True, text=True, cwd=tmp_path, timeout=300,
                          env={"LD_LIBRARY_PATH": str(lib), "PATH": "/usr/bin:/bin"})
    assert done.returncode == 0, done.stdout + done.stderr
    head, *rows = (line.split(",") for line in (tmp_path / "sys.csv").read_text().splitlines())
    column = [h.strip() for h in head].index("track::wheelset[1].force[REAL]")
    t_e, f_e = np.array([[float(r[1]), float(r[column])] for r in rows]).T
    done = _vtim("run", "--distance", repr(steps * DT * 350 / 3.6), "--fmus", "native", "--no-progress",
                 "--out", "run", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    run = _datasets(tmp_path / "run")
    t, force = run["t"], run["force"][:, 0]
    error = np.abs(np.interp(t, t_e, f_e) - force) / np.max(np.abs(force))
    for lo, hi, tolerance in ((0.0, 0.001, 2e-3), (0.001, 0.01, 1e-4), (0.01, 1.0, 1e-5)):
        assert error[(t >= lo) & (t < hi)].max() <= tolerance, (lo, hi)
