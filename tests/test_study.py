"""``vtim study`` (orchestrator/study): study files, the Dask engine, tables and statistics.

The engine tests run real ``vtim study`` processes: once on a LocalCluster it starts, and on a
cluster this module starts as separate processes (``dask scheduler`` and two ``dask worker``,
each worker in its own folder with its own TMPDIR, so nothing is shared with the study's
folder but the network). Cases are short (50 m; ``coupling = "monolithic"`` where the test is
about the engine) so that the whole module takes about a minute and a half on two cores.
"""
from __future__ import annotations

import json
import math
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from orchestrator.scenario import from_dict, from_toml
from orchestrator.study import spec, table
from orchestrator.study.engine import Case, case_hash, complete

# ---------------------------------------------------------------- helpers

GRID = """
[study]
name = "grid"

[base]
run = { distance_m = 50, coupling = "monolithic" }
output = { statistics_from_m = 10, plots = false }

[sweep]
"run.speed_kmh" = [300, 350]
track.parameters.pad_stiffness = [4e7, 8e7]

[ensemble]
seeds = 2
"""

# run-to-run noise: the process's memory, and the table's own wall time
NOT_REPRODUCIBLE = {"peak_rss_mb", "wall_time_s"}


def vtim(*args, cwd, timeout=300, **kwargs):
    return subprocess.run([sys.executable, "-m", "orchestrator.cli", *args], capture_output=True, text=True,
                          cwd=cwd, timeout=timeout, **kwargs)


def study_file(folder: Path, text: str, name: str = "study.toml") -> Path:
    path = folder / name
    path.write_text(text)
    return path


def reproducible(rows):
    return [{k: v for k, v in row.items() if k not in NOT_REPRODUCIBLE} for row in rows]


# ---------------------------------------------------------------- study files


def test_grid_zip_ranges_and_seeds_expand_in_order(tmp_path):
    path = study_file(tmp_path, """
[base]
run = { distance_m = 200, speed_m_s = 80.0 }
[sweep]
"run.speed_kmh" = { start = 200, stop = 300, step = 50 }
track.parameters.pad_stiffness = { start = 3e7, stop = 1.2e8, num = 4 }
[ensemble]
seeds = [5, 9]
""")
    study = spec.load(path)
    assert study.keys == ("run.speed_kmh", "track.parameters.pad_stiffness") and study.seeds == (5, 9)
    assert len(study.cases) == 3 * 4 * 2
    first, second, third = study.cases[:3]
    assert first.values == {"run.speed_kmh": 200, "track.parameters.pad_stiffness": 3e7} and first.seed == 5
    assert second.values == first.values and second.seed == 9
    assert third.values["track.parameters.pad_stiffness"] == pytest.approx(6e7)
    assert [c.values["run.speed_kmh"] for c in study.cases[::8]] == [200, 250, 300]
    # the swept speed replaces the base's speed_m_s; the study's statistics start at 120 m
    s = from_dict(first.scenario)
    assert s.speed_m_s == pytest.approx(200 / 3.6) and s.statistics_from_m == spec.DEFAULT_STATISTICS_FROM_M
    assert s.irregularity == {"type": "psd", "psd": "china-ballastless", "seed": 5}
    assert s.track_parameters == {"pad_stiffness": 3e7}
    assert len({c.id for c in study.cases}) == len(study.cases)

    zipped = spec.load(study_file(tmp_path, """
[base]
run = { distance_m = 200 }
output = { statistics_from_m = 0 }
[sweep]
mode = "zip"
"run.speed_kmh" = [250, 300]
run.dt_s = [1e-4, 5e-5]
""", "zip.toml"))
    assert [c.values for c in zipped.cases] == [{"run.speed_kmh": 250, "run.dt_s": 1e-4},
                                                {"run.speed_kmh": 300, "run.dt_s": 5e-5}]
    assert zipped.cases[0].seed == 1 and from_dict(zipped.cases[0].scenario).statistics_from_m == 0


