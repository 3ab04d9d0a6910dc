"""Wall time, µs per step and peak memory of `vtim run` on the default scenario for 1 km and
10 km, co-simulated (direct feedthrough) next to the monolithic reference in the same run,
and the co-simulation's force error against the monolithic solution (issue 4); then runs of
1, 100 and 1,000 km (issue 15): time to the first step and peak RSS, each run stopped by
SIGINT after ``--stepping`` seconds of stepping (or run whole with ``--whole``), and the
irregularity's set-up in process: blocks (now) beside the whole-run sample (before).

    python benchmarks/run_distance.py [--distances 1000 10000] [--dt 5e-5]
    python benchmarks/run_distance.py --dt 1e-4 --distances 1000 --baseline 692e942 --extrapolate 10000

Each run is its own `vtim run` process, so peak memory (ru_maxrss) is per run. ``--baseline``
also runs an older commit of vtim (from a `git worktree` in a temporary folder, with its own
FMU cache) on the same scenarios in the same benchmark and prints the speed-up against it
(issue 16: the commit before the compiled kernels, 692e942). ``--extrapolate D`` prints the
wall time scaled to D metres (the cyclic window makes the cost per step constant).

    python benchmarks/run_distance.py --long-only [--long 1000 100000 1000000] [--stepping 20] [--whole]

Each run is its own `vtim run` process, so peak memory (ru_maxrss, from wait4) is per run; its
RSS is also sampled every second from the first step (/proc/PID/status), so a run stopped by
SIGINT shows whether its memory still grew. Time to the first step: from starting the process
to results.h5 appearing (the writer opens it right before the first step), so it includes
Python's start-up and the FMUs' set-up.
"""
from __future__ import annotations

import argparse
import contextlib
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

import h5py
import numpy as np

from _runs import forces, vtim_run, workdir, write_scenario


def _rss_mb(pid: int) -> float | None:
    """The resident set of process ``pid`` now (MB, VmRSS of /proc/PID/status), None once it is gone."""
    try:
        text = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return None
    line = next((line for line in text.splitlines() if line.startswith("VmRSS:")), None)
    return int(line.split()[1]) / 1024 if line else None


def long_run(distance: float, tmp, stepping_s: float, whole: bool) -> dict:
    """A default-scenario run of ``distance`` m, recorded every 100th step: time to the first
    step, steps made, µs per step, peak RSS (ru_maxrss from wait4) and the RSS sampled every
    second from the first step on (so that a run stopped by SIGINT after ``stepping_s`` of
    stepping, unless ``whole``, shows whether its memory was still growing)."""
    name = f"long-{distance:g}"
    scenario = write_scenario(tmp / f"{name}.toml", {"run": {"distance_m": distance},
                                                     "output": {"plots": False, "every": 100}})
    out = tmp / name
    started = time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-m", "orchestrator.cli", "run", str(scenario), "--out", str(out),
                             "--no-progress", "--checkpoint-every", "0"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    # The child is reaped only here, by wait4 (never by Popen.poll or send_signal, which would
    # leave wait4 nothing to wait for when the run ends before the signal).
    ended = None
    while not (out / "results.h5").exists():
        ended = os.wait4(proc.pid, os.WNOHANG)
        if ended[0]:
            raise RuntimeError(f"{name} failed before its first step (exit {os.waitstatus_to_exitcode(ended[1])})")
        time.sleep(0.01)
    first = time.perf_counter() - started
    rss = []  # (seconds since the first step, MB)
    signalled = False
    while True:
        ended = os.wait4(proc.pid, os.WNOHANG)
        if ended[0]:
            break
        now = time.perf_counter() - started - first
        if not whole and not signalled and now >= stepping_s:
            os.kill(proc.pid, signal.SIGINT)  # the child is not reaped yet: its pid is still its own
            signalled = True
        sample = _rss_mb(proc.pid)
        if sample is not None:
            rss.append((now, sample))
        time.sleep(0.05 if not rss or now < 2.0 else 1.0)
    _, status, usage = ended
    proc.returncode = os.waitstatus_to_exitcode(status)  # reaped: Popen must not wait for it again
    wall = time.perf_counter() - started - first
    with h5py.File(out / "results.h5") as f:
        steps = int(f.attrs["note"].split("after step ")[1].split()[0]) if "note" in f.attrs else None
    if steps is None:  # the run completed
        steps = json.loads((out / "summary.json").read_text())["steps"]
    return {"first_s": first, "steps": steps, "us_per_step": wall / steps * 1e6, "rss_mb": usage.ru_maxrss / 1024,
            "status": proc.returncode, "rss_samples": rss}


