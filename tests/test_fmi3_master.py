"""vtim's own master on FMI 3.0 FMUs (orchestrator/fmus/instance.py, ``Fmu3Instance``; issue 24).

The master asks for INTERFACE.md's scalar names; vtim's native FMI 3.0 FMUs hold most of them as
arrays. The references are the FMI 2.0 twins, built from the same C model: the names an FMI 3.0
FMU offers are its twin's, and a run on FMI 3.0 FMUs writes the results.h5 of the run on the FMI
2.0 ones. The native FMUs hold no Python, so the instance tests run in this process; the runs are
``vtim run`` subprocesses. Skipped where no C compiler is found.
"""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest
from fmpy import read_model_description

from orchestrator.errors import BuildError, FmuError
from orchestrator.fmus import native_build
from orchestrator.fmus.instance import Fmu3Instance, FmuInstance, interface_variables
from orchestrator.interface import wheelset_names
from orchestrator.run import track_options
from orchestrator.scenario import Scenario

try:
    native_build.compiler()
except BuildError:
    pytest.skip("no C compiler: native FMUs cannot be built", allow_module_level=True)

STEPS = 1000  # of the default scenario: 1,000 × 0.1 ms at 350 km/h
DT = 1e-4
DISTANCE = STEPS * DT * 350 / 3.6  # m


def _vtim(*args, cwd):
    return subprocess.run([sys.executable, "-m", "orchestrator.cli", *args], capture_output=True, text=True, cwd=cwd,
                          timeout=600)


def _datasets(folder: Path) -> dict[str, np.ndarray]:
    with h5py.File(folder / "results.h5") as f:
        return {name: f[name][()] for name in f}


