"""SIGINT and SIGTERM at random moments of co-simulated runs (subprocesses): exit 130 / 143,
one line on stderr, results.h5 readable, marked incomplete, and holding every step up to the
last one completed, equal to an uninterrupted run's; no file left in the temp folder after
exit 0, 1, 2, 130 or 143."""
from __future__ import annotations

import os
import random
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import numpy as np
import pytest

DISTANCE = "300"  # 30,858 steps: a few seconds of stepping (feedthrough with the FMUs, ≈ 65 µs a step)
EXITING_S = 0.3  # exit 0 this soon after the signal: it came as the process was exiting (see below)


def _env(temp: Path) -> dict:
    return {**os.environ, "TMPDIR": str(temp), "OPENBLAS_NUM_THREADS": "1"}


def _vtim(*args, cwd, temp, **kw):
    """``vtim run`` of the default scenario without plots (``nop.toml`` in ``cwd``), or of another one."""
    if not any(a.endswith(".toml") for a in args):
        args = ("nop.toml", *args)
    return subprocess.Popen([sys.executable, "-m", "orchestrator.cli", "run", "--no-progress", *args], cwd=cwd,
                            env=_env(temp), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, **kw)


@pytest.fixture(scope="module")
def reference(tmp_path_factory, build):
    build("car"), build("track")
    folder = tmp_path_factory.mktemp("signals")
    (folder / "nop.toml").write_text("[output]\nplots = false\n")
    temp = folder / "tmp"
    temp.mkdir()
    started = time.monotonic()
    proc = _vtim("--distance", DISTANCE, "--out", "ref", cwd=folder, temp=temp)
    _, err = proc.communicate(timeout=600)
    duration = time.monotonic() - started
    assert proc.returncode == 0, err
    assert os.listdir(temp) == []  # exit 0 leaves nothing in the temp folder
    with h5py.File(folder / "ref" / "results.h5") as f:
        return folder, {name: f[name][:] for name in f}, duration


@pytest.mark.parametrize("signum", [signal.SIGINT] * 5 + [signal.SIGTERM] * 5,
                         ids=[f"SIGINT-{i}" for i in range(5)] + [f"SIGTERM-{i}" for i in range(5)])
def test_signal_at_a_random_moment_keeps_every_completed_step(reference, signum, tmp_path):
    folder, ref, duration = reference
    temp = tmp_path / "tmp"
    temp.mkdir()
    # vtim's start-up (imports), set-up (FMUs, static start) or stepping; not the first 0.5 s, the
    # interpreter's own start-up before vtim's code runs, where the default action applies. The
    # reference's time includes first-run costs: a run that ends before its moment tested nothing,
    # so it is made again with a moment drawn within the time it took.
    # A signal that reaches the process after it has settled its exit status (its last check
    # and os._exit, with the process's teardown, take tens of ms) cannot be reported: exit 0
    # within EXITING_S of the signal is such a run, made again; a signal lost earlier (the run
    # going on to the end) fails below.
    for _ in range(5):
        proc = _vtim("--distance", DISTANCE, "--out", str(tmp_path / "run"), cwd=folder, temp=temp)
        moment = random.uniform(0.5, 0.9 * duration)
        try:
            proc.communicate(timeout=moment)
        except subprocess.TimeoutExpired:
            sent = time.monotonic()
            proc.send_signal(signum)
            _, err = proc.communicate(timeout=300)
            if proc.returncode != 0 or time.monotonic() - sent > EXITING_S:
                break
        assert proc.returncode == 0
        duration = moment
        shutil.rmtree(tmp_path / "run")
    else:
        pytest.fail("every run ended before its signal")
    lines = err.strip().splitlines()
    name = signal.Signals(signum).name
    assert proc.returncode == 128 + signum and len(lines) == 1 and f"interrupted ({name})" in lines[0], err
    assert os.listdir(temp) == []  # the unzipped FMUs removed on exit 130 / 143 too
    results = tmp_path / "run" / "results.h5"
    if not results.exists():  # stopped before the first step
        assert "nothing written" in lines[0] and not (tmp_path / "run").exists()
        return
    with h5py.File(results) as f:
        if f.attrs["complete"]:  # the signal came after the last step: the whole run, and the line says so
            assert "after the last step" in lines[0]
            for key, values in ref.items():
                np.testing.assert_array_equal(f[key][:], values[:], err_msg=key)
            return
        assert not f.attrs["complete"]
        note = f.attrs["note"]
        done = int(note.split("after step ")[1].split()[0])
        assert note.startswith(f"incomplete: interrupted by {name}")
        assert f["t"].shape == (done,)  # every completed step: none lost (the buffer is flushed)
        for key, values in ref.items():  # and they are the uninterrupted run's, bit for bit
            np.testing.assert_array_equal(f[key][:], values[:done], err_msg=key)
    assert (tmp_path / "run" / "checkpoint.npz").exists()  # and it can go on from there


