"""Issue 27: bad input and environment around ``vtim run`` exit 2 with one line and leave
nothing half-written; a foreign, corrupt or shifted checkpoint is refused.

The command-line cases run through ``orchestrator.cli.main`` in children forked from one
Python process (the driver of tests/test_bad_input.py), so they cost one interpreter start.
"""
from __future__ import annotations

import fcntl
import json
import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import h5py
import pytest

from test_bad_input import DRIVER

ENV = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}


def _drive(cwd: Path, cases: list, env: dict | None = None) -> dict:
    (cwd / "errs").mkdir(exist_ok=True)
    out = subprocess.run([sys.executable, "-c", DRIVER], input=json.dumps(cases), capture_output=True, text=True,
                         cwd=cwd, env={**os.environ, **ENV, **(env or {})}, timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    return {name: (status, err) for name, status, err in json.loads(out.stdout)}


def _one_line(status: int, err: str, expected: str, code: int = 2) -> bool:
    lines = err.strip().splitlines()
    return (status == code and len(lines) == 1 and lines[0].startswith("vtim: error: ") and expected in lines[0]
            and "Traceback" not in err)


def _check(results: dict, expected: dict) -> None:
    failures = [f"{name}: exit {results[name][0]}, stderr {results[name][1]!r}, expected {fragment!r}"
                for name, fragment in expected.items() if not _one_line(*results[name], fragment)]
    assert not failures, "\n".join(failures)


# (name, argv, what the one line must say)
CLI_CASES = [
    ("argparse-float", ["run", "--distance", "abc"], "vtim run: argument --distance: invalid float value: 'abc'"),
    ("argparse-command", ["fly"], "vtim: argument command: invalid choice: 'fly'"),
    ("argparse-missing", ["study"], "vtim study: the following arguments are required: study"),
    ("out-is-a-file", ["run", "--out", "afile"], "result folder afile exists already"),
    ("build-contacts", ["build", "track", "--n-contacts", "10000"],
     "build option n_contacts = 10000 of FMU 'track' is not allowed: must be a whole number from 1 to 64"),
    ("build-cars", ["build", "train", "--n-cars", "1000"], "build option n_cars = 1000 of FMU 'train' is not allowed"),
    ("build-dest-file", ["build", "car", "--dest", "afile"], "--dest afile cannot take the FMUs: afile"),
]


def test_command_line_and_environment_faults_exit_2_with_one_line_and_nothing_written(tmp_path, build):
    build("car")
    (tmp_path / "afile").write_text("not a folder")
    before = set(os.listdir(tmp_path))
    results = _drive(tmp_path, [[name, argv] for name, argv, _ in CLI_CASES])
    _check(results, {name: expected for name, _, expected in CLI_CASES})
    assert set(os.listdir(tmp_path)) == before | {"errs"}


@pytest.mark.parametrize("variable", ["VTIM_CACHE", "HOME"])
def test_a_cache_or_home_that_is_a_file_exits_2_naming_it(tmp_path, variable):
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    env = {variable: str(blocker)}
    if variable == "HOME":
        env["VTIM_CACHE"] = ""
    cases = [["run", ["run", "--no-progress", "--distance", "1", "--out", "out"]]]
    results = _drive(tmp_path, cases, env)
    _check(results, {"run": f"the FMU cache {blocker}"})
    assert not (tmp_path / "out").exists()


# -- resume: a checkpoint of another run, of a shifted position, a broken results.h5 ------------------
def _interrupted(cwd: Path, name: str, distance: str) -> Path:
    """A monolithic run stopped by SIGINT once its first checkpoint exists (exit 130, a
    checkpoint to go on from). It would take minutes uninterrupted; the wait is for a state."""
    (cwd / "nop.toml").write_text("[output]\nplots = false\n")
    proc = subprocess.Popen([sys.executable, "-m", "orchestrator.cli", "run", "nop.toml", "--no-progress", "--coupling",
                             "monolithic", "--distance", distance, "--checkpoint-every", "1e-3", "--out", name],
                            cwd=cwd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            env={**os.environ, **ENV})
    checkpoint = cwd / name / "checkpoint.npz"
    while not checkpoint.exists():
        assert proc.poll() is None, proc.stderr.read()
        os.sched_yield()
    proc.send_signal(signal.SIGINT)
    assert proc.wait(timeout=120) == 130, proc.stderr.read()
    return cwd / name


@pytest.fixture(scope="module")
def interrupted(tmp_path_factory):
    base = tmp_path_factory.mktemp("resume")
    return base, _interrupted(base, "a", "20000"), _interrupted(base, "b", "30000")


def _edit_checkpoint(folder: Path, **changes) -> None:
    from orchestrator.results import checkpoint

    data = checkpoint.decode((folder / checkpoint.FILE).read_bytes())
    data.update(changes)
    (folder / checkpoint.FILE).write_bytes(checkpoint.encode(data))


def test_resume_refuses_a_foreign_shifted_or_broken_checkpoint(interrupted, tmp_path):
    base, a, b = interrupted

    def copy(name):
        shutil.copytree(a, tmp_path / name)
        return tmp_path / name

    shutil.copyfile(b / "checkpoint.npz", copy("foreign") / "checkpoint.npz")
    _edit_checkpoint(copy("far"), next_step=10**9)
    _edit_checkpoint(copy("behind"), next_step=1)
    _edit_checkpoint(copy("old-version"), version=2)
    (copy("no-results") / "results.h5").unlink()
    truncated = copy("truncated") / "results.h5"
    truncated.write_bytes(truncated.read_bytes()[:4096])
    busy = copy("busy")
    expected = {
        "foreign": "checkpoint.npz belongs to another run than",
        "far": "next_step = 1000000000 with",
        "behind": "next_step = 1 with",
        "old-version": "checkpoint.npz is not a vtim checkpoint of version 3 (version 2)",
        "no-results": "results.h5 cannot be read",
        "truncated": "results.h5 cannot be read",
        "busy": "another vtim process is writing into it",
    }
    states = {name: (tmp_path / name / "results.h5").read_bytes() if (tmp_path / name / "results.h5").exists() else None
              for name in expected}
    fd = os.open(busy / ".vtim.lock", os.O_RDWR | os.O_CREAT)
    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)  # another resume of the same folder, as it runs
    try:
        results = _drive(tmp_path, [[name, ["run", "--no-progress", "--resume", name]] for name in expected])
    finally:
        os.close(fd)
    _check(results, expected)
    for name, data in states.items():  # nothing changed: results.h5 as it was
        path = tmp_path / name / "results.h5"
        assert (path.read_bytes() if path.exists() else None) == data, name
    with h5py.File(a / "results.h5") as f:
        assert not f.attrs["complete"]