def rss_growth(samples) -> tuple[float, float]:
    """(RSS at 10 % of the stepping time, at its end) in MB, from :func:`long_run`'s samples."""
    if not samples:
        return float("nan"), float("nan")
    end = samples[-1][0]
    early = next(mb for t, mb in samples if t >= 0.1 * end)
    return early, max(mb for t, mb in samples[-5:])


def irregularity_setup(distance: float, whole_sample: bool) -> tuple[float, float]:
    """Seconds and peak traced MB to make the default rail for a run of ``distance`` m and read
    it under the wheels at the start: in blocks (now), or as one sample of the whole run (the
    method before issue 15, ``generate_components`` over the run's length)."""
    from orchestrator import excitation as irr

    tracemalloc.start()
    t = time.perf_counter()
    if whole_sample:
        rail = irr.generate_components(["china-ballastless"], distance + 150.0, seed=1)
    else:
        rail = irr.BlockProfile(["china-ballastless"], seed=1)
    rail.at(np.array([30.0, 27.5, 12.5, 10.0]))
    seconds = time.perf_counter() - t
    peak = tracemalloc.get_traced_memory()[1] / 2**20
    tracemalloc.stop()
    return seconds, peak


def irregularity_walk(distance: float) -> tuple[float, float]:
    """Seconds and peak traced MB to read the block rail under four wheels every 10 m over the
    whole ``distance``: every block of the run made once, the memory of at most three kept."""
    from orchestrator import excitation as irr

    rail = irr.BlockProfile(["china-ballastless"], seed=1)
    wheels = np.array([0.0, -2.5, -17.5, -20.0])
    tracemalloc.start()
    t = time.perf_counter()
    for x in np.arange(30.0, distance, 10.0):
        rail.at(x + wheels)
    seconds = time.perf_counter() - t
    peak = tracemalloc.get_traced_memory()[1] / 2**20
    tracemalloc.stop()
    return seconds, peak


def long_runs(distances, stepping_s: float, whole: bool) -> None:
    tmp = workdir()
    print(f"\n`vtim run`, default scenario (feedthrough, Δt = 0.1 ms), output every 100th step, "
          + ("run whole" if whole else f"stopped by SIGINT after {stepping_s:g} s of stepping") + "\n")
    print("| distance | exit | time to first step (s) | steps made | µs/step | RSS at 10 % of the stepping (MB) "
          "| RSS at its end (MB) | peak RSS (MB) | peak RSS / first run's |")
    print("|---|---|---|---|---|---|---|---|---|", flush=True)
    long_run(10.0, tmp, 0.0, True)  # warm-up: imports and the FMU cache read once from disk
    base = None
    for distance in distances:
        r = long_run(distance, tmp, stepping_s, whole)
        base = base or r["rss_mb"]
        early, late = rss_growth(r["rss_samples"])
        print(f"| {distance / 1e3:g} km | {r['status']} | {r['first_s']:.2f} | {r['steps']:,} | {r['us_per_step']:.0f} | "
              f"{early:.1f} | {late:.1f} | {r['rss_mb']:.1f} | {r['rss_mb'] / base:.3f} |", flush=True)
    print("\nIrregularity set-up in process (make the rail, read it at the start): blocks vs one sample of the run\n")
    print("| distance | blocks: s | blocks: peak MB | whole sample: s | whole sample: peak MB "
          "| blocks walked over the distance: s | its peak MB |")
    print("|---|---|---|---|---|---|---|", flush=True)
    import scipy.signal  # noqa: F401  (imported once, before the first timing)

    for distance in distances:
        now = irregularity_setup(distance, False)
        before = irregularity_setup(distance, True) if distance <= 100_000 else None
        walk = irregularity_walk(distance)
        old = f"{before[0]:.2f} | {before[1]:.0f}" if before else "not run | not run"
        print(f"| {distance / 1e3:g} km | {now[0]:.2f} | {now[1]:.0f} | {old} | {walk[0]:.1f} | {walk[1]:.0f} |",
              flush=True)

ROOT = Path(__file__).resolve().parent.parent


@contextlib.contextmanager
def baseline_tree(commit: str):
    """A detached `git worktree` of ``commit`` in a temporary folder, removed afterwards."""
    with tempfile.TemporaryDirectory(prefix="vtim-baseline-") as tmp:
        tree = Path(tmp) / "tree"
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(tree), commit],
                       check=True, capture_output=True)
        if (tree / "setup.py").exists():  # its C kernels compiled in place, as an install of it would have them
            subprocess.run([sys.executable, "setup.py", "build_ext", "--inplace", "-q"], cwd=tree, check=True,
                           capture_output=True)
        try:
            yield tree, {"VTIM_CACHE": str(Path(tmp) / "fmu-cache")}
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(tree)], capture_output=True)


