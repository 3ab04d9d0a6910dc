"""The native FMUs' FMI 3.0 variants (orchestrator/fmus/native/fmi3.c, docs/native-fmus.md):
checked by fmpy's validation and against their FMI 2.0 twins built from the same C source.

Both kinds are native (no Python inside), so they run in this process: fmpy's FMU2Slave drives
the FMI 2.0 FMU, its FMU3Slave the FMI 3.0 one, step by step with the same inputs. Skipped
where no C compiler is found.
"""
from __future__ import annotations

import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave
from fmpy.fmi3 import FMU3Slave
from fmpy.validation import validate_fmu

from orchestrator.errors import BuildError
from orchestrator.fmus import native_build

try:
    native_build.compiler()
except BuildError:
    pytest.skip("no C compiler: native FMUs cannot be built", allow_module_level=True)

STEPS = 1000  # of the default scenario: 1,000 × 0.1 ms at 350 km/h
DT = 1e-4
SPEED = 350 / 3.6  # m/s
OFFSETS = np.array([0.0, 2.5, 17.5, 20.0])  # m: the car's wheelsets behind the first (CarParams)
COMPARED = ["track", "track-contact", "car", "train"]


class Twin:
    """One native FMU of FMI version 2 or 3 under fmpy, with values by FMI 3.0 name: an array's
    values row-major (for FMI 2.0: its scalars, from the FMI 3.0 binary's grouping table)."""

    def __init__(self, fmu: Path, fmi: int, groups: dict[str, list[str]], messages: list[str]):
        self.md = read_model_description(str(fmu))
        self.groups = groups
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        cls = FMU2Slave if fmi == 2 else FMU3Slave
        token = self.md.guid if fmi == 2 else self.md.instantiationToken
        self.fmu = cls(guid=token, unzipDirectory=extract(str(fmu)), modelIdentifier=self.md.coSimulation.modelIdentifier,
                       instanceName=f"fmi{fmi}")
        self.fmi = fmi
        if fmi == 2:
            self.fmu.instantiate(loggingOn=True, callbacks=None)
            self.fmu.setupExperiment(startTime=0.0)
        else:
            self.fmu.instantiate(loggingOn=True, logMessage=lambda env, status, category, message: messages.append(
                message.decode()))
        self.fmu.enterInitializationMode()

    def _vrs(self, name: str) -> list[int]:
        return [self.vr[n] for n in self.groups[name]] if self.fmi == 2 else [self.vr[name]]

    def set(self, name: str, values) -> None:
        values = np.atleast_1d(np.asarray(values, dtype=float)).ravel().tolist()
        (self.fmu.setReal if self.fmi == 2 else self.fmu.setFloat64)(self._vrs(name), values)

    def get(self, name: str) -> np.ndarray:
        if self.fmi == 2:
            return np.array(self.fmu.getReal(self._vrs(name)))
        return np.array(self.fmu.getFloat64(self._vrs(name), len(self.groups[name])))

    def get_int(self, name: str) -> int:
        return (self.fmu.getInteger if self.fmi == 2 else self.fmu.getInt32)(self._vrs(name))[0]

    def start(self) -> None:
        self.fmu.exitInitializationMode()

    def step(self, k: int) -> None:
        self.fmu.doStep(k * DT, DT)

    def close(self) -> None:
        self.fmu.terminate()
        self.fmu.freeInstance()


def _groups(fmu3: Path, folder: Path) -> tuple[dict[str, list[str]], list[str]]:
    """FMI 3.0 name -> the FMI 2.0 names of its elements (the binary's own table), and the
    FMI 3.0 names of the Float64 outputs."""
    zipfile.ZipFile(fmu3).extractall(folder)
    md = read_model_description(str(fmu3))
    library = folder / "binaries/x86_64-linux" / f"{md.coSimulation.modelIdentifier}.so"
    scalars = [name for name, *_ in native_build.variable_table(_fmi2_library(fmu3, folder))]
    table = native_build.variable3_table(library)
    groups = {v.name: [scalars[k] for k in v.elements] for v in table}
    outputs = [v.name for v in table if v.causality == "output" and v.type == "Real"]
    return groups, outputs


