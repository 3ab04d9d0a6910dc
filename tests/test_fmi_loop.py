"""The compiled feedthrough loop over native FMUs (orchestrator/coupling/fmi_loop.py, issue 28):
its records equal those of the Python feedthrough step bit for bit (the same FMI calls in the
same order, the same contact Newton), through a window shift, a checkpoint and a rejected step.
Each co-simulation runs in a subprocess, once with the loop (the default) and once without it
(``VTIM_FMI_LOOP=0``). Skipped where no C compiler is found."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
import pytest

from orchestrator.coupling import fmi_loop
from orchestrator.errors import BuildError
from orchestrator.fmus import native_build

try:
    native_build.compiler()
except BuildError:
    pytest.skip("no C compiler: native FMUs cannot be built", allow_module_level=True)
if fmi_loop._fmi_loop is None:
    pytest.skip("the compiled loop is not built (python setup.py build_ext --inplace)", allow_module_level=True)

DT, SPEED = 1e-4, 350 / 3.6


def _env(loop: bool) -> dict:
    return {**os.environ, "OPENBLAS_NUM_THREADS": "1", fmi_loop.SWITCH: "1" if loop else "0"}


def _datasets(folder: Path) -> dict[str, np.ndarray]:
    with h5py.File(folder / "results.h5") as f:
        return {name: f[name][()] for name in f}


@pytest.mark.parametrize("vehicle", ["", '[vehicle]\nmodel = "train"\n'], ids=["car", "train-3-cars"])
def test_vtim_run_native_equals_the_python_loop_bit_for_bit(vehicle, tmp_path):
    """``vtim run --fmus native`` (feedthrough) of the default scenario and of the 3-car train
    (banded compliance, 12 contacts): every dataset of results.h5 the same bits with the loop
    as without it, over 1,200 steps (recording every 7th)."""
    (tmp_path / "s.toml").write_text(f'{vehicle}[run]\ndistance_m = {1200 * DT * SPEED!r}\n'
                                     '[output]\nplots = false\nevery = 7\n')
    runs = {}
    for loop in (True, False):
        done = subprocess.run([sys.executable, "-m", "orchestrator.cli", "run", "s.toml", "--fmus", "native",
                               "--no-progress", "--out", str(loop)], capture_output=True, text=True, cwd=tmp_path,
                              env=_env(loop), timeout=600)
        assert done.returncode == 0, done.stderr
        runs[loop] = _datasets(tmp_path / str(loop))
    assert runs[True].keys() == runs[False].keys() and len(runs[True]["t"]) == 1200 // 7 + 1
    for name, values in runs[False].items():
        np.testing.assert_array_equal(runs[True][name], values, err_msg=name)
    assert np.ptp(runs[True]["force"]) > 1e3  # (the irregularity drives the forces: the comparison means something)


_SCRIPT = r"""
import os, sys
import numpy as np
from orchestrator import run as run_module
from orchestrator.coupling.driver import Coupler, open_pair
from orchestrator.errors import CouplingError
from orchestrator.results import checkpoint
from orchestrator.scenario import Scenario, check_before_run

out, vehicle, steps, case = sys.argv[1], sys.argv[2], int(sys.argv[3]), sys.argv[4]
train = {"vehicle": "train", "vehicle_build": {"n_cars": 3}} if vehicle == "train" else {}
scenario = Scenario(coupling="feedthrough", fmus="native", distance_m=steps * 1e-4 * 350 / 3.6, **train)


def start():
    pair = open_pair(run_module.resolve_fmu(scenario.vehicle, scenario.vehicle_build, "native"),
                     run_module.resolve_fmu("track", {"n_contacts": 6} if vehicle == "car-6" else
                                            run_module.track_options(scenario), "native"),
                     speed=scenario.vehicle_speed, x_start=scenario.x_start_m, scheme="feedthrough",
                     vehicle_parameters={}, track_parameters={})
    x0 = pair.accessors["veh_step"]()["x"]
    irregularity = check_before_run(scenario, behind_m=run_module.profile_behind_m(x0), rear_x=float(min(x0.tolist())))
    return Coupler("feedthrough", scenario.hertz(), irregularity, scenario.dt_s, pair=pair)


rows = []
def keep(data):  # every field of the step's record, flat (copied: the arrays may be views)
    rows.append(np.concatenate([np.atleast_1d(np.asarray(v, dtype=float)).ravel() for v in data]))