def test_base_scenario_file_with_inline_sections_over_it(tmp_path):
    (tmp_path / "base.toml").write_text('[run]\ndistance_m = 400\ncoupling = "rollback"\n[track]\n'
                                        'parameters = { continuous_slab = true }\n')
    study = spec.load(study_file(tmp_path, """
[base]
scenario = "base.toml"
run = { coupling = "monolithic" }
track.parameters = { pad_stiffness = 5e7 }
"""))
    (case,) = study.cases
    s = from_dict(case.scenario)
    assert (s.distance_m, s.coupling, s.track_parameters) == (400, "monolithic",
                                                              {"continuous_slab": True, "pad_stiffness": 5e7})
    assert case.id == "case-001" and case.values == {} and case.seed == 1


def test_content_hash_follows_the_scenario_and_the_files_it_names(tmp_path):
    record = tmp_path / "r.txt"
    record.write_text("0 0\n1 0.1\n2 0\n")
    scenario = {"run": {"distance_m": 1.0}, "irregularity": {"type": "file", "path": str(record)}}
    a = case_hash(Case("c", scenario))
    assert case_hash(Case("other-id", scenario)) == a            # the id is not content
    record.write_text("0 0\n1 0.2\n2 0\n")
    assert case_hash(Case("c", scenario)) != a                   # the record's content is
    assert case_hash(Case("c", {**scenario, "run": {"distance_m": 2.0}})) != a
    assert complete(tmp_path / "missing", a) is None


def _another(value):
    """A value of the same kind that differs from ``value`` as little as it can."""
    if isinstance(value, bool):
        return not value
    if isinstance(value, float):
        return math.nextafter(value, math.inf)       # the last bit: json keeps every digit
    if isinstance(value, int):
        return value + 1
    if isinstance(value, str):
        return {"car": "train", "track": "track-contact"}.get(value, value + "x")  # built-in names stay built-in
    return {**value, "k": _another(value.get("k", 1.0))}


SAMPLE = {"a number": 1.5, "a number > 0": 1.5, "a number >= 0": 1.5, "a whole number >= 1": 3,
          "true or false": True, "a non-empty string": "car", "a table, e.g. { name = value }": {"k": 1.0},
          "": 0.25, "a whole number >= 0": 3, "2 or 3": 2}


def _every_scenario_key():
    """(section, key, value) for every key a scenario may have (orchestrator/scenario.py's
    tables: every section, every irregularity type's keys) and every parameter of the
    built-in track and car (their dataclass fields)."""
    import dataclasses

    from fmu_track.parameters import MeshParams, TrackParams, WindowParams
    from fmu_vehicle import CarParams
    from orchestrator import scenario as sc

    builtin = {("vehicle", "model"): "car", ("track", "fmu"): "track"}  # (files: the next test)
    for section, keys in sc._SECTIONS.items():
        for key, (_, (_, allowed)) in (keys or {}).items():
            yield section, key, builtin.get((section, key), SAMPLE[allowed])
    for kind, keys in sc._IRREGULARITY_KEYS.items():
        for key, (_, allowed) in keys.items():
            if (kind, key) != ("file", "path"):
                yield "irregularity", (kind, key), SAMPLE[allowed]
    for cls in (TrackParams, MeshParams, WindowParams):
        for f in dataclasses.fields(cls):
            yield "track", ("parameters", f.name), 1.5
    for f in dataclasses.fields(CarParams):
        yield "vehicle", ("parameters", f.name), 1.5


def _scenario_with(section, key, value):
    if isinstance(key, tuple) and section == "irregularity":
        return {"run": {"distance_m": 50}, "irregularity": {"type": key[0], key[1]: value}}
    if isinstance(key, tuple):
        return {"run": {"distance_m": 50}, section: {key[0]: {key[1]: value}}}
    return {"run": {"distance_m": 50}, section: {key: value}} if section != "run" else {"run": {key: value}}


