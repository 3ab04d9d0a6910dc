"""SIGKILL a run after a checkpoint, then ``vtim run --resume``: results.h5 and summary.json
equal an uninterrupted run's bit for bit (feedthrough and rollback; monolithic in-process)."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import h5py
import numpy as np
import pytest

TIMING = {"wall_time_s", "peak_rss_mb", "resumed_at_step"}  # not results: they differ by nature


def _cli(*args, cwd):
    (cwd / "nop.toml").write_text("[output]\nplots = false\n")
    scenario = () if "--resume" in args else ("nop.toml",)
    return subprocess.Popen([sys.executable, "-m", "orchestrator.cli", "run", "--no-progress", *scenario, *args], cwd=cwd,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, "OPENBLAS_NUM_THREADS": "1"})


def _read(folder):
    with h5py.File(folder / "results.h5") as f:
        data = {name: f[name][:] for name in f}
        complete = bool(f.attrs["complete"])
    return data, complete, json.loads((folder / "summary.json").read_text())


# distances: runs long enough (> 2 s of stepping with the compiled kernels) to be killed past a checkpoint
@pytest.mark.parametrize("coupling, distance", [("feedthrough", "300"), ("rollback", "40"), ("monolithic", "400")])
def test_killed_run_resumed_gives_the_uninterrupted_results_bit_for_bit(coupling, distance, tmp_path, build):
    build("car"), build("track")
    common = ("--distance", distance, "--coupling", coupling, "--checkpoint-every", "0.3")
    whole = _cli(*common, "--out", "whole", cwd=tmp_path)
    assert whole.wait(timeout=600) == 0, whole.stderr.read()
    killed = _cli(*common, "--out", "killed", cwd=tmp_path)
    checkpoint = tmp_path / "killed" / "checkpoint.npz"
    deadline = time.monotonic() + 300
    while not checkpoint.exists() and killed.poll() is None and time.monotonic() < deadline:
        time.sleep(0.02)
    time.sleep(0.5)  # past the checkpoint: steps are made and then lost with the kill
    killed.send_signal(signal.SIGKILL)
    assert killed.wait(timeout=60) == -signal.SIGKILL, "the run ended before it could be killed: make it longer"
    resumed = _cli("--resume", "killed", cwd=tmp_path)
    assert resumed.wait(timeout=600) == 0, resumed.stderr.read()
    a, complete_a, summary_a = _read(tmp_path / "whole")
    b, complete_b, summary_b = _read(tmp_path / "killed")
    assert complete_a and complete_b and summary_b["resumed_at_step"] > 0
    assert a.keys() == b.keys()
    for name in a:
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)
    assert {k: v for k, v in summary_a.items() if k not in TIMING} == {k: v for k, v in summary_b.items() if k not in TIMING}
    assert not checkpoint.exists()  # a complete run keeps no checkpoint


def test_resume_refuses_a_complete_run(tmp_path, build):
    build("car"), build("track")
    run = _cli("--distance", "3", "--coupling", "monolithic", "--out", "done", cwd=tmp_path)
    assert run.wait(timeout=300) == 0
    again = _cli("--resume", "done", cwd=tmp_path)
    assert again.wait(timeout=300) == 2 and "the run is complete" in again.stderr.read()


def test_checkpoint_encoding_round_trips_exactly_and_loads_no_pickle():
    """The checkpoint format: what a run's state is made of comes back equal (bit for bit, with
    its types), and a file that is not such an .npz (e.g. a pickle) is refused, not executed."""
    import pickle

    import numpy as np
    import pytest

    from orchestrator.results import checkpoint
    from orchestrator.results.writer import RunningStats

    stats = RunningStats(12.5)
    stats.f_max = np.float64(1.25e5)
    value = {"next_step": 7, "x": np.linspace(0.0, 1.0, 5), "state": b"\x00\xffjson", "t": 0.1 + 0.2,
             "nested": [(1, None, "a"), {"inf": float("inf")}], 3: np.int64(4), "stats": stats}
    back = checkpoint.decode(checkpoint.encode(value))
    assert back["x"].tobytes() == value["x"].tobytes() and back["state"] == value["state"]
    assert back["t"] == value["t"] and back["nested"] == [(1, None, "a"), {"inf": float("inf")}]
    assert back[3] == 4 and type(back[3]) is np.int64
    assert type(back["stats"]) is RunningStats and vars(back["stats"]) == vars(stats)
    with pytest.raises(TypeError, match="cannot hold"):
        checkpoint.encode({"f": print})
    with pytest.raises(ValueError):
        checkpoint.decode(pickle.dumps({"next_step": 7}))


_RESTORE = r"""
import json, os, sys
import numpy as np
from orchestrator.coupling.driver import Coupler, open_pair
from orchestrator.results import checkpoint
from orchestrator.run import _monolithic_cores, resolve_fmu, track_options
from orchestrator.scenario import from_dict, make_irregularity