def against_baseline(args, tmp: Path) -> None:
    """Today's code next to ``args.baseline`` on the same scenarios: µs/step, memory, ratio,
    and whether co-simulated and monolithic forces agree bit for bit (issue 16)."""
    scale = (args.extrapolate or 0.0)
    print(f"`vtim run`, default scenario, Δt = {args.dt * 1e3:g} ms; this tree against commit {args.baseline}\n")
    print("| distance | coupling | code | wall time (s) | µs/step | peak RSS (MB) | speed-up | forces ft == mono |"
          + (f" wall time at {scale / 1e3:g} km (s, ×{scale / args.distances[0]:g}) |" if scale else ""))
    print("|---|---|---|---|---|---|---|---|" + ("---|" if scale else ""), flush=True)
    with baseline_tree(args.baseline) as (tree, env):
        for distance in args.distances:
            runs = {}
            for label, code, extra in (("this", None, None), (args.baseline, tree, env)):
                for coupling in ("feedthrough", "monolithic"):
                    sections = {"run": {"distance_m": distance, "dt_s": args.dt, "coupling": coupling},
                                "output": {"plots": False, "every": args.every}}
                    runs[label, coupling] = vtim_run(sections, tmp, f"{label}-{coupling}-{distance:g}", code, extra)
            for coupling in ("feedthrough", "monolithic"):
                for label in ("this", args.baseline):
                    summary, out = runs[label, coupling]
                    wall, steps = summary["wall_time_s"], summary["steps"]
                    speedup = runs[args.baseline, coupling][0]["wall_time_s"] / wall
                    same = np.array_equal(forces(runs[label, "feedthrough"][1]), forces(runs[label, "monolithic"][1]))
                    print(f"| {distance / 1e3:g} km | {coupling} | {label} | {wall:.1f} | {wall / steps * 1e6:.0f} | "
                          f"{summary['peak_rss_mb']:.0f} | {speedup:.2f} | {'bit-identical' if same else 'DIFFER'} |"
                          + (f" {wall * scale / distance:.0f} |" if scale else ""), flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--distances", type=float, nargs="+", default=[1000.0, 10000.0])
    parser.add_argument("--dt", type=float, default=5e-5)
    parser.add_argument("--every", type=int, default=10, help="record every n-th step")
    parser.add_argument("--baseline", help="also run this git commit of vtim and print the speed-up against it")
    parser.add_argument("--extrapolate", type=float, help="with --baseline: print wall times scaled to this distance (m)")
    parser.add_argument("--long", type=float, nargs="+", default=[1000.0, 100_000.0, 1_000_000.0],
                        help="distances (m) of the long runs")
    parser.add_argument("--stepping", type=float, default=20.0, help="seconds of stepping before SIGINT")
    parser.add_argument("--whole", action="store_true", help="run the long runs whole (1,000 km: ~1 h)")
    parser.add_argument("--long-only", action="store_true", help="only the long runs")
    args = parser.parse_args()
    if args.long_only:
        long_runs(args.long, args.stepping, args.whole)
        return
    tmp = workdir()
    if args.baseline:
        against_baseline(args, tmp)
        return
    print(f"`vtim run`, default scenario, Δt = {args.dt * 1e3:g} ms\n")
    print("| distance | coupling | wall time (s) | µs/step | peak RSS (MB) | time / monolithic | force error vs monolithic |")
    print("|---|---|---|---|---|---|---|", flush=True)
    for distance in args.distances:
        results = {}
        for coupling in ("monolithic", "feedthrough"):
            sections = {"run": {"distance_m": distance, "dt_s": args.dt, "coupling": coupling},
                        "output": {"plots": False, "every": args.every}}
            summary, out = vtim_run(sections, tmp, f"{coupling}-{distance:g}")
            results[coupling] = (summary, forces(out))
        (mono, f_mono), (cosim, f_cosim) = results["monolithic"], results["feedthrough"]
        error = np.max(np.abs(f_cosim - f_mono)) / np.max(np.abs(f_mono))
        for name, summary in (("monolithic", mono), ("feedthrough", cosim)):
            wall, steps = summary["wall_time_s"], summary["steps"]
            print(f"| {distance / 1e3:g} km | {name} | {wall:.1f} | {wall / steps * 1e6:.0f} | "
                  f"{summary['peak_rss_mb']:.0f} | {wall / mono['wall_time_s']:.2f} | "
                  f"{error if name == 'feedthrough' else 0.0:.1e} |", flush=True)
    long_runs(args.long, args.stepping, args.whole)


if __name__ == "__main__":
    main()