def test_every_scenario_key_and_value_changes_the_content_hash():
    """Identity rule, exhaustively: a case is run again when any scenario key is added or its
    value changes, down to the last bit of a number. What must NOT change the hash: the case
    id, the order of keys, and the path of a named file (only its content counts: below)."""
    seen = set()
    for section, key, value in _every_scenario_key():
        scenario = _scenario_with(section, key, value)
        digest = case_hash(Case("c", scenario))
        changed = case_hash(Case("c", _scenario_with(section, key, _another(value))))
        assert changed != digest, (section, key)
        without = {k: v for k, v in scenario.items() if k != section} or {"run": {}}
        assert case_hash(Case("c", without)) != digest, (section, key)
        assert case_hash(Case("other", dict(reversed(list(scenario.items()))))) == digest, (section, key)
        seen.add(digest)
    assert len(seen) > 60       # each key gives its own hash (tracks, cars, irregularities, runs, outputs)


@pytest.mark.parametrize("section, key", [("irregularity", "path"), ("vehicle", "model"), ("track", "fmu")])
def test_every_named_file_changes_the_hash_by_content_not_by_path(tmp_path, section, key):
    first, moved = tmp_path / "a" / "named.bin", tmp_path / "b" / "renamed.bin"
    for path in (first, moved):
        path.parent.mkdir()
        path.write_bytes(b"0 0\n1 0.1\n")
    table = {"type": "file", key: str(first)} if section == "irregularity" else {key: str(first)}
    scenario = {"run": {"distance_m": 50}, section: table}
    digest = case_hash(Case("c", scenario))
    assert case_hash(Case("c", {**scenario, section: {**table, key: str(moved)}})) == digest   # same bytes
    moved.write_bytes(b"0 0\n1 0.1\n ")
    assert case_hash(Case("c", {**scenario, section: {**table, key: str(moved)}})) != digest   # one byte more


def test_only_an_ok_case_folder_of_the_same_hash_is_complete_for_resume(tmp_path):
    """Resume skips a case only when its folder holds case.json (written last) for the same
    content hash, with status ok and a summary.json; a failed case runs again."""
    from orchestrator.study.engine import CASE_RECORD, CaseResult, write_case

    case = Case("case-001", {"run": {"distance_m": 1.0}})
    digest = case_hash(case)
    write_case(tmp_path, case, CaseResult(case.id, digest, "ok", files={"summary.json": b"{}"}))
    done = complete(tmp_path / case.id, digest)
    assert done is not None and done.skipped and done.ok
    assert complete(tmp_path / case.id, "another-digest") is None
    write_case(tmp_path, case, CaseResult(case.id, digest, "failed", "vtim run exited 1: bad", 1,
                                          files={"summary.json": b"{}"}))
    assert complete(tmp_path / case.id, digest) is None
    write_case(tmp_path, case, CaseResult(case.id, digest, "ok", files={"summary.json": b"{}"}))
    (tmp_path / case.id / "summary.json").unlink()
    assert complete(tmp_path / case.id, digest) is None
    (tmp_path / case.id / CASE_RECORD).unlink()
    assert complete(tmp_path / case.id, digest) is None


BAD = [
    ("[study]\nnmae = 'x'\n", "unknown key study.nmae"),
    ("[sweep]\n'run.sped_kmh' = [300]\n", "unknown key run.sped_kmh"),
    ("[sweep]\ntrack.parameters.pad_stifness = [6e7]\n", "did you mean pad_stiffness"),
    ("[sweep]\n'run.speed_kmh' = []\n", "run.speed_kmh = [] is not allowed"),
    ("[sweep]\n'run.speed_kmh' = [300, 'fast']\n", "case case-002 (run.speed_kmh = 'fast'"),
    ("[sweep]\ntrack.parameters.continuous_slab = ['no']\n", "is a number or true/false"),
    ("[sweep]\nrun.dt_s = [1e-4, -1e-4]\n", "dt_s = -0.0001 is not allowed"),
    ("[ensemble]\nseeds = 0\n", "ensemble.seeds = 0 is not allowed"),
    ("[base]\nscenario = 'nope.toml'\n", "nope.toml cannot be read"),
    ("[study]\nmetrics = ['wheel_rail_force_max']\n", "'wheel_rail_force_max' is not a number summary.json has"),
    ("[sweep]\n'run.speed_kmh' = { start = 300, stop = 200, step = 50 }\n", "step = 50 is not allowed"),
]