coupling, first, count = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
scenario = from_dict({"track": {"parameters": {"rho_infinity": 1.0}}, "run": {"coupling": coupling}})
rail = make_irregularity(scenario, behind_m=30.0)
vehicle_fmu = track_fmu = None
if coupling != "monolithic":
    vehicle_fmu = resolve_fmu(scenario.vehicle, scenario.vehicle_build, scenario.fmus)
    track_fmu = resolve_fmu(scenario.track, track_options(scenario), scenario.fmus)

def coupler():
    if coupling == "monolithic":
        return Coupler(coupling, scenario.hertz(), rail, scenario.dt_s, cores=_monolithic_cores(scenario)[0])
    pair = open_pair(vehicle_fmu, track_fmu, speed=scenario.vehicle_speed, x_start=scenario.x_start_m, scheme=coupling,
                     vehicle_parameters=scenario.vehicle_parameters, track_parameters=scenario.track_parameters)
    return Coupler(coupling, scenario.hertz(), rail, scenario.dt_s, pair=pair)

def steps(c, k, n):
    rows = []
    c.advance(k, n, np.ones(n, dtype=bool), lambda data: rows.append(np.concatenate([data.force, data.rail_z, data.wheel_z])))
    return np.array(rows)

whole = coupler()
steps(whole, 0, first)
saved = checkpoint.decode(checkpoint.encode(checkpoint.coupler_state(whole)))  # through the file format
equilibrium = saved["scheme"]["models"][1]["load_response"] is not None if coupling == "monolithic" else None
expected = steps(whole, first, count)
resumed = coupler()
checkpoint.restore_coupler(resumed, saved)
got = steps(resumed, first, count)
print(json.dumps({"equal": bool(np.array_equal(expected, got)), "difference": float(np.abs(expected - got).max()),
                  "equilibrium": equilibrium}))
sys.stdout.flush()
os._exit(0)
"""


@pytest.mark.parametrize("coupling", ["monolithic", "feedthrough"])
def test_restored_state_steps_bit_for_bit_from_an_equilibrium_step_of_a_newmark_track(coupling, build):
    """The throwaway step of ``checkpoint.restore_coupler``: a Newmark track (rho_infinity = 1)
    steps from equilibrium with K_eff⁻¹·f of its committed forces kept from the last step; a
    model that has not stepped yet has no stepper to keep it for, so a state restored into it
    would make the next step a full one (the same up to round-off, not bit for bit). Saved after
    step 500 (a step from equilibrium: no window shift, not a 1000th full step), through the
    checkpoint's file format, restored into a fresh coupler and stepped 300 more: forces, rail
    and wheel heights equal the uninterrupted coupler's bit for bit. (The default
    generalised-alpha track takes no such shortcut; the killed-run test above covers it.)"""
    build("car"), build("track")
    done = subprocess.run([sys.executable, "-c", _RESTORE, coupling, "500", "300"], capture_output=True, text=True,
                          timeout=600, env={**os.environ, "OPENBLAS_NUM_THREADS": "1"})
    assert done.returncode == 0, done.stderr[-2000:]
    result = json.loads(done.stdout.strip().splitlines()[-1])
    assert result["equilibrium"] in (True, None)  # the case the throwaway step is for (monolithic: checked)
    assert result["equal"], f"max difference {result['difference']:.3g}"
