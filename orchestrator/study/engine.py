"""The study engine: cases run as ``vtim run`` processes inside Dask tasks (README "Studies").

One code path for a laptop and a cluster: :func:`open_client` gives a ``dask.distributed``
client, either on a :class:`~distributed.LocalCluster` of worker processes it starts and stops,
or on an existing scheduler (``tcp://host:8786``); :func:`run_cases` submits one task per case
and collects the results as they complete.

* **Isolation.** A task (:func:`run_case`) runs its case in a ``vtim run`` process of its own,
  because a process that ran pythonfmu FMUs can abort at exit and a failed case must not take
  the worker with it. The process is forked from the worker's warm server (:mod:`.forkserver`:
  vtim imported once per worker thread, never an FMU) and dies with it, and the server with its
  worker (Linux ``PR_SET_PDEATHSIG``), so a killed worker leaves no orphan run behind.
* **No shared file system.** The task carries its scenario as TOML text and the content of every
  file the scenario names (an irregularity record, an FMU given by path); it runs in a temporary
  folder on the worker and returns the case folder's files as bytes in its result. The client
  writes them under ``DIR/cases/<case>/`` on the machine that runs ``vtim study``. Nothing is
  read from or left on the workers' disks (built-in FMUs are built into each worker's own cache;
  a worker killed mid-case leaves its temporary folder behind).
* **Failures.** A case that fails (``vtim run`` exits non-zero) is a result with ``status =
  "failed"`` and the last line ``vtim run`` wrote to stderr; the task itself does not raise, so
  Dask never retries a deterministic failure. A worker that dies mid-case (killed, out of memory)
  is Dask's business: the scheduler reruns the task on another worker (up to its
  ``distributed.scheduler.allowed-failures``), and since the client only writes what a completed
  future returns, every case appears once.
* **Resume.** A case folder is complete when its ``case.json`` says ``ok`` and carries the case's
  content hash (:func:`case_hash`: the scenario and the content of the files it names); such
  cases are skipped, everything else runs again.
"""
from __future__ import annotations

import contextlib
import copy
import hashlib
import json
import os
import shutil
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterator, Sequence

from . import forkserver


class EngineError(ValueError):
    """The engine cannot start (e.g. the scheduler is unreachable); the message says why."""


@dataclass(frozen=True)
class Case:
    """One run of a study: ``scenario`` holds scenario sections as a TOML-ready dict (the form
    ``orchestrator.scenario.from_dict`` reads); ``values`` the swept keys (dotted names) and
    their values; ``seed`` the irregularity seed, if the irregularity is a seeded PSD sample."""

    id: str
    scenario: dict
    values: dict = field(default_factory=dict)
    seed: int | None = None


@dataclass(frozen=True)
class CaseTask:
    """What a worker receives: everything a case needs, without any path of the client's."""

    id: str
    digest: str
    scenario_toml: str
    inputs: dict  # file name (under the task folder's inputs/) -> bytes


@dataclass
class CaseResult:
    """What came back for a case; ``files`` (relative path -> bytes) only until written."""

    id: str
    digest: str
    status: str  # "ok" | "failed"
    error: str = ""
    returncode: int | None = None
    wall_time_s: float | None = None  # the case's vtim run process, start to exit
    cpu_s: float | None = None
    worker: str = ""
    skipped: bool = False
    files: dict = field(default_factory=dict, repr=False)

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    def record(self) -> dict:
        return {k: getattr(self, k) for k in ("id", "digest", "status", "error", "returncode", "wall_time_s",
                                              "cpu_s", "worker")}


# --------------------------------------------------------------------------- what a case needs

CASE_RECORD = "case.json"   # written last: a folder without it is incomplete
CASE_SCENARIO = "scenario.toml"
CASE_LOG = "log.txt"


def _builtin(name: str) -> bool:
    from ..fmus.build import SHIPPED

    return name in SHIPPED


def named_files(scenario: dict) -> dict[tuple[str, str], Path]:
    """The files a scenario dict names, by (section, key): an irregularity record
    (``type = "file"``) and FMUs given by path instead of a built-in name."""
    files = {}
    if (scenario.get("irregularity") or {}).get("type") == "file" and "path" in scenario["irregularity"]:
        files[("irregularity", "path")] = Path(scenario["irregularity"]["path"])
    for section, key in (("vehicle", "model"), ("track", "fmu")):
        name = (scenario.get(section) or {}).get(key)
        if isinstance(name, str) and not _builtin(name):
            files[(section, key)] = Path(name)
    return files


