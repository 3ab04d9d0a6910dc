"""Study engine: 8 cases on a local Dask cluster against the same cases one after another.

    python -m benchmarks.study [--distance 200] [--workers 2] [--out DIR] [--baseline SRC]   (from the repository root)

The study is a 2 × 2 grid (speed 300, 350 km/h × pad stiffness 40, 80 MN/m) with 2 seeds: 8
cases of the default scenario (car, feedthrough co-simulation, plots on) over ``--distance`` m.
First each case runs alone with ``vtim run`` in its own process, one after another; then the
same cases run as ``vtim study --workers N``. Printed:

* speed-up = sequential wall time / study wall time (the whole ``vtim study`` command: reading
  and checking the study, starting and stopping the cluster, the runs, table and plots);
* engine overhead per case = (N × study wall time − Σ case process times on the workers) / 8:
  what a worker slot spends per case outside the case's ``vtim run`` process (cluster start-up,
  scheduling, sending files back, writing them, idle slots at the end, table and plots),
  shared out over the cases;
* where the command's fixed cost goes (study.json ``timing``: start-up, checking the cases and
  starting the cluster at the same time, table and plots, cluster stop and exit);
* the start-up of ``vtim run`` (a 1 m run without plots), and how much slower a case ran in the
  study than alone (two runs sharing two cores and memory bandwidth);
* that the study's metrics equal the sequential runs' bit for bit.

``--baseline SRC``: a source tree of an older vtim (e.g. ``git worktree add /tmp/old <commit>``,
with its compiled kernels copied in); its ``vtim study`` and ``vtim run`` start-up run in the
same session beside the current ones, so the two are compared under the same load.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

STUDY = """
[study]
name = "bench"

[base]
run = {{ distance_m = {distance} }}

[sweep]
"run.speed_kmh" = [300, 350]
track.parameters.pad_stiffness = [4e7, 8e7]