def _bad(tmp_path, body):
    base = "[base]\nrun = { distance_m = 200 }\n" if "[base]" not in body else ""
    return study_file(tmp_path, base + body)


@pytest.mark.parametrize("body, message", BAD, ids=[m for _, m in BAD])
def test_bad_study_files_are_refused_naming_the_key(tmp_path, body, message):
    with pytest.raises(spec.StudyError) as info:
        spec.load(_bad(tmp_path, body))
    assert message in str(info.value) and "\n" not in str(info.value)


def test_bad_study_files_exit_2_with_one_line_and_write_nothing(tmp_path):
    for body, message in BAD[1::3]:     # a sweep key no scenario has, a wrong type, an invalid case
        proc = vtim("study", str(_bad(tmp_path, body)), "--out", str(tmp_path / "out"), cwd=tmp_path)
        lines = proc.stderr.strip().splitlines()
        assert proc.returncode == 2 and len(lines) == 1, proc.stderr
        assert message in lines[0] and lines[0].startswith("vtim: error:"), lines[0]
        assert not (tmp_path / "out").exists() and not (tmp_path / "studies").exists()


def test_an_unreachable_scheduler_exits_2_and_writes_nothing(tmp_path):
    path = study_file(tmp_path, "[base]\nrun = { distance_m = 200 }\n")
    env = {**os.environ, "DASK_DISTRIBUTED__COMM__TIMEOUTS__CONNECT": "2s"}
    proc = vtim("study", str(path), "--out", str(tmp_path / "out"), "--scheduler", "tcp://127.0.0.1:9",
                cwd=tmp_path, env=env)
    assert proc.returncode == 2 and "cannot connect" in proc.stderr.strip().splitlines()[-1], proc.stderr
    assert not (tmp_path / "out").exists()


# ---------------------------------------------------------------- ensemble statistics


def test_ensemble_band_is_numpys_linear_quantile():
    values = np.arange(1.0, 101.0)
    band = table.ensemble_band(list(values) + [None])            # a failed case counts as nothing
    assert band == {"n": 100, "mean": 50.5, "p05": 1 + 0.05 * 99, "p95": 1 + 0.95 * 99}


def test_exceedance_is_the_survival_function_within_the_dkw_bound():
    rng = np.random.default_rng(4)
    n = 4000
    x, p = table.exceedance(rng.exponential(1.0, n))
    assert np.all(np.diff(x) >= 0) and p[0] == (n - 1) / n and p[-1] == 0
    # Dvoretzky–Kiefer–Wolfowitz: sup |P_n − P| <= sqrt(ln(2/α)/(2n)) with probability 1 − α (α = 1e-3)
    assert np.max(np.abs(p - np.exp(-x))) < math.sqrt(math.log(2 / 1e-3) / (2 * n)) + 1 / n


# ---------------------------------------------------------------- the fork server of a worker


def test_the_fork_server_runs_vtim_run_and_a_dead_one_is_replaced(tmp_path):
    from orchestrator.study import forkserver

    good = study_file(tmp_path, "[run]\ndistance_m = 1\n[output]\nplots = false\nstatistics_from_m = 0\n", "good.toml")
    bad = study_file(tmp_path, "[run]\ndistance_m = -1\n", "bad.toml")
    try:
        with forkserver.server() as first:
            for name in ("good", "bad"):
                (tmp_path / name).mkdir()
                status, cpu = first.run(str(tmp_path / name), ["run", f"../{name}.toml", "--out", "run", "--no-progress"],
                                        str(tmp_path / name / "log.txt"))
                assert (status, name == "good") in ((0, True), (2, False)) and cpu > 0
        assert json.loads((tmp_path / "good" / "run" / "summary.json").read_text())["steps"] == 103  # 1 m at 350 km/h, 0.1 ms
        log = (tmp_path / "bad" / "log.txt").read_text().strip().splitlines()   # vtim run's own line
        assert log == ["vtim: error: run.distance_m = -1 is not allowed: must be a number > 0"], log
        assert not (tmp_path / "bad" / "run").exists()
        with forkserver.server() as again:                       # the same server, warm
            assert again is first
        os.kill(first._proc.pid, signal.SIGKILL)
        deadline = time.time() + 10
        while first.alive and time.time() < deadline:
            time.sleep(0.02)
        with forkserver.server() as second:                      # a dead server is replaced
            assert second is not first and second.alive
    finally:
        for server in forkserver._IDLE:
            server.close()


