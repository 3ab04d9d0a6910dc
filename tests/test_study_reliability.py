"""Issue 27, studies: keys that conflict or name a section are refused, case counts are bounded
before the cases are made, the name is a safe folder, one study per folder, a folder of another
study file is refused, a corrupt case record means the case runs again, SIGINT and SIGTERM stop
a study (also one started in the background) with 130 and 143."""
from __future__ import annotations

import fcntl
import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from orchestrator.study import spec
from orchestrator.study.engine import Case, case_hash, complete

BASE = "[base]\nrun = { distance_m = 200, coupling = 'monolithic' }\noutput = { plots = false }\n"

REFUSED = [
    ("[sweep]\n'run.speed_kmh' = [300]\n'run.speed_m_s' = [80]\n",
     "sweep keys run.speed_kmh and run.speed_m_s both set one quantity"),
    ("[sweep]\n'run.distance_m' = [100]\n'run.duration_s' = [1]\n", "run.distance_m and run.duration_s both set"),
    ("[sweep]\nrun.speed_kmh = [300]\n'run.speed_kmh' = [350]\n", "sweep key run.speed_kmh is given twice"),
    ("[sweep]\nrun = [{ distance_m = 100 }, { distance_m = 200 }]\n", "sweep key run is not allowed: sweep one value"),
    ("[sweep]\n'vehicle.parameters' = [{ M_c = 3e4 }]\n", "sweep key vehicle.parameters is not allowed"),
    ("[sweep]\n'run.speed_kmh' = { start = 1, stop = 1e7, num = 10000000 }\n",
     "the study has 10,000,000 cases, more than the limit of 10,000"),
    ("[sweep]\n'run.speed_kmh' = { start = 1, stop = 10000001, step = 1 }\n", "the study has 10,000,001 cases"),
    ("[sweep]\n'run.speed_kmh' = { start = 100, stop = 400, num = 4000 }\n"
     "'track.parameters.pad_stiffness' = { start = 3e7, stop = 9e7, num = 3000 }\n", "the study has 12,000,000 cases"),
    ("[ensemble]\nseeds = 10000000\n", "the study has 10,000,000 cases"),
    ("[study]\nname = '..'\n", "study.name = '..' is not allowed: must be a folder name"),
    ("[study]\nname = '.'\n", "study.name = '.' is not allowed"),
    ("[study]\nname = 'a/../../b'\n", "study.name = 'a/../../b' is not allowed"),
    ("[study]\nname = 'x\\u0000y'\n", "is not allowed: must be a folder name"),
]


def _file(tmp_path: Path, body: str, name: str = "study.toml") -> Path:
    path = tmp_path / name
    path.write_text(BASE + body if "[base]" not in body else body)
    return path


@pytest.mark.parametrize("body, message", REFUSED, ids=[m[:40] for _, m in REFUSED])
def test_bad_sweeps_counts_and_names_are_refused_naming_them(tmp_path, body, message):
    with pytest.raises(spec.StudyError) as info:
        spec.load(_file(tmp_path, body), check_cases=False)
    assert message in str(info.value) and "\n" not in str(info.value)


def test_the_case_limit_is_raised_by_a_flag_and_counts_what_load_makes(tmp_path):
    path = _file(tmp_path, "[sweep]\n'run.speed_kmh' = { start = 100, stop = 400, num = 30 }\n[ensemble]\nseeds = 4\n")
    with pytest.raises(spec.StudyError, match="the study has 120 cases, more than the limit of 100"):
        spec.load(path, check_cases=False, max_cases=100)
    assert len(spec.load(path, check_cases=False, max_cases=120).cases) == 120  # the count is the cases made


def test_a_study_file_beyond_the_size_limit_is_refused_before_it_is_parsed(tmp_path):
    path = tmp_path / "big.toml"
    path.write_text(BASE + "[sweep]\n'run.speed_kmh' = [" + ", ".join(["300"] * 300_000) + "]\n")
    with pytest.raises(spec.StudyError, match=f"study file {path} is [0-9,]+ bytes, more than the limit of 1,000,000"):
        spec.load(path, check_cases=False)


def test_statistics_that_leave_less_than_half_a_case_are_warned_about(tmp_path):
    path = _file(tmp_path, "[sweep]\n'output.statistics_from_m' = [50, 150]\n")
    with pytest.warns(UserWarning, match=r"in 1 of 2 cases \(first case-002\) the statistics start after 150 m "
                                          r"\(output.statistics_from_m\) of a 200 m run"):
        spec.check(spec.load(path, check_cases=False))


def test_a_corrupt_case_record_or_summary_means_the_case_runs_again(tmp_path):
    case = Case("case-001", {"run": {"distance_m": 1.0}})
    digest = case_hash(case)
    folder = tmp_path / "case-001"
    folder.mkdir()
    good = {"id": "case-001", "digest": digest, "status": "ok"}
    for record, summary in ((good, "{}"), ("[1, 2]", "{}"), ('{"id": "case-0', "{}"), (good, '{"distance_m": 1'),
                            (good, "[]"), ({**good, "id": "case-002"}, "{}")):
        (folder / "case.json").write_text(record if isinstance(record, str) else json.dumps(record))
        (folder / "summary.json").write_text(summary)
        found = complete(folder, digest)
        assert (found is not None) == (record is good and summary == "{}"), (record, summary)


