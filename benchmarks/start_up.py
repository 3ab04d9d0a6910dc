"""Wall time of the default ``vtim run`` (1 km, feedthrough, every step recorded, three plots)
split into its phases, for this tree and, in the same run, an older commit (issue 16).

    python benchmarks/start_up.py [--baseline a122ecc] [--repeat 2] [--distance 1000]

Each run is ``vtim run --out DIR`` in its own process (the default scenario, the progress bar
on), driven by a few lines that time the phases with perf_counter by wrapping functions both
trees have: the interpreter's own start (the process's wall time less what the driver saw),
the imports of ``orchestrator.run``, the set-up before the first step (scenario, FMUs, checks,
irregularity, coupler: up to the results writer), the stepping, the writer's close, summary.json,
the plots and the exit. A warm-up run per tree first builds its FMUs into its own cache. Figures
are medians of ``--repeat`` runs; the machine may be shared, so compare within one run only.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

# Runs `vtim run` with perf_counter marks at the phase boundaries; prints them as JSON.
DRIVER = r"""
import json, os, sys, time
marks = {"driver": time.perf_counter()}
def mark(name):
    marks.setdefault(name, time.perf_counter())
from orchestrator import cli, run
try:
    from orchestrator.results import writer as results
except ImportError:  # a baseline from before the layout of issue 23
    from orchestrator import results
mark("imports")
def wrapped(module, name, before=None, after=None):
    inner = getattr(module, name)
    def call(*args, **kwargs):
        if before: mark(before)
        out = inner(*args, **kwargs)
        if after: mark(after)
        return out
    setattr(module, name, call)
wrapped(run, "ResultWriter", after="set-up")
wrapped(results.ResultWriter, "close", before="stepping", after="writer closed")
wrapped(run, "plot", before="summary", after="plots")
leave = os._exit
def report(status):
    mark("exit")
    print("PHASES " + json.dumps({"status": status, **marks}), flush=True)
    leave(status)
os._exit = report
cli.main(sys.argv[1:])
"""
PHASES = ["imports", "set-up", "stepping", "writer closed", "summary", "plots", "exit"]
LABELS = {"imports": "imports (orchestrator.run)", "set-up": "set-up before the first step (scenario, FMUs, "
          "checks, irregularity)", "stepping": "stepping", "writer closed": "results writer's close",
          "summary": "summary.json", "plots": "plots", "exit": "exit (FMUs freed, unzipped files removed)"}


def default_run(tree: Path, cache: Path | None, out: Path, distance: float | None) -> dict:
    """Seconds of each phase of one default `vtim run` in ``tree``."""
    env = {**os.environ, "PYTHONPATH": str(tree), **({"VTIM_CACHE": str(cache)} if cache else {})}
    extra = ["--distance", f"{distance:g}"] if distance else []
    started = time.perf_counter()
    proc = subprocess.run([sys.executable, "-c", DRIVER, "run", "--out", str(out), *extra], cwd=tree, env=env,
                          capture_output=True, text=True)
    total = time.perf_counter() - started
    line = next((ln for ln in proc.stdout.splitlines() if ln.startswith("PHASES ")), None)
    if proc.returncode != 0 or line is None:
        raise RuntimeError(f"vtim run in {tree} failed ({proc.returncode}): {proc.stderr.strip()[-800:]}")
    marks = json.loads(line[len("PHASES "):])
    seen = marks["exit"] - marks["driver"]
    phases = {"python start-up": total - seen}
    previous = marks["driver"]
    for name in PHASES:
        if name in marks:
            phases[name] = marks[name] - previous
            previous = marks[name]
    phases["total"] = total
    return phases


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--baseline", default="a122ecc", help="git commit to run beside this tree (default a122ecc)")
    parser.add_argument("--repeat", type=int, default=2, help="runs per tree after the warm-up (median)")
    parser.add_argument("--distance", type=float, help="override the default 1 km (for a quick check)")
    args = parser.parse_args()
    sys.path.insert(0, str(ROOT / "benchmarks"))
    from master_step import built_baseline

    results = {}
    with tempfile.TemporaryDirectory(prefix="vtim-start-up-") as tmp, built_baseline(args.baseline) as (base, cache):
        trees = {"this": (ROOT, Path(os.environ["VTIM_CACHE"]) if os.environ.get("VTIM_CACHE") else None),
                 args.baseline: (base, cache)}
        for label, (tree, fmus) in trees.items():
            default_run(tree, fmus, Path(tmp) / f"warm-{label}", 20.0)
        for i in range(args.repeat):
            for label, (tree, fmus) in trees.items():  # alternated: a load that comes and goes hits both
                results.setdefault(label, []).append(default_run(tree, fmus, Path(tmp) / f"{label}-{i}", args.distance))
    print(f"Default `vtim run --out DIR`{f' --distance {args.distance:g}' if args.distance else ''}: wall time (s) "
          f"by phase, median of {args.repeat} runs each, this tree beside {args.baseline} in the same benchmark\n")
    print(f"| phase | this | {args.baseline} | this − {args.baseline} |")
    print("|---|---|---|---|")
    for name in ["python start-up", *PHASES, "total"]:
        this, old = (statistics.median(r[name] for r in results[label]) for label in results)
        title = LABELS.get(name, name)
        print(f"| {'**total**' if name == 'total' else title} | {this:.2f} | {old:.2f} | {this - old:+.2f} |")
    mine = [n for n in ["python start-up", *PHASES] if n != "stepping"]
    this_rest, old_rest = (statistics.median(sum(r[n] for n in mine) for r in results[label]) for label in results)
    print(f"| everything but the stepping | {this_rest:.2f} | {old_rest:.2f} | {this_rest - old_rest:+.2f} |")


if __name__ == "__main__":
    main()