[ensemble]
seeds = 2
"""
TINY = {"run": {"distance_m": 1.0}, "output": {"plots": False}}


def vtim(args, code: Path | None = None) -> tuple[float, float]:
    """Wall and CPU time of ``vtim ARGS`` in a child process (``code``: that source tree's vtim)."""
    env = {**os.environ, "PYTHONPATH": str(code)} if code else None
    started = time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-m", "orchestrator.cli", *args], stdout=subprocess.DEVNULL, env=env)
    _, status, usage = os.wait4(proc.pid, 0)
    if os.waitstatus_to_exitcode(status) != 0:
        raise RuntimeError(f"vtim {' '.join(args)} exited {os.waitstatus_to_exitcode(status)}")
    return time.perf_counter() - started, usage.ru_utime + usage.ru_stime


def start_up(work: Path, code: Path | None, name: str, repeat: int = 3) -> tuple[float, float]:
    """The shortest wall and CPU times of ``repeat`` runs of ``vtim run`` over 1 m without plots:
    its start-up (imports, FMUs loaded, the first steps, summary and results written)."""
    import tomli_w

    scenario = work / "tiny.toml"
    scenario.write_text(tomli_w.dumps(TINY))
    times = [vtim(["run", str(scenario), "--out", str(work / f"tiny-{name}-{i}"), "--no-progress"], code)
             for i in range(repeat)]
    return min(w for w, _ in times), min(c for _, c in times)


def study(work: Path, path: Path, workers: int, name: str, code: Path | None = None) -> tuple[float, list, dict]:
    """Wall time, table rows and study.json of ``vtim study`` into ``work/name``."""
    from orchestrator.study.table import read_csv

    elapsed, _ = vtim(["study", str(path), "--out", str(work / name), "--workers", str(workers), "--no-progress"], code)
    return elapsed, read_csv(work / name / "table.csv"), json.loads((work / name / "study.json").read_text())


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--distance", type=float, default=200.0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path)
    ap.add_argument("--baseline", type=Path, help="source tree of an older vtim to compare with")
    args = ap.parse_args(argv)
    import tomli_w

    from orchestrator.study import spec

    work = args.out or Path(tempfile.mkdtemp(prefix="vtim-bench-study-"))
    work.mkdir(parents=True, exist_ok=True)
    study_path = work / "bench.toml"
    study_path.write_text(STUDY.format(distance=args.distance))
    cases = spec.load(study_path).cases  # also builds the FMUs, so neither side pays for that
    print(f"{len(cases)} cases x {args.distance:g} m (feedthrough), {args.workers} workers; folder {work}")

    alone, alone_cpu, sequential = {}, {}, time.perf_counter()
    for case in cases:
        scenario = work / "alone" / f"{case.id}.toml"
        scenario.parent.mkdir(exist_ok=True)
        scenario.write_text(tomli_w.dumps(case.scenario))
        alone[case.id], alone_cpu[case.id] = vtim(["run", str(scenario), "--out", str(work / "alone" / case.id),
                                                   "--no-progress"])
    sequential = time.perf_counter() - sequential
    print(f"one after another: {sequential:.1f} s ({sequential / len(alone):.2f} s per case)")

    elapsed, rows, record = study(work, study_path, args.workers, "study")
    in_worker = {r["case"]: float(r["wall_time_s"]) for r in rows}
    overhead = (args.workers * elapsed - sum(in_worker.values())) / len(rows)
    slowdown = sum(in_worker.values()) / sum(alone.values())
    same = True
    for row in rows:
        summary = json.loads((work / "alone" / row["case"] / "summary.json").read_text())
        same &= all(float(row[k]) == summary[k] for k in row
                    if k in summary and k not in ("wall_time_s", "peak_rss_mb", "coupling", "vehicle"))

    print(f"vtim study --workers {args.workers}: {elapsed:.1f} s")
    print(f"speed-up: {sequential / elapsed:.2f} (goal >= 1.7 on 2 cores)")
    print(f"engine overhead per case: {overhead:.2f} s (goal <= 2 s)")
    t = record["timing"]
    start = t["start_s"] or 0.0
    rest = elapsed - start - t["cluster_start_s"] - t["cases_s"] - t["results_s"]
    print(f"fixed cost of vtim study: {elapsed - t['cases_s']:.1f} s = start-up (interpreter, imports, reading "
          f"and checking the study: the {len(rows)} cases took {t['check_s']:.2f} s, before the cluster starts) "
          f"{start:.2f} + cluster start {t['cluster_start_s']:.2f} + table and plots {t['results_s']:.2f} "
          f"+ cluster stop and exit {rest:.2f}; the cases {t['cases_s']:.1f} s")
    cpu = {r["case"]: json.loads((work / "study" / "cases" / r["case"] / "case.json").read_text())["cpu_s"]
           for r in rows}
    print(f"a case's vtim run process in the study took {slowdown:.2f} x its time alone "
          f"({sum(in_worker.values()) / len(rows):.2f} s against {sum(alone.values()) / len(alone):.2f} s), "
          f"CPU {sum(cpu.values()) / len(cpu):.2f} s against {sum(alone_cpu.values()) / len(alone_cpu):.2f} s "
          "(in the study it is forked from a server that has imported vtim)")
    print(f"study metrics equal the sequential runs' bit for bit: {same}")

    now = start_up(work, None, "now")
    if args.baseline is None:
        print(f"vtim run start-up (1 m, no plots, best of 3): {now[0]:.2f} s, CPU {now[1]:.2f} s")
        return 0
    before = start_up(work, args.baseline, "baseline")
    base_elapsed, base_rows, _ = study(work, study_path, args.workers, "study-baseline", args.baseline)
    print(f"vtim run start-up (1 m, no plots, best of 3): {now[0]:.2f} s, CPU {now[1]:.2f} s; "
          f"baseline {before[0]:.2f} s, CPU {before[1]:.2f} s")
    base_record = json.loads((work / "study-baseline" / "study.json").read_text())
    print(f"baseline vtim study: {base_elapsed:.1f} s (speed-up {sequential / base_elapsed:.2f}), "
          f"its cases {sum(float(r['wall_time_s']) for r in base_rows) / len(base_rows):.2f} s each in the study; "
          f"now {elapsed:.1f} s: {base_elapsed / elapsed:.2f} x faster")
    print(f"fixed cost outside the cases, table and plots (wall time - study.json elapsed_s): now "
          f"{elapsed - record['elapsed_s']:.2f} s, baseline {base_elapsed - base_record['elapsed_s']:.2f} s; "
          f"table and plots now {t['results_s']:.2f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