def case_hash(case: Case) -> str:
    """Content hash of a case: its scenario with every named file replaced by its content's hash."""
    scenario = copy.deepcopy(case.scenario)
    for (section, key), path in named_files(case.scenario).items():
        scenario[section][key] = "sha256:" + hashlib.sha256(path.read_bytes()).hexdigest()
    text = json.dumps(scenario, sort_keys=True, default=repr)
    return hashlib.sha256(text.encode()).hexdigest()[:20]


def make_task(case: Case, digest: str) -> CaseTask:
    """The self-contained task of a case: scenario TOML with named files moved to inputs/."""
    import tomli_w

    scenario = copy.deepcopy(case.scenario)
    inputs = {}
    for (section, key), path in named_files(case.scenario).items():
        name = f"{section}-{key}-{path.name}"
        inputs[name] = path.read_bytes()
        scenario[section][key] = f"inputs/{name}"
    return CaseTask(case.id, digest, tomli_w.dumps(scenario), inputs)


# --------------------------------------------------------------------------- on the worker

_RUN = ["run", CASE_SCENARIO, "--out", "run", "--no-progress"]


def _worker_name() -> str:
    try:
        from distributed import get_worker

        return get_worker().address
    except (ImportError, ValueError):
        return f"local:{os.getpid()}"


def run_case(task: CaseTask) -> CaseResult:
    """Run one case in a ``vtim run`` process (forked from the worker's warm server,
    :mod:`.forkserver`) in a temporary folder; return its files as bytes.

    The folder is the worker's, and is removed before returning. A failed run is a result
    (``status = "failed"``, ``error`` = the last stderr line), not an exception."""
    with tempfile.TemporaryDirectory(prefix=f"vtim-{task.id}-") as tmp:
        folder = Path(tmp)
        (folder / CASE_SCENARIO).write_text(task.scenario_toml)
        if task.inputs:
            (folder / "inputs").mkdir()
            for name, data in task.inputs.items():
                (folder / "inputs" / name).write_bytes(data)
        started = time.perf_counter()
        with forkserver.server() as server:
            returncode, cpu_s = server.run(str(folder), _RUN, str(folder / CASE_LOG))
        wall = time.perf_counter() - started
        log_text = (folder / CASE_LOG).read_text(errors="replace")
        files = {CASE_LOG: log_text.encode()}
        run = folder / "run"
        if run.is_dir():
            files.update({p.relative_to(run).as_posix(): p.read_bytes() for p in sorted(run.rglob("*"))
                          if p.is_file()})
        ok = returncode == 0 and (run / "summary.json").is_file()
        error = "" if ok else _error_line(log_text, returncode)
        return CaseResult(task.id, task.digest, "ok" if ok else "failed", error, returncode, wall, cpu_s,
                          _worker_name(), files=files)


def _error_line(log: str, returncode: int) -> str:
    lines = [line.strip() for line in log.splitlines() if line.strip()]
    last = lines[-1] if lines else "no message"
    return f"vtim run exited {returncode}: {last}"


# --------------------------------------------------------------------------- on the client


@contextlib.contextmanager
def open_client(workers: int | None = None, scheduler: str | None = None,
                say: Callable[[str], None] = print) -> Iterator:
    """A ``distributed.Client``: on ``scheduler`` (an address such as ``tcp://host:8786``) or on a
    LocalCluster of ``workers`` processes (default: the machine's cores), one case at a time
    each. Prints the dashboard address once. The local cluster stops when the block ends. The
    workers start their case servers (:func:`forkserver.warm_up`) as the cluster comes up."""
    import logging
    import warnings

    from distributed import Client, LocalCluster

    n = workers or os.cpu_count() or 1
    if not scheduler and (isinstance(n, bool) or not isinstance(n, int) or n < 1):
        raise EngineError(f"--workers = {workers!r} is not allowed: must be a whole number >= 1")
    client = cluster = None
    try:
        if scheduler:
            try:
                client = Client(scheduler)  # waits distributed.comm.timeouts.connect (default 30 s)
            except (OSError, TimeoutError) as exc:
                raise EngineError(f"--scheduler {scheduler}: cannot connect to a Dask scheduler there ({exc})") from None
        else:
            with _sigint_ignored(), warnings.catch_warnings():  # Ctrl-C reaches only this process
                warnings.filterwarnings("ignore", message="Port .* is already in use")  # the address is printed
                cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                       silence_logs=logging.ERROR, dashboard_address=":8787")
            client = Client(cluster)
        client.run(forkserver.warm_up, on_error="ignore")  # starts them: a few ms; a worker without one starts it later
        say(f"dask: {'scheduler ' + scheduler if scheduler else f'local cluster of {len(cluster.workers)} workers'}; "
            f"dashboard {client.dashboard_link}")
        yield client
    finally:
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()


