"""One FMU for tools that take one FMU (``vtim export fmu SCENARIO --dest X.fmu``, issue 28 item 4).

The scenario's vehicle and the track with contact in one FMU container made by
fmu-manipulation-toolbox, the scenario's parameters as the container's start values. The
scenario is not the default one (320 km/h, a car body of 35 t, pads of 5e7 N/m), so a container
that dropped start values would run another case and miss the reference by far more than the
tolerance.

* the container passes ``fmpy validate`` and fmu-manipulation-toolbox's FMI checker, pythonfmu
  and native alike, and its outputs carry the
  embedded FMUs' units; the native one holds no .py file and no binary that needs libpython;
* under ``fmpy.simulate_fmu`` (nothing set: the container's own start values and step) its
  forces are those of ``vtim run`` on the same scenario at every step within 2.9e-9 of the peak
  force (the issue asks for 0.001 % after the first 0.1 s; the container steps the vehicle
  first and the track with contact is told so, which solves the contact with the wheels at the
  step's end), for the pythonfmu FMUs inside and for the native ones;
* bad input: one line ``vtim: error: …``, exit 2, nothing at ``--dest`` and no partial file
  beside it.

The containers run in a child process that leaves with ``os._exit`` (pythonfmu FMUs can
abort a normal interpreter exit).
"""
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

SCENARIO = ("[run]\nspeed_kmh = 320\nduration_s = 0.2\n[vehicle]\nparameters = { M_c = 35000.0 }\n"
            "[track]\nparameters = { pad_stiffness = 5.0e7 }\n[output]\nplots = false\n")
# of the peak force, at every step: 20x what is achieved (issue 29's rule); the issue asks for
# 1e-5 (0.001 %) after the first 0.1 s
TOLERANCE = 2.9e-9
FORCES = [f"wheelset[{i}].force" for i in range(1, 5)]

_SIMULATE = r"""
import json, os, sys
from fmpy import simulate_fmu
res = simulate_fmu(sys.argv[1], output=json.loads(sys.argv[2]), validate=True)  # its default experiment
print(json.dumps({name: res[name].tolist() for name in ("time", *json.loads(sys.argv[2]))}))
sys.stdout.flush()
os._exit(0)
"""


def vtim(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "orchestrator.cli", *args], capture_output=True, text=True,
                          timeout=900, cwd=cwd)


@pytest.fixture(scope="module")
def folder(tmp_path_factory, build):
    build("car"), build("track")
    folder = tmp_path_factory.mktemp("container")
    (folder / "s.toml").write_text(SCENARIO)
    return folder


def reference(folder, kind: str):
    done = vtim("run", "s.toml", "--fmus", kind, "--out", f"run-{kind}", "--no-progress", cwd=folder)
    assert done.returncode == 0, done.stderr[-2000:]
    with h5py.File(folder / f"run-{kind}" / "results.h5", "r") as f:
        return f["t"][:], f["force"][:]


def assert_needs_no_python(fmu, folder):
    """No .py file in the FMU, and no binary in it that needs libpython (``readelf -d``)."""
    import zipfile

    with zipfile.ZipFile(fmu) as archive:
        names = archive.namelist()
        assert not [name for name in names if name.endswith(".py")]
        archive.extractall(folder)
    binaries = [name for name in names if name.endswith(".so")]
    assert len(binaries) == 3  # the container's and the two FMUs'
    if shutil.which("readelf"):
        for name in binaries:
            needed = subprocess.run(["readelf", "-d", str(folder / name)], capture_output=True, text=True).stdout
            assert "NEEDED" in needed and "libpython" not in needed, (name, needed)


@pytest.mark.parametrize("kind", ["python", "native"])
def test_the_container_runs_under_simulate_fmu_like_vtim_run(folder, kind):
    from fmpy.validation import validate_fmu

    dest = folder / f"system-{kind}.fmu"
    done = vtim("export", "fmu", "s.toml", "--dest", dest.name, *(["--native"] if kind == "native" else []), cwd=folder)
    assert done.returncode == 0, done.stderr[-2000:]
    assert validate_fmu(str(dest)) == []
    from fmpy import read_model_description

    units = {v.name: v.unit for v in read_model_description(str(dest)).modelVariables}
    assert units["wheelset[1].force"] == "N" and units["carbody.az"] == "m/s2"  # the embedded FMUs' units
    fmutool = shutil.which("fmutool", path=str(Path(sys.executable).parent)) or shutil.which("fmutool")
    checked = subprocess.run([fmutool, "-input", str(dest), "-check"], capture_output=True, text=True, timeout=120)
    assert checked.returncode == 0 and "No semantic error against the FMI-2 standard" in checked.stdout + checked.stderr
    if kind == "native":
        assert_needs_no_python(dest, folder / "unzipped")
    ran = subprocess.run([sys.executable, "-c", _SIMULATE, str(dest), json.dumps(FORCES)], capture_output=True,
                         text=True, timeout=600)
    assert ran.returncode == 0, ran.stderr[-2000:]
    result = json.loads(ran.stdout.strip().splitlines()[-1])
    t_ref, F_ref = reference(folder, kind)
    # fmpy picks its own communication step (here 2Δt); the container steps its FMUs at the
    # scenario's Δt inside it, and runs the scenario's duration (its default experiment)
    t, F = np.array(result["time"])[1:], np.column_stack([result[name] for name in FORCES])[1:]  # (row 0: t = 0)
    assert t[-1] == pytest.approx(t_ref[-1], abs=1e-9)
    rows = np.rint(t / (t_ref[1] - t_ref[0])).astype(int) - 1
    np.testing.assert_allclose(t, t_ref[rows], rtol=0, atol=1e-9)
    error = float(np.abs(F - F_ref[rows]).max() / np.abs(F_ref).max())
    print(f"\n{kind} container under fmpy.simulate_fmu: max |F - F(vtim run)| = {error:.3g} of the peak force")
    assert error <= TOLERANCE  # achieved 1.45e-10 (both kinds)


SHORT = "[run]\nduration_s = 0.01\n"


@pytest.mark.parametrize("scenario, args, says", [
    (SHORT, ["--dest", "system.zip"], "an FMU's name ends in .fmu"),
    (SHORT, ["--dest", "taken.fmu"], "exists already"),
    (SHORT, ["--dest", "no/such/folder/system.fmu"], "does not exist"),
    (SHORT, ["--dest", "system.fmu", "--master-order", "track-first"], "one after the other, vehicle-first"),
    (SHORT + 'coupling = "monolithic"\n', ["--dest", "system.fmu"], "cannot be exported"),
    ("[track]\nparameters = { rail_E = -1.0 }\n", ["--dest", "system.fmu"], "rail_E"),
])
def test_bad_input_is_one_line_and_writes_nothing(tmp_path, scenario, args, says):
    (tmp_path / "taken.fmu").write_text("someone's file")
    (tmp_path / "s.toml").write_text(scenario)
    before = sorted(os.listdir(tmp_path))
    done = vtim("export", "fmu", "s.toml", *args, cwd=tmp_path)
    assert done.returncode == 2, done.stderr
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("vtim: error: ") and says in lines[0], lines
    assert sorted(os.listdir(tmp_path)) == before
    assert (tmp_path / "taken.fmu").read_text() == "someone's file"
