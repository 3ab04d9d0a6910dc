"""`vtim run` of the default scenario through the native FMUs (docs/native-fmus.md), with the
compiled feedthrough loop (orchestrator/coupling/fmi_loop.py) and with the Python loop
(VTIM_FMI_LOOP=0), beside the pythonfmu FMUs and the monolithic reference, in the same benchmark:
wall time of the stepping, µs per step, the ratio to the pythonfmu run and to monolithic, and the
largest force difference of each run from the pythonfmu one (relative to the peak force).

    python benchmarks/native_run.py [--distance 10000] [--dt 1e-4] [--instructions 2000] [--baseline COMMIT]
        [--issue-tree DIR]

Each run is its own `vtim run` process (pythonfmu FMUs can abort a normal interpreter exit).
The issue's target (issue 28): 10 km at dt = 0.1 ms through the native FMUs in under 30 s.
``--instructions N`` also counts the instructions per step under valgrind (cachegrind): the
difference of a run of N and of 2 N steps, start-up cancelled. The count does not depend on the
machine's load, so its ratios hold where the wall times are disturbed. ``--baseline COMMIT`` also
runs the native FMUs of that commit in the compiled loop (a temporary `git worktree`,
run_distance.py's baseline_tree) and says whether its forces equal this tree's bit for bit.
``--issue-tree DIR`` also runs the pythonfmu FMUs and monolithic of the source tree in DIR (a
worktree of the commit the issue measured, 4449f59: pythonfmu 48 µs/step, monolithic 24 µs/step
on the issue's machine) in the same run: how much slower this machine is than the issue's, and
the 30 s target scaled to it.
"""
from __future__ import annotations

import argparse
import contextlib

import numpy as np

from pathlib import Path

from _runs import forces, vtim_run, workdir
from run_distance import baseline_tree

KINDS = (("pythonfmu", {"fmus": "python", "coupling": "feedthrough"}, {}),
         ("native, Python loop", {"fmus": "native", "coupling": "feedthrough"}, {"VTIM_FMI_LOOP": "0"}),
         ("native, compiled loop", {"fmus": "native", "coupling": "feedthrough"}, {"VTIM_FMI_LOOP": "1"}),
         ("monolithic", {"coupling": "monolithic"}, {}))
ISSUE_US_PER_STEP = {"pythonfmu": 48.0, "monolithic": 24.0}  # issue 28, measured at 4449f59 on its machine
ISSUE = " (issue's tree)"
VALGRIND = ["valgrind", "--tool=cachegrind", "--cache-sim=no", "--cachegrind-out-file=/dev/null"]


def instructions_per_step(run: dict, env: dict, steps: int, dt: float, tmp, label: str, code=None) -> float:
    """Instructions per step of `vtim run` (valgrind) in the tree ``code`` (None: this one): runs
    of ``steps`` and 2 ``steps`` steps, the difference over ``steps``."""
    counts = []
    for k, count in enumerate((steps, 2 * steps)):
        log = tmp / f"{label}-{k}.valgrind"
        sections = {"run": {"distance_m": count * dt * 350 / 3.6, "dt_s": dt, **run}, "output": {"plots": False}}
        vtim_run(sections, tmp, _name(label, k), code, env={**env, "PYTHONHASHSEED": "0", "OPENBLAS_NUM_THREADS": "1"},
                 prefix=[*VALGRIND, f"--log-file={log}"])
        line = next(line for line in log.read_text().splitlines() if "I   refs" in line or "I refs" in line)
        counts.append(int(line.split(":")[-1].replace(",", "")))
    return (counts[1] - counts[0]) / steps


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--distance", type=float, default=1000.0, help="m (default 1000)")
    parser.add_argument("--dt", type=float, default=1e-4, help="s (default 1e-4)")
    parser.add_argument("--instructions", type=int, default=0, metavar="STEPS",
                        help="also count instructions per step under valgrind (minutes per kind)")
    parser.add_argument("--baseline", help="also run the native FMUs of this git commit in the compiled loop")
    parser.add_argument("--issue-tree", type=Path, metavar="DIR",
                        help="also run pythonfmu and monolithic of the source tree DIR (the issue's commit)")
    args = parser.parse_args()
    with baseline_tree(args.baseline) if args.baseline else contextlib.nullcontext((None, None)) as (tree, env):
        kinds = [(label, run, extra, None) for label, run, extra in KINDS]
        if tree is not None:
            kinds.insert(3, (f"native@{args.baseline}", KINDS[2][1], {**KINDS[2][2], **env}, tree))
        if args.issue_tree:  # (its scenario has no run.fmus: pythonfmu only)
            kinds += [(label + ISSUE, {"coupling": run["coupling"]}, {}, args.issue_tree)
                      for label, run, _ in KINDS if label in ISSUE_US_PER_STEP]
        report(args, kinds)


