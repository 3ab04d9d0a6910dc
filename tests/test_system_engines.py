"""One exported system file, the same results in every engine (issue 27).

A non-default scenario (300 km/h, pads of 4e7 N/m) is exported with ``vtim export ssp``. Its
parameters are in the SSP's one parameter set (``scenario``) and, so that an engine that
ignores SSP parameter bindings still runs the scenario, in the exported FMUs' own model
descriptions as start values. Reference: ``vtim run`` of the same scenario (feedthrough).

* libcosim with the SSP as exported, and with its parameter bindings removed (an engine that
  ignores them), Ecos, fmucontainer and a track-first master: within the issue's 0.01 % of the
  peak force of ``vtim run`` from 1 ms on, from the first step within test_libcosim's
  :data:`WINDOWS` (achieved: 1.6e-4 at the first step, the start transient left with the track
  with contact's ``speed`` set, margin 12×; 1.0e-5 over 1–10 ms, margin 10×; 6.0e-7 after, margin
  17×). A vehicle-first master: 1.6e-10 from the first step, within 3e-9 (margin 19×).
* the start values in the FMUs are the scenario's.

libcosim runs in a child process that leaves with ``os._exit``.
"""
import json
import os
import re
import subprocess
import sys
import zipfile
from pathlib import Path

import h5py
import numpy as np
import pytest

from fmpy_master import run_master
from test_libcosim import FORCES, WINDOWS, assert_within_windows, libcosim, vtim, window_errors

pytest.importorskip("libcosimpy")

SCENARIO = """[run]
speed_kmh = 300
duration_s = 0.2

[track]
parameters = { pad_stiffness = 4.0e7 }

[output]
plots = false
"""
STEPS = 2000  # 0.2 s at 0.1 ms
VEHICLE_FIRST_TOLERANCE = 3e-9  # of the peak force, from the first step (the contact Newton's tolerance)


@pytest.fixture(scope="module")
def exported(tmp_path_factory, build):
    build("car"), build("track")
    folder = tmp_path_factory.mktemp("engines")
    (folder / "s.toml").write_text(SCENARIO)
    done = vtim("run", "s.toml", "--out", "run", "--no-progress", cwd=folder)
    assert done.returncode == 0, done.stderr[-2000:]
    with h5py.File(folder / "run" / "results.h5", "r") as f:
        reference = f["t"][:], f["force"][:]
    done = vtim("export", "ssp", "s.toml", "--dest", "system.ssp", cwd=folder)
    assert done.returncode == 0, done.stderr[-2000:]
    return folder, reference


def without_bindings(ssp: Path, target: Path) -> Path:
    """``ssp`` with every ssd:ParameterBindings removed: what an engine that ignores them runs."""
    with zipfile.ZipFile(ssp) as src, zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED) as out:
        for item in src.infolist():
            data = src.read(item.filename)
            if item.filename == "SystemStructure.ssd":
                data, count = re.subn(rb"<ssd:ParameterBindings>.*?</ssd:ParameterBindings>", b"", data, flags=re.S)
                assert count == 2
            out.writestr(item, data)
    return target


def errors_of(result: dict, reference, label: str) -> list[float]:
    """max |F - F(vtim run)| / peak over each of :data:`WINDOWS`, printed."""
    t_ref, F_ref = reference
    F = np.column_stack([result[name] for name in FORCES])
    np.testing.assert_allclose(result["t"], t_ref, rtol=0, atol=1e-9)
    errors = window_errors(t_ref, F, F_ref)
    print(f"\n{label}: max |F - F(vtim run)| / peak force: "
          + ", ".join(f"{lo}-{min(hi, t_ref[-1]):g} s {e:.2e}" for (lo, hi, _), e in zip(WINDOWS, errors)))
    return errors


def test_the_exported_fmus_start_from_the_scenario(exported):
    from fmpy import read_model_description

    folder, _ = exported
    with zipfile.ZipFile(folder / "system.ssp") as archive:
        archive.extractall(folder / "unpacked")
    track = {v.name: v.start for v in read_model_description(str(folder / "unpacked/resources/track-contact.fmu"),
                                                             validate=False).modelVariables}
    vehicle = {v.name: v.start for v in read_model_description(str(folder / "unpacked/resources/vehicle-car.fmu"),
                                                               validate=False).modelVariables}
    assert float(track["pad_stiffness"]) == 4.0e7
    assert float(vehicle["speed"]) == pytest.approx(300 / 3.6, rel=1e-15)
    ssd = (folder / "unpacked/SystemStructure.ssd").read_text() if (folder / "unpacked/SystemStructure.ssd").exists() \
        else zipfile.ZipFile(folder / "system.ssp").read("SystemStructure.ssd").decode()
    assert set(re.findall(r'ssv:ParameterSet version="1.0" name="([^"]+)"', ssd)) == {"scenario"}  # one set


@pytest.mark.parametrize("bindings", [True, False], ids=["as exported", "bindings ignored"])
def test_libcosim_runs_the_exported_ssp_within_0_01_percent_of_vtim_run(exported, bindings, tmp_path):
    folder, reference = exported
    ssp = folder / "system.ssp" if bindings else without_bindings(folder / "system.ssp", tmp_path / "bare.ssp")
    assert_within_windows(errors_of(libcosim(ssp, STEPS), reference,
                                    f"libcosim ({'as exported' if bindings else 'bindings ignored'})"))