# ---------------------------------------------------------------- a local cluster


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The 2 × 2 grid with 2 seeds (8 cases of 50 m) on a local cluster of 2 workers."""
    folder = tmp_path_factory.mktemp("reference")
    path = study_file(folder, GRID)
    proc = vtim("study", str(path), "--out", str(folder / "out"), "--workers", "2", cwd=folder)
    return path, folder / "out", proc


def test_local_cluster_table_equals_each_case_run_alone(reference, tmp_path):
    path, out, proc = reference
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.count("dashboard") == 1
    rows = table.read_csv(out / "table.csv")
    summary = json.loads((out / "cases" / "case-001" / "summary.json").read_text())
    # the default metrics: every numeric field of summary.json but its own wall time (the table's is the whole case)
    metrics = [k for k, v in summary.items()
               if isinstance(v, (int, float)) and not isinstance(v, bool) and k != "wall_time_s"]
    assert set(table.SUMMARY_METRICS) <= set(metrics)         # what study.metrics may name is there
    assert list(rows[0]) == ["case", "run.speed_kmh", "track.parameters.pad_stiffness", "seed", "status", "error",
                             "wall_time_s", *metrics]
    assert [r["case"] for r in rows] == [f"case-{i:03d}" for i in range(1, 9)]
    assert {(r["run.speed_kmh"], r["track.parameters.pad_stiffness"], r["seed"]) for r in rows} == {
        (v, k, s) for v in ("300", "350") for k in ("40000000.0", "80000000.0") for s in ("1", "2")}
    # each case again, alone, with `vtim run` on the scenario the study recorded for it
    alone = []
    for row in rows:
        scenario = out / "cases" / row["case"] / "scenario.toml"
        alone.append(subprocess.Popen([sys.executable, "-m", "orchestrator.cli", "run", str(scenario), "--out",
                                       str(tmp_path / row["case"]), "--no-progress"], stdout=subprocess.DEVNULL))
        if len(alone) % 2 == 0:
            assert all(p.wait(timeout=300) == 0 for p in alone[-2:])
    for row in rows:
        assert row["status"] == "ok" and row["error"] == "" and float(row["wall_time_s"]) > 0
        summary = json.loads((tmp_path / row["case"] / "summary.json").read_text())
        for key in metrics:
            if key not in NOT_REPRODUCIBLE:
                assert float(row[key]) == summary[key], (row["case"], key)   # bit for bit
        assert from_toml(out / "cases" / row["case"] / "scenario.toml").irregularity["seed"] == int(row["seed"])
    record = json.loads((out / "study.json").read_text())
    assert len(record["ran"]) == 8 and record["skipped"] == [] and record["failed"] == []
    stats = record["statistics"]
    assert len(stats) == 4 and all(len(p["cases"]) == 2 for p in stats)
    forces = [float(r["wheel_rail_force_max_N"]) for r in rows[:2]]
    assert stats[0]["metrics"]["wheel_rail_force_max_N"]["mean"] == pytest.approx(np.mean(forces), rel=1e-15)
    for name in ("vs_run.speed_kmh.png", "vs_track.parameters.pad_stiffness.png", "exceedance.png"):
        assert (out / "plots" / name).read_bytes()[:4] == b"\x89PNG"


# ---------------------------------------------------------------- a cluster of separate processes


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    """``dask scheduler`` and two ``dask worker`` processes (each with a nanny, one thread, its
    own working folder and TMPDIR, and the case gate of ``tests/study_gate.py`` in the folder
    ``gate``); yields (address, worker folders)."""
    from distributed import Client

    root = tmp_path_factory.mktemp("cluster")
    dask = str(Path(sys.executable).with_name("dask"))
    info = root / "scheduler.json"
    (root / "gate").mkdir()
    procs = [subprocess.Popen([dask, "scheduler", "--port", "0", "--no-dashboard", "--scheduler-file", str(info)],
                              cwd=root, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    folders = []
    try:
        deadline = time.time() + 60
        while not info.exists() and time.time() < deadline:
            time.sleep(0.1)
        address = json.loads(info.read_text())["address"]
        for name in ("worker-a", "worker-b"):
            folder = root / name
            (folder / "tmp").mkdir(parents=True)
            folders.append(folder)
            procs.append(subprocess.Popen(
                [dask, "worker", address, "--nthreads", "1", "--no-dashboard", "--local-directory", str(folder),
                 "--preload", str(Path(__file__).with_name("study_gate.py"))],
                cwd=folder, env={**os.environ, "TMPDIR": str(folder / "tmp"), "VTIM_TEST_GATE": str(root / "gate")},
                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        with Client(address, timeout="30s") as client:
            client.wait_for_workers(2, timeout=60)
        yield address, folders, root / "gate"
    finally:
        for p in procs[::-1]:
            p.terminate()
        for p in procs[::-1]:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()


def case_leftovers(folders):
    return [p for f in folders for p in (f / "tmp").glob("vtim-*")]


def test_a_scheduler_and_two_worker_processes_send_the_files_back_and_a_failing_case_is_isolated(cluster, tmp_path):
    address, folders, _ = cluster
    path = study_file(tmp_path, """