def test_no_file_left_in_the_temp_folder_after_a_failed_run_or_bad_input(reference, tmp_path):
    folder = reference[0]
    temp = tmp_path / "tmp"
    temp.mkdir()
    (tmp_path / "fail.toml").write_text("[run]\ndistance_m = 20\n[output]\nplots = false\n[track]\nparameters = { pad_stiffness = 1.0 }\n")
    (tmp_path / "bad.toml").write_text("[track]\nparameters = { n_contacts = 8 }\n")
    for scenario, status in (("fail.toml", 1), ("bad.toml", 2)):
        proc = _vtim(str(tmp_path / scenario), "--out", str(tmp_path / f"out-{status}"), cwd=folder, temp=temp)
        _, err = proc.communicate(timeout=300)
        errors = [line for line in err.strip().splitlines() if not line.startswith("vtim: warning: ")]
        assert proc.returncode == status and len(errors) == 1, err  # (pad_stiffness = 1 is also warned about)
        assert os.listdir(temp) == []
    assert (tmp_path / "out-1" / "results.h5").exists() and not (tmp_path / "out-2").exists()


def test_two_runs_into_the_same_folder_at_once_one_wins_the_other_exits_2(reference, tmp_path):
    folder = reference[0]
    procs = [_vtim("--distance", "5", "--out", str(tmp_path / "same"), cwd=folder, temp=tmp_path) for _ in range(2)]
    outcomes = sorted((p.wait(timeout=300), p.stderr.read()) for p in procs)
    assert [status for status, _ in outcomes] == [0, 2], outcomes
    assert "exists already" in outcomes[1][1] and len(outcomes[1][1].strip().splitlines()) == 1
    assert (tmp_path / "same" / "summary.json").exists()  # the winner's folder is intact


def test_default_run_folders_are_unique_within_a_second():
    from orchestrator.cli import run_stamp

    stamps = {run_stamp() for _ in range(200)}
    assert len(stamps) == 200


# `vtim run` (monolithic, 5 m) whose clean-up before the exit waits: it writes `cleaning` and
# sleeps, so that the test's signal lands there for sure.
SLOW_EXIT = r"""
import sys, time
from pathlib import Path
from orchestrator import cli
from orchestrator.fmus import instance as fmi
remove = fmi.remove_extracted
def slow():
    Path(sys.argv[-1]).write_text("")
    time.sleep(1.0)
    remove()
fmi.remove_extracted = slow
cli.main(sys.argv[1:-1])
"""


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_a_signal_during_the_clean_up_before_the_exit_is_not_lost(signum, tmp_path):
    """Signals are not acted on while vtim removes what it unzipped (nothing may cut that), but one
    that comes then still gives 128 + signal and the line saying the run is complete: a caller
    that sent it learns it came after the end, instead of seeing a plain exit 0."""
    (tmp_path / "s.toml").write_text('[run]\ndistance_m = 5.0\ncoupling = "monolithic"\n[output]\nplots = false\n')
    marker = tmp_path / "cleaning"
    proc = subprocess.Popen([sys.executable, "-c", SLOW_EXIT, "run", str(tmp_path / "s.toml"), "--out",
                             str(tmp_path / "run"), "--no-progress", str(marker)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while not marker.exists() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.02)
    assert marker.exists(), proc.communicate()[1]
    proc.send_signal(signum)
    _, err = proc.communicate(timeout=60)
    lines = err.strip().splitlines()
    name = signal.Signals(signum).name
    assert proc.returncode == 128 + signum and len(lines) == 1, err
    assert f"interrupted ({name}) after the last step, while exiting: the run is complete" in lines[0]
    with h5py.File(tmp_path / "run" / "results.h5") as f:
        assert f.attrs["complete"]
