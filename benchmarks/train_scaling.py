"""Cost of whole train sets (issue 25): the built-in train of 1, 2, 4, 8 and 16 cars,
co-simulated (direct feedthrough through the FMUs: the pythonfmu FMUs, and the native FMUs in the
compiled feedthrough loop, orchestrator/coupling/fmi_loop.py) and monolithic, in one run of this
script. It prints µs per step, µs per wheelset-step and peak RSS, the ratio of each to one car,
and each co-simulation over monolithic.

    python benchmarks/train_scaling.py [--cars 1 2 4 8 16] [--steps 1500] [--warmup 200] [--instructions 200]
                                       [--baseline COMMIT]

Each case is a child process running the loop of :func:`orchestrator.run.run`
(benchmarks/master_step.py's child: the default scenario, Δt = 0.1 ms, 350 km/h, Chinese
ballastless spectrum, every 10th step recorded with the results writer) for ``--warmup``
steps, then ``--steps`` more in chunks of 250. The machine this runs on is shared and loaded
(load average 11 on 2 cores while this was written): the figure kept is the CPU time per step
of the child (it does not count the time other processes hold the cores), with the fastest
chunk's wall time beside it. ``--instructions N`` also counts instructions per step under valgrind (the difference of
runs of 100 and 100 + N steps): a figure that the machine's load does not change. Peak RSS is
the child's ru_maxrss. ``--baseline COMMIT`` also runs the native FMUs of that commit (a temporary
`git worktree`, master_step.py's built_baseline) in the same run: its column is "native@COMMIT".
"""
from __future__ import annotations

import argparse
import contextlib

from master_step import ROOT, built_baseline, instructions_per_step, measure

TARGET_SCALING = 16.0  # 16 cars co-simulated at no more than 16 x one car
TARGET_MONOLITHIC = 1.5  # at 16 cars co-simulation within 1.5 x of monolithic
EVERY = 10
MODES = {"pythonfmu": ("feedthrough", "python"), "native": ("feedthrough", "native"),
         "monolithic": ("monolithic", "python")}  # label: (coupling, FMUs)
CO = ("pythonfmu", "native")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cars", type=int, nargs="+", default=[1, 2, 4, 8, 16])
    parser.add_argument("--steps", type=int, default=1500)
    parser.add_argument("--warmup", type=int, default=200)
    parser.add_argument("--instructions", type=int, default=0, metavar="STEPS",
                        help="also count instructions per step under valgrind (minutes per case)")
    parser.add_argument("--baseline", help="also run the native FMUs of this git commit")
    args = parser.parse_args()
    with built_baseline(args.baseline) if args.baseline else contextlib.nullcontext((None, None)) as baseline:
        report(args, baseline)


def report(args, baseline) -> None:
    """Measure and print every case; `baseline` is (tree, FMU cache) of --baseline, or Nones."""
    modes = {label: (coupling, fmus, ROOT, None) for label, (coupling, fmus) in MODES.items()}
    co = list(CO)
    if baseline[0] is not None:
        modes[f"native@{args.baseline}"] = (*MODES["native"], *baseline)
        co.append(f"native@{args.baseline}")
    results = {}
    for cars in args.cars:
        for mode, (coupling, fmus, tree, cache) in modes.items():
            results[cars, mode] = measure(tree, cache, coupling, _with_cars(args, cars, fmus), EVERY)
    first, last = args.cars[0], args.cars[-1]
    print(f"train scaling: {args.steps} steps after {args.warmup} of warm-up, every {EVERY}th recorded; CPU µs "
          "per step (the fastest chunk of 250 steps in wall time in brackets: what the load leaves)")
    head = f"{'cars':>4} {'ws':>3} |"
    for mode in modes:
        head += f" {mode + ' us/step':>24} {'us/ws-step':>10} {'x 1 car':>7} {'RSS MB':>7} |"
    print(head + "".join(f" {mode + '/mono':>15}" for mode in co))
    for cars in args.cars:
        line = f"{cars:>4} {4 * cars:>3} |"
        for mode in modes:
            r, base = results[cars, mode], results[first, mode]
            line += (f" {r['cpu_us_per_step']:>11.0f} ({r['best_us_per_step']:>9.0f}) "
                     f"{r['cpu_us_per_step'] / (4 * cars):>10.1f} {r['cpu_us_per_step'] / base['cpu_us_per_step']:>7.2f} "
                     f"{r['peak_rss_mb']:>7.0f} |")
        mono = results[cars, "monolithic"]["cpu_us_per_step"]
        print(line + "".join(f" {results[cars, mode]['cpu_us_per_step'] / mono:>15.2f}" for mode in co))
    for mode in co:
        scale = results[last, mode]["cpu_us_per_step"] / results[first, mode]["cpu_us_per_step"]
        ratio = results[last, mode]["cpu_us_per_step"] / results[last, "monolithic"]["cpu_us_per_step"]
        print(f"co-simulated ({mode} FMUs), {last} cars / {first} car: {scale:.2f} x "
              f"(target <= {TARGET_SCALING:g} x for 16 / 1)")
        print(f"{last} cars, co-simulated ({mode} FMUs) / monolithic: {ratio:.2f} (target <= {TARGET_MONOLITHIC:g})")
    for mode in co[len(CO):]:  # the baseline's native FMUs: the same records?
        same = all(results[cars, mode]["forces"] == results[cars, "native"]["forces"] for cars in args.cars)
        print(f"recorded forces of {mode} and of this tree's native FMUs: {'bit-identical' if same else 'DIFFER'}")
    for mode in modes:  # memory: what each wheelset adds, between consecutive sizes
        added = [(results[b, mode]["peak_rss_mb"] - results[a, mode]["peak_rss_mb"]) / (4 * (b - a))
                 for a, b in zip(args.cars, args.cars[1:])]
        print(f"{mode}: peak RSS added per wheelset between consecutive sizes (MB): "
              + ", ".join(f"{s:.2f}" for s in added) + " (linear memory: about constant along the row)")
    if args.instructions:
        print(f"\ninstructions per step (valgrind, {args.instructions} steps beyond 100)")
        counts = {}
        for cars in args.cars:
            counts[cars] = {mode: instructions_per_step(tree, cache, coupling, _with_cars(args, cars, fmus), EVERY)
                            for mode, (coupling, fmus, tree, cache) in modes.items()}
            mono = counts[cars]["monolithic"]
            print(f"{cars:>4} cars: " + ", ".join(f"{mode} {count:>12,.0f} ({count / counts[first][mode]:.2f} x 1 car)"
                                                  for mode, count in counts[cars].items())
                  + "".join(f", {mode}/mono {counts[cars][mode] / mono:.2f}" for mode in co), flush=True)


def _with_cars(args, cars: int, fmus: str = "python"):
    """master_step's arguments for a child with ``cars`` cars on the ``fmus`` kind of FMUs."""
    return argparse.Namespace(steps=args.steps, warmup=args.warmup, instructions=args.instructions, cars=cars,
                              fmus=fmus)


if __name__ == "__main__":
    main()