[base]
run = { distance_m = 30, coupling = "feedthrough" }
output = { statistics_from_m = 5 }

[sweep]
vehicle.parameters.M_c = [31994.0, -1.0, 36000.0]
""")
    out = tmp_path / "out"
    proc = vtim("study", str(path), "--out", str(out), "--scheduler", address, cwd=tmp_path)
    assert proc.returncode == 1, proc.stderr                     # some failed
    rows = table.read_csv(out / "table.csv")
    assert [r["status"] for r in rows] == ["ok", "failed", "ok"]
    # the reason is what `vtim run` says: the car FMU refused to leave initialisation with M_c < 0
    assert "vehicle (car.fmu): exitInitializationMode failed" in rows[1]["error"], rows[1]["error"]
    assert rows[1]["wheel_rail_force_max_N"] == ""
    assert "case-002 failed" in proc.stdout
    for row in (rows[0], rows[2]):
        folder = out / "cases" / row["case"]
        assert json.loads((folder / "summary.json").read_text())["coupling"] == "feedthrough"
        assert (folder / "results.h5").stat().st_size > 0 and list(folder.glob("*.png"))
    # the cases ran on both workers, in their own temporary folders, and left nothing there
    workers = {json.loads((out / "cases" / r["case"] / "case.json").read_text())["worker"] for r in rows}
    assert len(workers) == 2 and all(w.startswith("tcp://") for w in workers)
    assert case_leftovers(folders) == []
    record = json.loads((out / "study.json").read_text())
    assert record["failed"] == ["case-002"] and record["engine"] == address


def test_a_worker_killed_mid_case_costs_only_that_attempt(cluster, tmp_path):
    from distributed import Client

    address, folders, _ = cluster
    path = study_file(tmp_path, """