def advance(c, first, last):
    for k in range(first, last, 500):  # in stretches, as the run loop makes them
        count = min(500, last - k)
        ends = np.arange(k + 1, k + count + 1)
        c.advance(k, count, (ends % 3 == 0) | (ends == steps), keep)


c = start()
window = c.pair.track.get_value("window_start")
half = steps // 2
message = ""
loop = []
if case == "plain":
    advance(c, 0, steps)
elif case == "checkpoint":  # as vtim run --resume: the coupler's state encoded, a fresh pair restored from it
    advance(c, 0, half)
    loop.append(type(c._scheme._loop).__name__)
    state = checkpoint.decode(checkpoint.encode(checkpoint.coupler_state(c)))
    c.pair.free()
    c = start()
    checkpoint.restore_coupler(c, state)
    advance(c, half, steps)
else:  # a non-finite force where the next step's FMU rejects it (fmi2Discard with a message)
    advance(c, 0, half)
    loop.append(type(c._scheme._loop).__name__)
    if case == "reject-vehicle":
        c.pair.accessors["veh_f"](np.full(c.n, np.nan))
    else:
        c.force = c.force.copy()
        c.force[1] = np.nan
    try:
        advance(c, half, steps)
    except CouplingError as exc:
        message = str(exc)
loop.append(type(c._scheme._loop).__name__)
np.savez(out, rows=np.array(rows), force=c.force, force_before=c.force_before, t_end=c.t_end,
         iterations=c.total_iterations, steps_done=c.steps_done, message=message, loop=" ".join(loop),
         shifted=c.pair.track.get_value("window_start") > window)
c.pair.free()
sys.stdout.flush()
os._exit(0)
"""


def _run(tmp_path: Path, vehicle: str, steps: int, case: str, loop: bool) -> dict:
    script = tmp_path / "script.py"
    script.write_text(_SCRIPT)
    out = tmp_path / f"{vehicle}-{case}-{loop}.npz"
    done = subprocess.run([sys.executable, str(script), str(out), vehicle, str(steps), case], capture_output=True,
                          text=True, env=_env(loop), timeout=600)
    assert done.returncode == 0, done.stderr
    with np.load(out) as f:
        return {name: f[name][()] for name in f}


def _assert_same(ours: dict, theirs: dict) -> None:
    for name in ("rows", "force", "force_before", "t_end", "iterations", "steps_done", "message"):
        np.testing.assert_array_equal(ours[name], theirs[name], err_msg=name)


@pytest.mark.parametrize("vehicle", ["car", "train", "car-6"])
def test_loop_equals_python_through_window_shifts(vehicle, tmp_path):
    """2,000 steps (19 m: the track window shifts) recording every 3rd: every field of every
    record, the forces, iterations and step count the loop hands back equal the Python loop's.
    The car, the 3-car train (banded compliance), and the car on a track of 6 contacts (2 spare
    ones riding with the rearmost wheelset)."""
    ours, theirs = (_run(tmp_path, vehicle, 2000, "plain", loop) for loop in (True, False))
    assert ours["loop"] == "FmiLoop" and theirs["loop"] == "NoneType"  # (each ran the loop it was meant to)
    assert ours["shifted"] and ours["steps_done"] == 2000
    _assert_same(ours, theirs)


def test_checkpoint_taken_in_the_loop_resumes_bit_for_bit(tmp_path):
    """A checkpoint after 1,000 steps made in the loop, restored into freshly started FMUs, and
    1,000 more steps in the loop: the records equal those of the uninterrupted Python loop."""
    resumed, whole = _run(tmp_path, "car", 2000, "checkpoint", True), _run(tmp_path, "car", 2000, "plain", False)
    assert resumed["loop"] == "FmiLoop FmiLoop"
    _assert_same(resumed, whole)


@pytest.mark.parametrize("case, who", [("reject-vehicle", "vehicle"), ("reject-track", "track")])
def test_a_rejected_step_stops_the_loop_with_the_python_error(case, who, tmp_path):
    """A non-finite force before step 1,001: the FMU rejects that step in the loop as in Python;
    the error (where the run stopped, the FMU's logged message) and everything recorded before it
    are the same."""
    ours, theirs = (_run(tmp_path, "car", 2000, case, loop) for loop in (True, False))
    assert ours["loop"].startswith("FmiLoop") and theirs["loop"].startswith("NoneType")
    message = str(ours["message"])
    assert message.startswith(f"step 1001 (t = 0.1001 s): {who} rejected the step") and "nan" in message, message
    assert ours["steps_done"] == 1000
    _assert_same(ours, theirs)
