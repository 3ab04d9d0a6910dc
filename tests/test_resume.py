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