@contextlib.contextmanager
def _sigint_ignored():
    """Ignore SIGINT while the local cluster's processes start: an ignored signal stays ignored
    across exec, so a Ctrl-C in the terminal interrupts ``vtim study`` (which then stops the
    cluster; the case processes die with their workers) instead of every worker at once."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def complete(folder: Path, digest: str) -> CaseResult | None:
    """The recorded result of a case folder that is complete for this content hash, else None."""
    try:
        record = json.loads((folder / CASE_RECORD).read_text())
        summary = json.loads((folder / "summary.json").read_text())
    except (OSError, ValueError):  # missing or corrupt: the case runs again
        return None
    if (not isinstance(record, dict) or not isinstance(summary, dict) or record.get("digest") != digest
            or record.get("status") != "ok" or record.get("id") != folder.name):
        return None
    return CaseResult(**{k: record.get(k) for k in ("id", "digest", "status", "error", "returncode",
                                                    "wall_time_s", "cpu_s", "worker")}, skipped=True)


def write_case(dest: Path, case: Case, result: CaseResult) -> None:
    """Write a returned case folder: files, the case's scenario, and case.json last; the folder
    replaces any older one in one rename, so a folder is never half old, half new."""
    import tomli_w

    staging = dest / f".{case.id}.partial"
    shutil.rmtree(staging, ignore_errors=True)
    staging.mkdir(parents=True)
    for name, data in result.files.items():
        path = staging / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(data)
    (staging / CASE_SCENARIO).write_text(tomli_w.dumps(case.scenario))
    (staging / CASE_RECORD).write_text(json.dumps({**result.record(), "values": case.values, "seed": case.seed},
                                                  indent=2, default=repr))
    target = dest / case.id
    if target.exists():
        shutil.rmtree(target)
    os.replace(staging, target)
    result.files = {}


def run_cases(cases: Sequence[Case], dest: Path, client, *, progress: bool = True,
              on_done: Callable[[CaseResult], None] | None = None) -> list[CaseResult]:
    """Run every case not already complete in ``dest`` (resume by content hash) on ``client``;
    write each into ``dest/<case.id>/`` as it completes; return the results in case order.

    ``progress``: one tqdm bar over the cases run (done, running, failed, elapsed, estimate);
    ``on_done(result)`` is called for each case run. A KeyboardInterrupt cancels what is left
    (finished cases stay written) and propagates."""
    from distributed import as_completed
    from tqdm import tqdm

    dest = Path(dest)
    dest.mkdir(parents=True, exist_ok=True)
    results: dict[str, CaseResult] = {}
    todo = []
    digests = {case.id: case_hash(case) for case in cases}  # (each reads the files the case names)
    for case in cases:
        done = complete(dest / case.id, digests[case.id])
        if done is not None:
            results[case.id] = done
        else:
            todo.append(case)
    by_key, futures = {}, []
    for case in todo:
        future = client.submit(run_case, make_task(case, digests[case.id]), key=f"vtim-{case.id}-{os.urandom(4).hex()}", pure=False)
        by_key[future.key] = case
        futures.append(future)
    bar = tqdm(total=len(todo), disable=not progress or not todo, unit="case", desc="study", mininterval=0.2,
               bar_format="{desc}: {n_fmt}/{total_fmt} cases |{bar}| [{elapsed}<{remaining}{postfix}]")
    failed = 0
    try:
        for future in as_completed(futures):
            case = by_key[future.key]
            try:
                result = future.result()
            except Exception as exc:  # the task could not run: e.g. KilledWorker after repeated worker loss
                result = CaseResult(case.id, digests[case.id], "failed", f"{type(exc).__name__}: {exc}")
            future.release()
            write_case(dest, case, result)
            results[case.id] = result
            failed += not result.ok
            if on_done is not None:
                on_done(result)
            left = len(todo) - bar.n - 1
            threads = sum(client.nthreads().values())
            bar.set_postfix_str(f"running {min(left, threads)}, failed {failed}", refresh=False)
            bar.update(1)
    except BaseException:
        client.cancel(futures)
        raise
    finally:
        bar.close()
    return [results[case.id] for case in cases]