def _close(a: np.ndarray, b: np.ndarray, rel: float) -> bool:
    """Within ``rel`` of the largest magnitude of ``b``, NaN where ``b`` is NaN."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    if a.shape != b.shape or not np.array_equal(np.isnan(a), np.isnan(b)):
        return False
    a, b = a[~np.isnan(b)], b[~np.isnan(b)]
    return bool(np.max(np.abs(a - b), initial=0.0) <= rel * np.max(np.abs(b), initial=0.0))


@pytest.mark.parametrize("name", list(native_build.NATIVE))
def test_fmi3_names_are_the_fmi2_twins(name):
    """Every FMI 3.0 native FMU offers the master exactly its FMI 2.0 twin's names, with the same
    FMI 2.0 type, causality, unit and start value, element by element of its arrays."""
    fmi2, fmi3 = (interface_variables(read_model_description(str(native_build.ensure_built_native(name, fmi)),
                                                             validate=False)) for fmi in (2, 3))
    assert list(fmi3) and set(fmi3) == set(fmi2)
    assert any(v.variable.dimensions for v in fmi3.values())  # (arrays there: the mapping is used)
    for key, twin in fmi2.items():
        ours = fmi3[key]
        assert (ours.type, ours.causality, ours.unit) == (twin.type, twin.causality, twin.unit), key
        if twin.start is not None and twin.type in ("Real", "Integer"):
            assert float(ours.start) == float(twin.start), key


def _started(fmu: Path, label: str, **parameters) -> FmuInstance:
    inst = FmuInstance(fmu, label)
    n = 4
    inst.initialize(speed=350 / 3.6, x_start=0.0, **parameters)
    inst.real_setter(wheelset_names("wheelset", n, "force"))([7.0e4] * n)
    inst.exit_initialization()
    return inst


def _run(inst: FmuInstance, k0: int, count: int) -> np.ndarray:
    """``count`` steps from step ``k0`` under varying forces; the wheelset heights after each."""
    read, z = inst.real_reader(wheelset_names("wheelset", 4, "z"))
    write, force = inst.real_writer(wheelset_names("wheelset", 4, "force"))
    step, out = inst.stepper(DT), []
    for k in range(k0, k0 + count):
        force[:] = 7.0e4 + 1.0e3 * np.sin(0.01 * k + np.arange(4))
        write()
        assert step(k * DT)
        read()
        out.append(z.copy())
    return np.array(out)


def test_fmi3_instance_steps_as_its_fmi2_twin_and_restores_its_state():
    """The FMI 3.0 car under Fmu3Instance: 200 steps give the FMI 2.0 car's wheelset heights bit
    for bit; a serialised state restored repeats the steps after it bit for bit."""
    fmu2, fmu3 = (native_build.ensure_built_native("car", fmi) for fmi in (2, 3))
    with _started(fmu2, "fmi2") as two, _started(fmu3, "fmi3") as three:
        assert type(three) is Fmu3Instance and type(two) is FmuInstance
        assert _run(three, 0, 200).tobytes() == _run(two, 0, 200).tobytes()
        saved = three.serialized_state()
        after = _run(three, 200, 50)
        assert np.ptp(after) > 0
        three.restore_serialized(saved)
        assert _run(three, 200, 50).tobytes() == after.tobytes()


def test_fmi3_elements_read_and_set_one_by_one():
    """A read of some elements of an array picks them (the compliance's diagonal); a write of some
    sets them and keeps the others (one contact force of four); a parameter element sets only its
    own (the train's car[2].M_c)."""
    fmu = native_build.ensure_built_native("track", 3)
    with FmuInstance(fmu, "track") as track:
        track.initialize()
        track.real_setter(wheelset_names("contact", 4, "x"))([20.0, 17.5, 2.5, 0.0])
        track.real_setter(wheelset_names("contact", 4, "force"))([1.0, 2.0, 3.0, 4.0])
        track.real_setter(["contact[3].force"])([30.0])
        assert track.real_getter(wheelset_names("contact", 4, "force"))().tolist() == [1.0, 2.0, 30.0, 4.0]
        track.exit_initialization()
        assert track.do_step(0.0, DT)
        full = track.real_getter([f"contact[{j}].compliance[{k}]" for j in range(1, 5) for k in range(1, 5)])()
        diagonal = track.real_getter([f"contact[{j}].compliance[{j}]" for j in range(1, 5)])()
        assert diagonal.tolist() == full.reshape(4, 4).diagonal().tolist() and np.all(diagonal > 0)
    with FmuInstance(native_build.ensure_built_native("train", 3), "train") as train:
        before = [train.get_value(f"car[{c}].M_c") for c in (1, 2, 3)]
        train.initialize(speed=1.0, x_start=0.0, **{"car[2].M_c": 4.0e4})
        assert [train.get_value(f"car[{c}].M_c") for c in (1, 2, 3)] == [before[0], 4.0e4, before[2]]


def test_fmi3_refusals_name_the_variable_and_quote_the_fmu():
    """Unknown names and outputs are refused by name; the FMU's own message (a bad parameter at
    initialisation) reaches the error through FMI 3.0 logging."""
    fmu = native_build.ensure_built_native("car", 3)
    with FmuInstance(fmu, "bad") as inst:
        with pytest.raises(FmuError, match=r"bad.parameters.wheelset\[9\].z = 1.0 is not allowed: car.fmu has no"):
            inst.set_value("wheelset[9].z", 1.0)
        with pytest.raises(FmuError, match=r"wheelset\[2\].z is a output of car.fmu, not a parameter"):
            inst.set_value("wheelset[2].z", 1.0)
        inst.initialize(M_c=-1.0)
        with pytest.raises(FmuError, match=r"M_c = -1 kg is not allowed; it must be > 0"):
            inst.exit_initialization()


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    """``vtim run --fmus native`` over 1,000 steps with FMI 2.0 and 3.0: the default scenario
    (``car-2``, ``car-3``), a 3-car train (``train-2``, ``train-3``), and the FMI 3.0 car and track
    given as files (``files-3``: run as FMUs of their own, not as built-in ones); and 200 steps
    of rollback coupling, which gets and sets both FMUs' states every step (``rollback-2``,
    ``rollback-3``)."""
    folder = tmp_path_factory.mktemp("fmi3_runs")
    car, track = native_build.ensure_built_native("car", 3), native_build.ensure_built_native(
        "track", 3, **track_options(Scenario()))
    (folder / "files.toml").write_text(f'[vehicle]\nmodel = "{car}"\n[track]\nfmu = "{track}"\n'
                                       f'[run]\ndistance_m = {DISTANCE!r}\n[output]\nplots = false\n')
    out = {}
    train, rollback = ["--set", 'vehicle.model="train"'], ["--coupling", "rollback"]
    for label, distance, args in (("car-2", DISTANCE, []), ("car-3", DISTANCE, ["--fmi", "3"]),
                                  ("train-2", DISTANCE, train), ("train-3", DISTANCE, [*train, "--fmi", "3"]),
                                  ("rollback-2", DISTANCE / 5, rollback),
                                  ("rollback-3", DISTANCE / 5, [*rollback, "--fmi", "3"])):
        done = _vtim("run", "--distance", repr(distance), "--fmus", "native", *args, "--set", "output.plots=false",
                     "--no-progress",
                     "--out", str(folder / label), cwd=folder)
        assert done.returncode == 0, done.stderr
        out[label] = folder / label
    done = _vtim("run", "files.toml", "--no-progress", "--out", str(folder / "files-3"), cwd=folder)
    assert done.returncode == 0, done.stderr
    out["files-3"] = folder / "files-3"
    return out


@pytest.mark.parametrize("fmi3, fmi2, steps", [("car-3", "car-2", STEPS), ("train-3", "train-2", STEPS),
                                               ("files-3", "car-2", STEPS), ("rollback-3", "rollback-2", STEPS // 5)])
def test_vtim_run_on_fmi3_equals_fmi2(runs, fmi3, fmi2, steps):
    """Every dataset of results.h5 of the FMI 3.0 run is within 1e-12 relative of the FMI 2.0
    run's (achieved: the same bits; the same C model behind both FMI layers)."""
    ours, twin = _datasets(runs[fmi3]), _datasets(runs[fmi2])
    assert ours.keys() == twin.keys() and len(twin["t"]) == steps
    assert np.ptp(twin["force"]) > 1e3  # (the irregularity drives the forces: the comparison means something)
    for name in twin:
        assert _close(ours[name], twin[name], 1e-12), name


def test_train_run_mixes_arrays_and_scalars(runs):
    """The 3-car train's banded compliance stays scalars in FMI 3.0 (docs/native-fmus.md) beside
    its arrays: the run above covered both kinds of variable."""
    md = read_model_description(str(native_build.ensure_built_native("train", 3)), validate=False)
    names = {v.name for v in md.modelVariables}
    assert "wheelset.z" in names and "wheelset[1].compliance[1]" in names
    assert _datasets(runs["train-3"])["force"].shape == (STEPS, 12)


@pytest.mark.parametrize("args, message", [
    (["--fmi", "3"], 'run.fmi = 3 is not allowed with run.fmus = "python": the pythonfmu FMUs are FMI 2.0'),
    (["--fmus", "native", "--set", "run.fmi=4"], "run.fmi = 4 is not allowed: must be 2 or 3"),
])
def test_bad_fmi_is_refused_in_one_line(tmp_path, args, message):
    done = _vtim("run", *args, "--out", str(tmp_path / "out"), cwd=tmp_path)
    assert done.returncode == 2 and done.stderr.count("\n") == 1 and message in done.stderr, done.stderr
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("fmt, dest, why", [
    ("osp", "system", "libcosim, the OSP engine, loads FMI 1.0 and 2.0 FMUs only"),
    ("ssp", "system.ssp", "an SSP 1.0 system has no FMI 3.0 types and no array connectors"),
    ("fmu", "system.fmu", "the container vtim writes is FMI 2.0"),
])
def test_export_of_fmi3_is_refused_with_the_reason(tmp_path, fmt, dest, why):
    """``vtim export osp|ssp|fmu --native --fmi 3``: exit 2, one line that says why, nothing written
    (the evidence: docs/native-fmus.md and the test below)."""
    done = _vtim("export", fmt, "--native", "--fmi", "3", "--dest", dest, cwd=tmp_path)
    assert done.returncode == 2 and done.stderr.count("\n") == 1 and why in done.stderr, done.stderr
    assert list(tmp_path.iterdir()) == []


LIBCOSIM_LOADS = """
import os, sys
from libcosimpy.CosimExecution import CosimExecution
from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
log_output_level(CosimLogLevel.ERROR)
try:
    CosimExecution.from_osp_config_file(sys.argv[1])
    print("loaded")
except Exception as exc:
    print(exc)
sys.stdout.flush()
os._exit(0)
"""


def test_libcosim_refuses_fmi3_fmus(tmp_path):
    """The evidence for refusing ``export osp --fmi 3``: libcosim does not load the FMI 3.0 car,
    and it does load its FMI 2.0 twin from the same system file (once it loads FMI 3.0, this
    fails: then write OSP systems of FMI 3.0 FMUs)."""
    pytest.importorskip("libcosimpy")
    said = {}
    for fmi in (2, 3):
        folder = tmp_path / f"fmi{fmi}"
        folder.mkdir()
        (folder / "car.fmu").write_bytes(native_build.ensure_built_native("car", fmi).read_bytes())
        (folder / "OspSystemStructure.xml").write_text(
            '<?xml version="1.0" encoding="UTF-8"?>\n<OspSystemStructure xmlns="http://opensimulationplatform.com/'
            'MSMI/OSPSystemStructure" version="0.1"><BaseStepSize>0.0001</BaseStepSize><Algorithm>fixedStep'
            '</Algorithm><Simulators><Simulator name="vehicle" source="car.fmu"/></Simulators></OspSystemStructure>\n')
        done = subprocess.run([sys.executable, "-c", LIBCOSIM_LOADS, str(folder / "OspSystemStructure.xml")],
                              capture_output=True, text=True, timeout=120)
        said[fmi] = done.stdout.strip()
    assert said[2] == "loaded" and "Unsupported FMI version" in said[3], said


def test_element_names_follow_the_grouping_of_fmi3_c():
    """The naming rule, inverse of fmi3.c's grouping: the first index after the first part of the
    name, the second at its end, from 1, row-major; a scalar keeps its name; a 3-D array is
    refused by name."""
    from orchestrator.fmus.instance import element_names

    assert element_names("wheelset.z", (2,)) == ["wheelset[1].z", "wheelset[2].z"]
    assert element_names("car.M_c", (3,))[2] == "car[3].M_c"
    assert element_names("contact.compliance", (2, 3)) == [
        f"contact[{j}].compliance[{k}]" for j in (1, 2) for k in (1, 2, 3)]
    assert element_names("speed", ()) == ["speed"]
    with pytest.raises(FmuError, match="array variable 'a.b' has 3 dimensions"):
        element_names("a.b", (2, 2, 2))