[base]
run = { distance_m = 50, coupling = "monolithic" }
output = { statistics_from_m = 10, plots = false }
[sweep]
"run.speed_kmh" = [300, 320, 340, 360]
""")
    out = tmp_path / "out"
    study = subprocess.Popen([sys.executable, "-m", "orchestrator.cli", "study", str(path), "--out", str(out),
                              "--scheduler", address, "--no-progress"], cwd=tmp_path, stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True)
    with Client(address, timeout="30s") as client:
        deadline = time.time() + 120
        victim = None
        while victim is None and time.time() < deadline:
            for worker, keys in client.processing().items():
                if any(str(k).startswith("vtim-case-00") for k in keys):
                    victim = worker
                    break
            time.sleep(0.05)
        assert victim is not None, "no case started"
        pid = client.run(os.getpid, workers=[victim])[victim]
        # the cases the scheduler had given that worker: the one it runs, and any queued behind it
        lost = {"-".join(str(k).split("-")[1:3]) for k in client.processing()[victim]}
        os.kill(pid, signal.SIGKILL)
    stdout, stderr = study.communicate(timeout=300)
    assert study.returncode == 0, stderr
    rows = table.read_csv(out / "table.csv")
    assert [r["case"] for r in rows] == ["case-001", "case-002", "case-003", "case-004"]   # each once
    assert all(r["status"] == "ok" for r in rows)
    for case in lost:                                             # they completed on other workers
        assert json.loads((out / "cases" / case / "case.json").read_text())["worker"] != victim
    # the killed attempt's `vtim run` died with its worker (no orphan still running in its folder);
    # at most its temporary folder is left, since a SIGKILLed worker cannot clean up
    left = case_leftovers(folders)
    assert len(left) <= 1 and {"-".join(p.name.split("-")[1:3]) for p in left} <= lost
    for folder in left:
        assert not [pid for pid in os.listdir("/proc") if pid.isdigit() and _cwd(pid).startswith(str(folder))]
        shutil.rmtree(folder)


def _cwd(pid: str) -> str:
    try:
        return os.readlink(f"/proc/{pid}/cwd")
    except OSError:
        return ""


def test_interrupted_study_resumes_with_only_the_missing_cases(cluster, reference, tmp_path):
    """SIGINT at a known state: case-001 is written and the other seven are held by the
    workers' gate (tests/study_gate.py), so the study cannot have finished when the signal comes."""
    address, folders, gate = cluster
    path, reference_out, reference_proc = reference
    assert reference_proc.returncode == 0, reference_proc.stderr
    out = tmp_path / "out"
    (gate / "hold").write_text("case-001\n")
    try:
        # SIGINT as at a terminal: a process started in the background of a non-interactive shell (as
        # this test may be) inherits SIGINT ignored, and the study would never see the signal
        study = subprocess.Popen([sys.executable, "-m", "orchestrator.cli", "study", str(path), "--out", str(out),
                                  "--scheduler", address, "--no-progress"], cwd=tmp_path, stdout=subprocess.PIPE,
                                 stderr=subprocess.PIPE, text=True,
                                 preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
        first = out / "cases" / "case-001" / "case.json"
        deadline = time.monotonic() + 240
        while not first.exists() and study.poll() is None and time.monotonic() < deadline:
            time.sleep(0.02)
        assert first.exists(), f"case-001 was not written (study exit {study.poll()})"
        study.send_signal(signal.SIGINT)
        _, stderr = study.communicate(timeout=120)
    finally:
        (gate / "drop").write_text("")    # the held cases of the interrupted study return without running
        (gate / "hold").unlink()
    assert study.returncode == 130 and "--resume" in stderr, stderr
    done = [p.parent.name for p in (out / "cases").glob("case-*/case.json")]
    assert done == ["case-001"] and not (out / "table.csv").exists()

    proc = vtim("study", str(path), "--out", str(out), "--scheduler", address, "--resume", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    record = json.loads((out / "study.json").read_text())
    assert sorted(record["skipped"]) == done
    assert len(record["ran"]) == 7 and not set(record["ran"]) & set(done)
    assert "1 of 8 cases were complete already" in proc.stdout
    # the resumed study on the external cluster has the uninterrupted local study's table
    assert reproducible(table.read_csv(out / "table.csv")) == reproducible(table.read_csv(reference_out / "table.csv"))
    assert case_leftovers(folders) == []
