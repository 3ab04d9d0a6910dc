"""``vtim study STUDY.toml [--out DIR] [--workers N] [--scheduler ADDRESS] [--resume]``.

Exit status: 0 when every case passed, 1 when some failed (table.csv says which), 2 on bad
input (one line; nothing written), 130 / 143 on SIGINT / SIGTERM (finished cases are kept: --resume).
"""
from __future__ import annotations

import os
import signal
import sys
import time
from pathlib import Path


def register(subparsers):
    p = subparsers.add_parser(
        "study", help="run a scenario sweep / ensemble on Dask (a local cluster or --scheduler)",
        description="Expand STUDY.toml (a base scenario, [sweep], [ensemble]) into cases, check them all, "
                    "run each as a `vtim run` on a Dask cluster and write DIR/table.csv, DIR/study.json, "
                    "DIR/cases/<case>/ and DIR/plots/. See README, 'Studies'.")
    p.add_argument("study", help="study TOML file")
    p.add_argument("--out", help="study folder (default: studies/<name>); an existing one is resumed")
    p.add_argument("--workers", type=int, help="local cluster: worker processes (default: the machine's cores)")
    p.add_argument("--scheduler", help="address of an existing Dask scheduler, e.g. tcp://host:8786")
    p.add_argument("--resume", action="store_true",
                   help="continue the study in --out: skip every case that is complete with the same content hash")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--max-cases", type=int, metavar="N", help="allow a study of up to N cases (default 10,000)")
    p.set_defaults(handler=main)
    return p


def main(args) -> int:
    from ..interrupts import Interrupted
    from .engine import open_client
    from .runner import check_out, claim_out, run_study
    from .spec import MAX_CASES, StudyError, check, load

    _honour_signals()
    if args.workers is not None and args.scheduler:
        raise StudyError("--workers and --scheduler exclude each other: the cluster at --scheduler has its own workers")
    cpus = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
    if args.workers is not None and not 1 <= args.workers <= cpus:
        raise StudyError(f"--workers = {args.workers} is not allowed: must be a whole number from 1 to {cpus} "
                         "(the CPUs this machine gives the process); for more, use a cluster with --scheduler")
    if args.max_cases is not None and args.max_cases < 1:
        raise StudyError(f"--max-cases = {args.max_cases} is not allowed: must be a whole number >= 1")
    timing = {}
    began = time.perf_counter()
    study = load(args.study, check_cases=False, max_cases=args.max_cases or MAX_CASES)
    out = Path(args.out) if args.out else Path("studies") / study.name
    check_out(out, args.resume)
    check(study)  # every case, before the cluster starts: a bad one stops here, and nothing is written
    timing["start_s"] = _since_process_start()  # interpreter, imports, arguments, reading and checking the study
    timing["check_s"] = time.perf_counter() - began
    began = time.perf_counter()
    try:
        with open_client(args.workers, args.scheduler, say=lambda m: print(m, flush=True)) as client:
            timing["cluster_start_s"] = time.perf_counter() - began
            claim_out(out, study)  # once the cluster is up: one study per folder, not a folder of another study
            print(f"study {study.name}: {len(study.cases)} cases ({len(study.keys)} swept keys, "
                  f"{len(study.seeds) if study.seeds else 1} seeds each) into {out}/", flush=True)
            record = run_study(study, out, client, progress=not args.no_progress, timing=timing)
    except (KeyboardInterrupt, Interrupted) as exc:
        signum = getattr(exc, "signum", signal.SIGINT)
        print(f"vtim: interrupted ({signal.Signals(signum).name}); finished cases are in {out}/cases; "
              "continue with --resume", file=sys.stderr)
        return 128 + signum
    failed = record["failed"]
    print(f"study {study.name}: {len(study.cases) - len(failed)} of {len(study.cases)} cases ok "
          f"({len(record['ran'])} run, {len(record['skipped'])} skipped); table {out / 'table.csv'}")
    for case in record["cases"]:
        if case["status"] != "ok":
            print(f"  {case['case']} failed: {case['error']}")
    return 1 if failed else 0


def _honour_signals() -> None:
    """SIGINT and SIGTERM stop the study (finished cases kept), however it was started: a shell
    starts a background job with SIGINT ignored, so the handler is installed explicitly."""
    from ..interrupts import Interrupted

    def stop(signum, frame):
        raise Interrupted(signum, f"interrupted ({signal.Signals(signum).name})")

    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, stop)


def _since_process_start() -> float | None:
    """Seconds since this process started (interpreter start-up, imports, arguments): its start
    time in /proc/self/stat against the boot clock (Linux; elsewhere None)."""
    try:
        ticks = int(Path("/proc/self/stat").read_text().rsplit(")", 1)[1].split()[19])  # field 22, starttime
        return time.clock_gettime(time.CLOCK_BOOTTIME) - ticks / os.sysconf("SC_CLK_TCK")
    except (OSError, IndexError, ValueError, AttributeError):
        return None
