"""Case processes forked from a warm server, so that a case does not import vtim again.

A fresh ``vtim run`` process spends about a second importing numpy, scipy, fmpy, h5py,
matplotlib and vtim before its first step (a tenth of a 200 m case). A worker therefore keeps a
*fork server* for each of its task threads: a single-threaded Python process that has imported
:data:`PRELOAD` once and never loads an FMU. For each case it forks a child, which goes to the
case folder, sends stdout to /dev/null and stderr to the case's log, runs ``vtim run`` through
the command line's own ``main`` (the code and arguments of a fresh ``vtim run``, so the same
numbers bit for bit) and leaves with ``os._exit``; the server waits for it and answers with its
exit status and CPU time. One JSON line each way over the server's stdin and stdout.

Lifetimes: the server dies with its worker (``PR_SET_PDEATHSIG``, relative to a keeper thread
that lives as long as the server: the signal follows the thread that started the process) and
a case process with its server, so a killed worker leaves no case running. A server that has
died is replaced at the next case. Being warm, a server keeps the vtim it imported: restart the
workers after changing vtim (they keep the study engine they imported anyway).
"""
from __future__ import annotations

import contextlib
import importlib
import json
import os
import subprocess
import sys
import threading

# What a ``vtim run`` imports before its first step, and later for its plots and statistics
# (never pythonfmu: a pythonfmu FMU brings its own copy, which must be the one it runs with)
PROGRAM = "orchestrator.cli"  # the ``vtim`` command, which a case process runs as a program (as a
# fresh ``vtim run`` would), not a module the study imports: the layers contract (pyproject.toml)
# keeps the study below the command line
PRELOAD = (PROGRAM, "orchestrator.run", "orchestrator.results.statistics", "fmu_track.model",
           "fmu_vehicle.model", "matplotlib.figure", "matplotlib.ticker")
_SERVE = "from orchestrator.study.forkserver import serve; serve()"


class CaseServerError(RuntimeError):
    """The fork server died before it answered (e.g. killed); the case did not complete."""


def die_with_parent(parent: int) -> None:
    """Get SIGKILL when the parent (the thread that started this process) dies (Linux); exit at
    once if it is gone already. Elsewhere nothing happens."""
    if sys.platform.startswith("linux"):
        import ctypes
        import signal

        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
        if os.getppid() != parent:
            os._exit(137)


# --------------------------------------------------------------------------- the server process


def serve() -> None:
    """The server's main: preload, then fork one case per request line until stdin closes."""
    die_with_parent(int(os.environ["VTIM_FORKSERVER_PARENT"]))
    for name in PRELOAD:
        importlib.import_module(name)
    for line in sys.stdin:
        request = json.loads(line)
        server = os.getpid()
        pid = os.fork()
        if pid == 0:
            _case(request, server)
        _, status, usage = os.wait4(pid, 0)
        print(json.dumps({"returncode": os.waitstatus_to_exitcode(status),
                          "cpu_s": usage.ru_utime + usage.ru_stime}), flush=True)


def _case(request: dict, server: int) -> None:
    """In the forked child: ``vtim run`` with the request's arguments in its folder; never returns."""
    try:
        die_with_parent(server)
        os.chdir(request["cwd"])
        null = os.open(os.devnull, os.O_RDWR)
        log = os.open(request["log"], os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        for fd, target in ((0, null), (1, null), (2, log)):
            os.dup2(target, fd)
        importlib.import_module(PROGRAM).main(request["argv"])  # leaves with os._exit
    finally:
        os._exit(70)


# --------------------------------------------------------------------------- in the worker


class ForkServer:
    """A server process of this worker (started by :meth:`start`, preloading in the background)."""

    def __init__(self):
        self._proc = None
        self._keeper = None

    def start(self) -> ForkServer:
        started = threading.Event()
        self._keeper = threading.Thread(target=self._keep, args=(started,), daemon=True, name="vtim-forkserver")
        self._keeper.start()
        started.wait()
        if self._proc is None:
            raise CaseServerError("the case server could not be started")
        return self

    def _keep(self, started: threading.Event) -> None:
        try:
            self._proc = subprocess.Popen([sys.executable, "-c", _SERVE], stdin=subprocess.PIPE,
                                          stdout=subprocess.PIPE, text=True,
                                          env={**os.environ, "VTIM_FORKSERVER_PARENT": str(os.getpid())})
        finally:
            started.set()
        self._proc.wait()

    @property
    def alive(self) -> bool:
        return self._keeper is not None and self._keeper.is_alive()

    def run(self, folder: str, argv: list[str], log: str) -> tuple[int, float]:
        """Run ``vtim <argv>`` in ``folder`` with stderr to ``log``; (exit status, CPU seconds)."""
        try:
            self._proc.stdin.write(json.dumps({"cwd": folder, "argv": argv, "log": log}) + "\n")
            self._proc.stdin.flush()
            reply = self._proc.stdout.readline()
        except OSError:
            reply = ""
        if not reply:
            raise CaseServerError(f"the case server (pid {self._proc.pid}) died before the case ended")
        answer = json.loads(reply)
        return answer["returncode"], answer["cpu_s"]

    def close(self) -> None:
        with contextlib.suppress(OSError):
            self._proc.stdin.close()  # the server's loop ends
        with contextlib.suppress(OSError):
            self._proc.kill()


_IDLE: list[ForkServer] = []
_LOCK = threading.Lock()


@contextlib.contextmanager
def server():
    """An idle server of this worker (or a new one) for the block, then back to the idle ones."""
    with _LOCK:
        while _IDLE and not _IDLE[-1].alive:
            _IDLE.pop()
        taken = _IDLE.pop() if _IDLE else None
    taken = taken or ForkServer().start()
    try:
        yield taken
    except BaseException:
        taken.close()
        raise
    if taken.alive:
        with _LOCK:
            _IDLE.append(taken)


def warm_up() -> int:
    """Start servers until this worker has one idle server per task thread (run on every worker
    when the client connects, so that they import while the study is being checked); returns
    how many it started."""
    try:
        from distributed import get_worker

        count = get_worker().state.nthreads
    except (ImportError, ValueError, AttributeError):
        count = 1
    with _LOCK:
        missing = max(0, count - sum(s.alive for s in _IDLE))
        _IDLE.extend(ForkServer().start() for _ in range(missing))
    return missing
