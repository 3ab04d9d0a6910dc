"""``coupling = "auto"`` with a vehicle FMU that has neither compliance outputs nor state support
(issue 28 item 5): it falls back to ``contact-fmu``, the track FMU with the contact inside coupled
by plain signal exchange (orchestrator/coupling/schemes.py, ``ContactFmu``).

The test FMU is the built-in car with its compliance outputs, its ``direct_feedthrough`` switch
and its state support left out (tests/stateless_car.py), so the same model coupled by
feedthrough (the built-in car) is the reference:

* ``vtim run`` with ``coupling = "auto"`` picks ``contact-fmu``, says so in one warning line,
  and its forces are those of the car by feedthrough within 0.05 % of the peak force at every
  step (the issue's bound);
* the same with the native track with contact (``--fmus native``);
* results.h5, summary.json and the plots are written as for any scheme: the rail under the
  wheels and the irregularity are the track FMU's, on the rail the master builds; checkpoints
  (which need the FMUs' states) are not taken, and the run is not hindered by that;
* a track FMU given as a file has no such twin: ``auto`` is refused, exit 2, naming what each
  scheme lacks.

Every run is a ``vtim run`` child process (pythonfmu FMUs can abort a normal interpreter exit).
"""
import json
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

from stateless_car import build_stateless_car

TOLERANCE = 5e-4  # of the peak force: the 0.05 %


@pytest.fixture(scope="module")
def stateless_car(tmp_path_factory) -> Path:
    return build_stateless_car(tmp_path_factory.mktemp("stateless"))


def vtim_run(folder: Path, name: str, text: str, *args: str) -> subprocess.CompletedProcess:
    (folder / f"{name}.toml").write_text(text)
    return subprocess.run([sys.executable, "-m", "orchestrator.cli", "run", f"{name}.toml", "--out", name,
                           "--no-progress", *args], capture_output=True, text=True, timeout=900, cwd=folder)


RUN = "[run]\nduration_s = 0.3\n"


@pytest.mark.parametrize("fmus", ["python", "native"])  # the track with contact of that kind
def test_auto_runs_a_stateless_vehicle_without_compliance_against_the_track_with_contact(stateless_car, build,
                                                                                          tmp_path, fmus):
    from fmpy import read_model_description

    variables = {v.name for v in read_model_description(str(stateless_car)).modelVariables}
    assert "wheelset[1].force" in variables and not [v for v in variables if "compliance" in v]
    assert not read_model_description(str(stateless_car)).coSimulation.canGetAndSetFMUstate
    build("car"), build("track"), build("track-contact")
    reference = vtim_run(tmp_path, "feedthrough", RUN + "[output]\nplots = false\n", "--fmus", fmus)
    assert reference.returncode == 0, reference.stderr[-2000:]
    # (checkpoints due all the time: none can be taken of a vehicle that cannot serialise its state)
    done = vtim_run(tmp_path, "stateless", f'[vehicle]\nmodel = "{stateless_car}"\n' + RUN, "--fmus", fmus,
                    "--checkpoint-every", "0.001")
    assert done.returncode == 0, done.stderr[-2000:]
    assert not (tmp_path / "stateless" / "checkpoint.npz").exists()
    said = [line for line in done.stderr.splitlines() if "contact-fmu" in line]
    assert len(said) == 1 and said[0].startswith("vtim: warning: coupling = 'auto'"), done.stderr
    summary = json.loads((tmp_path / "stateless" / "summary.json").read_text())
    assert summary["coupling"] == "contact-fmu"
    assert summary["wheel_rail_force_max_N"] > 1.0e5 and np.isfinite(summary["carbody_acceleration_rms_m_s2"])
    plots = {p.stem for p in (tmp_path / "stateless").glob("*.png")}  # as for any scheme, but the slab's (none)
    assert {"wheel_rail_force", "carbody_acceleration", "rail_displacement", "rail_acceleration",
            "irregularity"} <= plots and "slab_displacement" not in plots, plots
    with h5py.File(tmp_path / "feedthrough" / "results.h5", "r") as f:
        t, F_ref, r_ref = f["t"][:], f["force"][:], f["irregularity"][:]
    with h5py.File(tmp_path / "stateless" / "results.h5", "r") as f:
        np.testing.assert_array_equal(f["t"][:], t)
        F, r, rail = f["force"][:], f["irregularity"][:], f["rail_z"][:]
    assert np.all(np.isfinite(rail)) and np.all(rail > 0)  # the rail under the wheels, from the track FMU
    np.testing.assert_allclose(r, r_ref, rtol=0, atol=1e-9)  # its rail: the master's, sampled every 1 cm
    error = np.abs(F - F_ref).max(axis=1) / np.abs(F_ref).max()
    print(f"\ncontact-fmu (auto) vs feedthrough, same car: max |dF| = {100 * error.max():.4f} % of the peak "
          f"({100 * error[t >= 0.1].max():.4f} % after the first 0.1 s)")
    assert error.max() <= TOLERANCE  # achieved 0.0174 % (at the first step): margin 2.9x


def test_auto_is_refused_where_the_track_fmu_has_no_twin_with_contact(stateless_car, build, tmp_path):
    track = build("track")
    done = vtim_run(tmp_path, "own-track", f'[vehicle]\nmodel = "{stateless_car}"\n[track]\nfmu = "{track}"\n' + RUN)
    assert done.returncode == 2, done.stderr[-2000:]
    line = done.stderr.strip()
    assert len(line.splitlines()) == 1
    assert "canGetAndSetFMUstate" in line and "no twin with the contact inside" in line, line
    assert not (tmp_path / "own-track").exists()