# -- sequential (Gauss-Seidel) masters: the track with contact told the master's order ------------------
@pytest.fixture(scope="module")
def osp(exported):
    folder, _ = exported
    done = vtim("export", "osp", "s.toml", "--dest", "osp", cwd=folder)
    assert done.returncode == 0, done.stderr[-2000:]
    return folder / "osp"


@pytest.mark.parametrize("order", ["vehicle-first", "track-first"])
def test_a_sequential_master_runs_like_vtim_run_when_the_track_knows_the_order(exported, osp, order):
    """vehicle-first: the vehicle's outputs are at the end of the step, for the forces the track
    output last, so the track solves the contact exactly (the implicit answer). track-first: the
    track outputs each force a step late, so that the vehicle commits its step with the force at
    its end; the track predicts the wheel as under a parallel master."""
    _, reference = exported
    result = run_master(osp, order, STEPS, 1e-4)
    if order == "track-first":  # its forces at t + Δt come out after the next step (the vehicle's are then right)
        result = {key: values[1:] if key != "t" else values[:-1] for key, values in result.items()}
        reference = tuple(values[:-1] for values in reference)
    errors = errors_of(result, reference, f"sequential master, {order}, master_order = {order}")
    if order == "vehicle-first":
        assert max(errors) <= VEHICLE_FIRST_TOLERANCE
    else:
        assert_within_windows(errors)


# -- Ecos (ecospy) and fmu-manipulation-toolbox's SSP import: no parameter set named ---------------------
_ECOS = r"""
import json, os, sys
from ecospy import EcosSimulation
sim = EcosSimulation(step_size=1e-4, ssp_path=sys.argv[1])
assert sim.init()  # no parameter set named: the FMUs' own start values
names = [f"track::wheelset[{i}].force" for i in range(1, 5)]
rows, times = [], []
for k in range(int(sys.argv[2])):
    sim.step()
    times.append(sim.get_time())
    rows.append([sim.get_real(n) for n in names])
print(json.dumps({"t": times, **{f"wheelset[{i + 1}].force": [r[i] for r in rows] for i in range(4)}}))
sys.stdout.flush()
os._exit(0)
"""

_CONTAINER = r"""
import json, os, sys
from fmpy import simulate_fmu
steps = int(sys.argv[2])
names = [f"track-contact.wheelset[{i}].force" for i in range(1, 5)]
res = simulate_fmu(sys.argv[1], stop_time=steps * 1e-4, step_size=1e-4, output_interval=1e-4, output=names)
print(json.dumps({"t": res["time"][1:steps + 1].tolist(),
                  **{f"wheelset[{i}].force": res[n][1:steps + 1].tolist() for i, n in enumerate(names, 1)}}))
sys.stdout.flush()
os._exit(0)
"""


def child(script: str, *args: str, env: dict | None = None) -> dict:
    done = subprocess.run([sys.executable, "-c", script, *args], capture_output=True, text=True, timeout=600,
                          env={**os.environ, **(env or {})})
    assert done.returncode == 0, done.stderr[-2000:]
    return {k: np.array(v) for k, v in json.loads(done.stdout.strip().splitlines()[-1]).items()}


def test_ecos_runs_the_exported_ssp_within_0_01_percent_with_no_parameter_set_named(exported):
    env = {"LD_LIBRARY_PATH": os.pathsep.join(filter(None, [os.path.join(sys.prefix, "lib"),
                                                              os.environ.get("LD_LIBRARY_PATH")]))}
    probe = subprocess.run([sys.executable, "-c", "import ecospy"], capture_output=True, text=True, env={**os.environ, **env})
    if probe.returncode != 0:
        pytest.skip(f"ecospy cannot be loaded here: {probe.stderr.strip().splitlines()[-1:]}")
    folder, reference = exported
    assert_within_windows(errors_of(child(_ECOS, str(folder / "system.ssp"), str(STEPS), env=env), reference, "Ecos"))


def test_fmu_containers_ssp_import_runs_within_0_01_percent(exported, tmp_path):
    """fmucontainer turns the SSP into one FMU (its default, parallel mode) and ignores the SSP's
    parameter bindings: the FMUs' own start values carry the scenario."""
    import shutil

    if shutil.which("fmucontainer") is None:
        pytest.skip("fmu-manipulation-toolbox is not installed")
    folder, reference = exported
    shutil.copyfile(folder / "system.ssp", tmp_path / "system.ssp")
    built = subprocess.run(["fmucontainer", "-container", "system.ssp:1e-4", "-fmu-directory", str(tmp_path)],
                           capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert built.returncode == 0 and (tmp_path / "system.fmu").exists(), built.stdout[-2000:] + built.stderr[-2000:]
    assert_within_windows(errors_of(child(_CONTAINER, str(tmp_path / "system.fmu"), str(STEPS)), reference,
                                    "fmucontainer"))