def _fmi2_library(fmu3: Path, folder: Path) -> Path:
    """Its FMI 2.0 twin's binary, unzipped into ``folder``/fmi2 (once: a loaded library must not
    be overwritten)."""
    fmu2 = native_build.ensure_built_native(fmu3.stem)
    zipfile.ZipFile(fmu2).extractall(folder / "fmi2")
    return next((folder / "fmi2/binaries/linux64").glob("*.so"))


def _pair(name: str, tmp_path: Path, messages: list[str]) -> tuple[Twin, Twin, list[str]]:
    fmu3 = native_build.ensure_built_native(name, fmi=3)
    groups, outputs = _groups(fmu3, tmp_path)
    return (Twin(native_build.ensure_built_native(name), 2, groups, messages), Twin(fmu3, 3, groups, messages),
            outputs)


def _close(a: np.ndarray, b: np.ndarray, rel: float) -> bool:
    """Within ``rel`` of the largest magnitude of ``b`` (exact where both are zero)."""
    return a.shape == b.shape and bool(np.max(np.abs(a - b), initial=0.0) <= rel * np.max(np.abs(b), initial=0.0))


@pytest.mark.parametrize("name", list(native_build.NATIVE))
def test_every_fmi3_fmu_passes_fmpy_validate(name):
    """fmpy's schema and semantic checks of the FMI 3.0 description, and fmu-manipulation-toolbox's
    FMI 3.0 checker; its Linux binary is there, no Python file."""
    fmu = native_build.ensure_built_native(name, fmi=3)
    assert validate_fmu(str(fmu)) == []
    names = zipfile.ZipFile(fmu).namelist()
    assert f"binaries/x86_64-linux/{native_build.model_identifier(name)}.so" in names
    assert not [n for n in names if n.endswith((".py", ".pyc"))]
    fmutool = shutil.which("fmutool", path=str(Path(sys.executable).parent)) or shutil.which("fmutool")
    if fmutool is None:
        pytest.skip("fmu-manipulation-toolbox not installed (pip install fmu-manipulation-toolbox)")
    done = subprocess.run([fmutool, "-input", str(fmu), "-check"], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0 and "No semantic error against the FMI-3 standard" in done.stdout + done.stderr


def test_compliance_is_one_2d_array_and_per_wheelset_quantities_1d_arrays():
    """The car's compliance matrix is one Float64 of 4 × 4, each per-wheelset quantity one of 4,
    with units; the track's per-contact quantities likewise; no scalar name has an index left."""
    car = read_model_description(str(native_build.ensure_built_native("car", fmi=3)))
    by_name = {v.name: v for v in car.modelVariables}
    compliance = by_name["wheelset.compliance"]
    assert [d.start for d in compliance.dimensions] == [4, 4] and compliance.unit == "m/N"
    assert [d.start for d in by_name["wheelset.force"].dimensions] == [4] and by_name["wheelset.force"].unit == "N"
    assert by_name["wheelset.force"].causality == "input" and by_name["wheelset.z"].causality == "output"
    assert not [v.name for v in car.modelVariables if "[" in v.name]
    assert all(v.description for v in car.modelVariables)
    track = read_model_description(str(native_build.ensure_built_native("track", fmi=3)))
    by_name = {v.name: v for v in track.modelVariables}
    assert [d.start for d in by_name["contact.compliance"].dimensions] == [4, 4]
    assert [d.start for d in by_name["contact.x"].dimensions] == [4] and by_name["contact.x"].unit == "m"


def _compare(twins: tuple[Twin, Twin], outputs: list[str], drive) -> int:
    """Step both twins with the inputs ``drive(twin, k)`` sets after each step; every output
    equal within 1e-12 relative at every step. The number of values compared."""
    compared = 0
    for k in range(STEPS):
        rows = []
        for twin in twins:
            twin.step(k)
            drive(twin, k)
            rows.append(np.concatenate([twin.get(n) for n in outputs]))
        assert _close(rows[1], rows[0], 1e-12), f"step {k}: FMI 3.0 {rows[1]} vs FMI 2.0 {rows[0]}"
        compared += rows[0].size
    return compared


def _vehicle_forces(twin: Twin, k: int) -> np.ndarray:
    load = twin.get("wheelset.static_load")
    return load * (1.0 + 0.2 * np.sin(0.05 * k + np.arange(load.size)))


@pytest.mark.parametrize("name", ["car", "train"])
def test_fmi3_vehicle_matches_its_fmi2_twin_over_1000_steps(name, tmp_path):
    """The default scenario's speed (350 km/h), the forces of a wheel over an irregular rail
    (static load × (1 + 0.2 sin)), set after each step: the FMI 3.0 outputs equal the FMI 2.0
    twin's within 1e-12 relative at each of 1,000 steps, and the vehicle moves."""
    messages: list[str] = []
    fmi2, fmi3, outputs = _pair(name, tmp_path, messages)
    for twin in (fmi2, fmi3):
        twin.set("speed", SPEED)
        twin.start()
    assert _compare((fmi2, fmi3), outputs, lambda t, k: t.set("wheelset.force", _vehicle_forces(t, k))) > 0
    assert np.ptp(fmi3.get("wheelset.z")) > 0 and abs(fmi3.get("wheelset.x")[0] - STEPS * DT * SPEED) < 1e-9
    for twin in (fmi2, fmi3):
        twin.close()


def test_fmi3_track_matches_its_fmi2_twin_over_1000_steps(tmp_path):
    """The track under the car's four wheels moving at 350 km/h with varying forces (1.1e5 N ×
    (1 + 0.1 sin)): every output of FMI 3.0 within 1e-12 of FMI 2.0 at each of 1,000 steps."""
    messages: list[str] = []
    fmi2, fmi3, outputs = _pair("track", tmp_path, messages)
    x0 = -OFFSETS
    for twin in (fmi2, fmi3):
        twin.set("contact.x", x0)
        twin.set("contact.force", np.full(4, 1.1e5))
        twin.start()

    def drive(twin, k):
        twin.set("contact.x", x0 + SPEED * (k + 1) * DT)
        twin.set("contact.force", 1.1e5 * (1 + 0.1 * np.sin(0.3 * k + np.arange(4))))

    _compare((fmi2, fmi3), outputs, drive)
    assert np.ptp(fmi3.get("contact.z")) > 0
    for twin in (fmi2, fmi3):
        twin.close()


def test_fmi3_car_on_track_with_contact_matches_fmi2_over_1000_steps(tmp_path):
    """The default scenario as a generic master runs it: the car and the track with the Hertz
    contact inside, values passed after each step (car outputs to the track's inputs, its forces
    back). FMI 3.0 pair against FMI 2.0 pair: every output of both within 1e-12 at each step."""
    messages: list[str] = []
    car2, car3, car_out = _pair("car", tmp_path / "car", messages)
    track2, track3, track_out = _pair("track-contact", tmp_path / "track", messages)
    passed = ["wheelset.x", "wheelset.z", "wheelset.vz", "wheelset.static_load"]
    for car, track in ((car2, track2), (car3, track3)):
        car.set("speed", SPEED)
        track.set("speed", SPEED)  # (the first step's wheels v·Δt on)
        car.start()
        for n in passed:
            track.set(n, car.get(n))
        track.start()
        car.set("wheelset.force", track.get("wheelset.force"))
    for k in range(STEPS):
        rows = []
        for car, track in ((car2, track2), (car3, track3)):
            car.step(k)
            track.step(k)
            for n in passed:
                track.set(n, car.get(n))
            car.set("wheelset.force", track.get("wheelset.force"))
            rows.append(np.concatenate([car.get(n) for n in car_out] + [track.get(n) for n in track_out]))
        assert _close(rows[1], rows[0], 1e-12), f"step {k}"
    force = track3.get("wheelset.force")
    assert np.all(force > 5e4) and np.all(force < 2e5)  # (carrying the car: the comparison means something)
    for twin in (car2, car3, track2, track3):
        twin.close()


@pytest.mark.parametrize("name", ["car", "track"])
def test_fmi3_state_get_set_and_serialise_round_trip_bit_for_bit(name, tmp_path):
    """fmi3GetFMUState / SetFMUState and the serialised bytes: the steps after a restored state
    repeat the first run bit for bit (the track across a shift of its cyclic window)."""
    fmu = native_build.ensure_built_native(name, fmi=3)
    groups, outputs = _groups(fmu, tmp_path)
    twin = Twin(fmu, 3, groups, [])
    vehicle = name == "car"
    if vehicle:
        twin.set("speed", SPEED)
    else:
        twin.set("contact.x", -OFFSETS)
    twin.start()

    def steps(first, count):
        rows = []
        for k in range(first, first + count):
            twin.fmu.doStep(k * 1e-3, 1e-3)
            if vehicle:
                twin.set("wheelset.force", _vehicle_forces(twin, k))
            else:
                twin.set("contact.x", -OFFSETS + SPEED * (k + 1) * 1e-3)
                twin.set("contact.force", 1.1e5 * (1 + 0.1 * np.sin(0.3 * k + np.arange(4))))
            rows.append(np.concatenate([twin.get(n) for n in outputs]))
        return np.array(rows)

    steps(0, 30)
    state = twin.fmu.getFMUState()
    data = twin.fmu.serializeFMUState(state)
    first = steps(30, 80)  # the track: 7.8 m, past a shift of the 6.5 m cycle
    twin.fmu.setFMUState(state)
    again = steps(30, 80)
    twin.fmu.setFMUState(twin.fmu.deserializeFMUState(data))
    third = steps(30, 80)
    twin.fmu.freeFMUState(state)
    assert first.tobytes() == again.tobytes() == third.tobytes()
    assert np.ptp(first) > 0
    twin.close()


def test_fmi3_bad_parameter_and_bad_calls_are_refused_with_a_message(tmp_path):
    """A negative mass is refused at fmi3ExitInitializationMode with the parameter, its value and
    what is allowed; a parameter set in step mode and a wrong number of values are fmi3Error
    with a message naming the variable; a step of 0 s is fmi3Discard."""
    from fmpy.fmi1 import FMICallException

    fmu = native_build.ensure_built_native("car", fmi=3)
    groups, _ = _groups(fmu, tmp_path)
    messages: list[str] = []
    twin = Twin(fmu, 3, groups, messages)
    twin.set("M_c", -1.0)
    with pytest.raises(FMICallException):
        twin.start()
    assert "M_c" in messages[-1] and "-1" in messages[-1]
    twin.fmu.freeInstance()

    twin = Twin(fmu, 3, groups, messages)
    twin.start()
    with pytest.raises(FMICallException):
        twin.set("M_c", 1.0)
    assert "M_c cannot be set" in messages[-1] and "parameter" in messages[-1]
    with pytest.raises(FMICallException):
        twin.fmu.setFloat64([twin.vr["wheelset.force"]], [1.0, 2.0])
    assert "2 values given" in messages[-1] and "hold 4" in messages[-1]
    with pytest.raises(FMICallException):
        twin.fmu.doStep(0.0, 0.0)
    assert "step size 0 s is not allowed" in messages[-1]
    twin.close()


def test_fmi_version_other_than_2_or_3_is_refused():
    with pytest.raises(BuildError, match="FMI version 4 is not allowed"):
        native_build.ensure_built_native("car", fmi=4)


def test_train_keeps_its_lead_car_names_beside_the_per_car_ones():
    """Where a plain name is taken (the train's carbody.z, the lead car's), the per-car outputs
    stay scalars with their FMI 2.0 names; the wheelsets of all cars are one array of 12; the
    banded compliance (|i - k| <= compliance_reach, no rectangle) stays scalars, and no part of
    it is taken for an array (its last rows alone would be a rectangle)."""
    train = read_model_description(str(native_build.ensure_built_native("train", fmi=3)))
    by_name = {v.name: v for v in train.modelVariables}
    assert not by_name["carbody.z"].dimensions and "carbody[3].z" in by_name
    assert [d.start for d in by_name["wheelset.x"].dimensions] == [12]
    assert "wheelset.compliance" not in by_name
    band = {(i, k) for i in range(1, 13) for k in range(1, 13) if abs(i - k) <= 3}
    assert {(i, k) for i, k in band if f"wheelset[{i}].compliance[{k}]" in by_name} == band


def test_banded_track_with_contact_inputs_stay_scalars_and_validate():
    """The track with contact of 3 cars at reach 1: its wheelset[i].compliance[k] inputs, the band
    (|i - k| <= 1), stay scalars in FMI 3.0 (no rectangle), the per-wheelset inputs one array of
    12 each, and the description passes fmpy's checks; the FMI 2.0 one has the same band."""
    fmu3 = native_build.ensure_built_native("track-contact", fmi=3, n_contacts=12, compliance_reach=1)
    assert validate_fmu(str(fmu3)) == []
    by_name = {v.name: v for v in read_model_description(str(fmu3)).modelVariables}
    assert [d.start for d in by_name["wheelset.z"].dimensions] == [12] and "wheelset.compliance" not in by_name
    band = {(i, k) for i in range(1, 13) for k in range(1, 13) if abs(i - k) <= 1}
    for fmu in (fmu3, native_build.ensure_built_native("track-contact", n_contacts=12, compliance_reach=1)):
        names = {v.name for v in read_model_description(str(fmu)).modelVariables}
        assert {(i, k) for i in range(1, 13) for k in range(1, 13) if f"wheelset[{i}].compliance[{k}]" in names} == band


def test_vtim_build_native_fmi3_and_its_bad_input(tmp_path):
    """``vtim build --native --fmi 3`` writes an FMI 3.0 FMU; ``--fmi 3`` without ``--native``
    and ``--fmi 4`` exit 2 with one line, writing nothing."""
    def vtim(*args):
        return subprocess.run([sys.executable, "-m", "orchestrator.cli", "build", *args], capture_output=True,
                              text=True, cwd=tmp_path, timeout=300)

    done = vtim("car", "--native", "--fmi", "3", "--dest", "out")
    assert done.returncode == 0, done.stderr
    assert read_model_description(str(tmp_path / "out/car.fmu")).fmiVersion == "3.0"
    for args, message in ((["car", "--fmi", "3", "--dest", "bad"], "--fmi 3 is not allowed without --native"),
                          (["car", "--native", "--fmi", "4", "--dest", "bad"], "vtim: error: --fmi 4 is not allowed; choose 2 or 3")):
        done = vtim(*args)
        assert done.returncode == 2 and message in done.stderr, done.stderr
        assert len(done.stderr.strip().splitlines()) == 1 and not (tmp_path / "bad").exists()


@pytest.mark.parametrize("name", list(native_build.NATIVE))
def test_array_elements_are_the_fmi2_names_row_major(name, tmp_path):
    """Element e of an array is the FMI 2.0 variable whose indices are e's row-major position
    plus the index origin (wheelset.compliance element 1 is wheelset[1].compliance[2]); every
    FMI 2.0 variable is in exactly one FMI 3.0 variable; the description has each array's size."""
    import itertools
    import re

    fmu3 = native_build.ensure_built_native(name, fmi=3)
    groups, _ = _groups(fmu3, tmp_path)
    scalars = [n for n, *_ in native_build.variable_table(next((tmp_path / "fmi2/binaries/linux64").glob("*.so")))]
    table = {v.name: v for v in native_build.variable3_table(next((tmp_path / "binaries/x86_64-linux").glob("*.so")))}
    described = {v.name: [d.start for d in v.dimensions] for v in read_model_description(str(fmu3)).modelVariables}
    for array, elements in groups.items():
        var = table[array]
        assert described[array] == list(var.dims)
        if not var.dims:
            assert elements == [array]
            continue
        parts = array.split(".")  # a.b: a[i].b (1-D) or a[i].b[k] (2-D); load: load[i]
        positions = itertools.product(*(range(o, o + d) for o, d in zip(var.origin, var.dims)))
        rest = "".join(f".{part}" for part in parts[1:])  # (load[i]: nothing after the index)
        expected = [f"{parts[0]}[{p[0]}]{rest}" + "".join(f"[{i}]" for i in p[1:]) for p in positions]
        assert elements == expected
        assert all(re.fullmatch(r"[^\[\]]+", n) for n in array.split("."))
    assert sorted(n for e in groups.values() for n in e) == sorted(scalars)
