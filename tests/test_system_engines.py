"""One exported system file, the same results in every engine (issue 27).

A non-default scenario (300 km/h, pads of 4e7 N/m) is exported with ``vtim export ssp``. Its
parameters are in the SSP's one parameter set (``scenario``) and, so that an engine that
ignores SSP parameter bindings still runs the scenario, in the exported FMUs' own model
descriptions as start values. Reference: ``vtim run`` of the same scenario (feedthrough).

* libcosim with the SSP as exported, and with its parameter bindings removed (an engine that
  ignores them): both within 0.01 % of the peak force of ``vtim run`` after the first 0.1 s.
* the start values in the FMUs are the scenario's.

libcosim runs in a child process that leaves with ``os._exit``.
"""
import json
import re
import subprocess
import sys
import zipfile
from pathlib import Path

import h5py
import numpy as np
import pytest

from test_libcosim import FORCES, libcosim, vtim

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
TOLERANCE = 1e-4  # of the peak force: the 0.01 %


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


def error_of(result: dict, reference) -> float:
    t_ref, F_ref = reference
    F = np.column_stack([result[name] for name in FORCES])
    np.testing.assert_allclose(result["t"], t_ref, rtol=0, atol=1e-9)
    after = t_ref >= 0.1
    return float(np.abs(F[after] - F_ref[after]).max() / np.abs(F_ref).max())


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
    error = error_of(libcosim(ssp, STEPS), reference)
    print(f"\nlibcosim ({'as exported' if bindings else 'bindings ignored'}): max |F - F(vtim run)| = "
          f"{100 * error:.5f} % of the peak force")
    assert error <= TOLERANCE