def test_one_study_per_folder_and_a_folder_of_another_study_file_is_refused(tmp_path):
    from orchestrator.errors import HostEnvironmentError
    from orchestrator.results.lock import LOCK, release
    from orchestrator.study.runner import claim_out

    first = spec.load(_file(tmp_path, "[sweep]\n'run.speed_kmh' = [300, 350, 400]\n", "one.toml"), check_cases=False)
    other = spec.load(_file(tmp_path, "[sweep]\n'run.speed_kmh' = [300]\n", "two.toml"), check_cases=False)
    out = tmp_path / "out"
    claim_out(out, first)
    release(out)
    for case in ("case-001", "case-003", "case-099"):  # case-099 is no case of this study
        (out / "cases" / case).mkdir(parents=True)
    claim_out(out, first)  # the same study again (a resume): its stale case folder is removed
    release(out)
    assert sorted(p.name for p in (out / "cases").iterdir()) == ["case-001", "case-003"]
    with pytest.raises(spec.StudyError, match=f"--out {out} holds the study 'one' of .*one.toml, not 'two'"):
        claim_out(out, other)
    fd = os.open(out / LOCK, os.O_RDWR)
    fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)  # another study writing into it (never waits: free now)
    try:
        with pytest.raises(HostEnvironmentError, match="another vtim process is writing into it"):
            claim_out(out, first)
    finally:
        os.close(fd)


def _vtim(*args, cwd, **kwargs):
    return subprocess.run([sys.executable, "-m", "orchestrator.cli", *args], capture_output=True, text=True,
                          cwd=cwd, timeout=300, **kwargs)


def test_workers_beyond_the_machine_exit_2_with_one_line_and_nothing_written(tmp_path):
    path = _file(tmp_path, "")
    proc = _vtim("study", str(path), "--out", "out", "--workers", "100000", cwd=tmp_path)
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2 and len(lines) == 1, proc.stderr
    assert lines[0].startswith("vtim: error: --workers = 100000 is not allowed: must be a whole number from 1 to ")
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("signum, background", [(signal.SIGTERM, False), (signal.SIGINT, True)])
def test_a_signal_stops_a_study_with_its_status_however_it_was_started(tmp_path, signum, background):
    """SIGTERM → 143; SIGINT to a study started as a shell's background job (SIGINT ignored from
    its start) → 130; no leaked-semaphore warning. The signal is sent once the cases run."""
    path = _file(tmp_path, "[base]\nrun = { distance_m = 30000, coupling = 'monolithic' }\noutput = { plots = false }\n"
                           "[ensemble]\nseeds = 2\n")

    def ignore_sigint():
        signal.signal(signal.SIGINT, signal.SIG_IGN)

    proc = subprocess.Popen([sys.executable, "-m", "orchestrator.cli", "study", str(path), "--out", "out",
                             "--workers", "1", "--no-progress"], cwd=tmp_path, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, preexec_fn=ignore_sigint if background else None)
    for line in proc.stdout:  # wait for the state: the cases are submitted
        if line.startswith("study study: 2 cases"):
            break
    proc.send_signal(signum)
    _, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 128 + signum, stderr
    assert f"vtim: interrupted ({signal.Signals(signum).name})" in stderr and "--resume" in stderr
    assert "leaked semaphore" not in stderr and "Traceback" not in stderr, stderr


def test_every_refused_study_exits_2_with_one_line_and_writes_nothing(tmp_path):
    """The refusals above through the command line (``vtim study``), before any cluster starts."""
    from test_bad_input import DRIVER

    cases = []
    for i, (body, _) in enumerate(REFUSED):
        _file(tmp_path, body, f"s{i}.toml")
        cases.append([f"s{i}", ["study", f"s{i}.toml", "--out", f"out{i}", "--no-progress"]])
    (tmp_path / "errs").mkdir()
    before = set(os.listdir(tmp_path))
    out = subprocess.run([sys.executable, "-c", DRIVER], input=json.dumps(cases), capture_output=True, text=True,
                         cwd=tmp_path, timeout=300, env={**os.environ, "OPENBLAS_NUM_THREADS": "1"})
    assert out.returncode == 0, out.stderr[-2000:]
    failures = []
    for (name, status, err), (_, message) in zip(json.loads(out.stdout), REFUSED):
        lines = err.strip().splitlines()
        if not (status == 2 and len(lines) == 1 and lines[0].startswith("vtim: error: ") and message in lines[0]):
            failures.append(f"{name}: exit {status}, {err!r}, expected {message!r}")
    assert not failures, "\n".join(failures)
    assert set(os.listdir(tmp_path)) == before and not (tmp_path / "studies").exists()