def _name(label: str, k: int | None = None) -> str:
    return label.replace(" ", "_").replace(",", "").replace("@", "-") + ("" if k is None else f"-{k}")


def report(args, kinds: list) -> None:
    """Run and print each kind: (label, run section, environment, source tree or None)."""
    rows, force = [], {}
    tmp = workdir()
    for label, run, env, code in kinds:
        sections = {"run": {"distance_m": args.distance, "dt_s": args.dt, **run}, "output": {"plots": False}}
        summary, folder = vtim_run(sections, tmp, _name(label), code, env)
        force[label] = forces(folder)
        rows.append((label, summary["steps"], summary["wall_time_s"]))
    wall_of = {label: wall for label, _, wall in rows}
    base, mono = wall_of["pythonfmu"], wall_of["monolithic"]
    peak = float(np.max(np.abs(force["pythonfmu"])))
    print(f"default scenario, {args.distance:g} m at dt = {args.dt:g} s, every step recorded")
    print(f"{'FMUs':<26}{'steps':>9}{'wall [s]':>10}{'us/step':>9}{'pythonfmu/this':>16}{'this/mono':>11}"
          f"{'10 km [s]':>11}{'max |dF|/peak vs pythonfmu':>28}")
    for label, steps, wall in rows:
        error = float(np.max(np.abs(force[label] - force["pythonfmu"]))) / peak
        print(f"{label:<26}{steps:>9}{wall:>10.2f}{wall / steps * 1e6:>9.1f}{base / wall:>16.2f}{wall / mono:>11.2f}"
              f"{wall * 10000.0 / args.distance:>11.1f}{error:>28.2e}")
    for label in [label for label, *_ in kinds if "@" in label]:
        same = np.array_equal(force[label], force["native, compiled loop"])
        print(f"forces of {label} and of this tree's native compiled loop: {'bit-identical' if same else 'DIFFER'}")
    steps = rows[0][1]
    old = {label: wall_of[label + ISSUE] / steps * 1e6 for label in ISSUE_US_PER_STEP if label + ISSUE in wall_of}
    if old:
        factor = {label: us / ISSUE_US_PER_STEP[label] for label, us in old.items()}
        mean = float(np.sqrt(np.prod(list(factor.values()))))
        compiled = wall_of["native, compiled loop"] / steps * 1e6
        print(f"\nthe issue's tree here: " + ", ".join(
            f"{label} {us:.1f} us/step (the issue measured {ISSUE_US_PER_STEP[label]:g}: x {factor[label]:.2f})"
            for label, us in old.items()))
        print(f"this machine is {mean:.2f} x slower than the issue's (geometric mean); the native compiled loop "
              f"there: {compiled / mean:.1f} us/step, {compiled / mean * 1e-6 * 10000.0 / (args.dt * 350 / 3.6):.1f} s "
              f"per 10 km; the 30 s target here: {30.0 * mean:.0f} s")
    if args.instructions:
        print(f"\ninstructions per step (valgrind, runs of {args.instructions} and {2 * args.instructions} steps)")
        counts = {label: instructions_per_step(run, env, args.instructions, args.dt, tmp, label, code)
                  for label, run, env, code in kinds}
        for label, count in counts.items():
            print(f"{label:<23}{count:>12,.0f}  pythonfmu/this {counts['pythonfmu'] / count:5.2f}  "
                  f"this/mono {count / counts['monolithic']:5.2f}", flush=True)


if __name__ == "__main__":
    main()