# -- export: what vtim run refuses never reaches a system file ------------------------------------------
EXPORT_CASES = [
    ("unknown-param", "[track]\nparameters = { no_such_param = 1.0 }\n",
     "track.parameters.no_such_param is not a parameter of the track FMU"),
    ("element-length-0", "[track]\nparameters = { element_length = 0.0 }\n", "element_length = 0.0 is not allowed"),
    ("rail-E-negative", "[track]\nparameters = { rail_E = -1.0 }\n", "rail_E = -1.0 is not allowed: must be a finite"),
    ("vehicle-mass-negative", "[vehicle]\nparameters = { M_c = -5.0 }\n", "M_c"),
    ("1000-km", "[run]\ndistance_m = 1e6\n", "more than the limit of 20,000,000 for a system file"),
    ("random-bytes-fmu", '[vehicle]\nmodel = "rnd.fmu"\n', "rnd.fmu is not a readable FMU"),
]


@pytest.mark.parametrize("fmt, dest", [("ssp", "{}.ssp"), ("osp", "{}"), ("fmu", "{}.fmu")])
def test_export_refuses_what_vtim_run_refuses_with_one_line_and_nothing_written(tmp_path, build, fmt, dest):
    build("car"), build("track-contact")
    (tmp_path / "rnd.fmu").write_bytes(os.urandom(5000))
    for name, text, _ in EXPORT_CASES:
        (tmp_path / f"{name}.toml").write_text(text)
    before = set(os.listdir(tmp_path))
    results = _drive(tmp_path, [[name, ["export", fmt, f"{name}.toml", "--dest", dest.format(name)]]
                                for name, _, _ in EXPORT_CASES])
    _check(results, {name: expected for name, _, expected in EXPORT_CASES})
    assert set(os.listdir(tmp_path)) == before | {"errs"}


def test_the_bundled_rail_is_sampled_at_what_a_step_resolves(tmp_path):
    """1 cm, or a tenth of a step's travel where that is more: the master reads the rail once a step."""
    from orchestrator.contact_track import SAMPLE_DX_M, sample_spacing
    from orchestrator.scenario import Scenario

    assert sample_spacing(Scenario()) == SAMPLE_DX_M  # 350 km/h, 1e-4 s: 9.7 mm a step
    coarse = Scenario(dt_s=2e-3, distance_m=100.0)
    assert sample_spacing(coarse) == pytest.approx(0.1 * coarse.speed_m_s * 2e-3)
