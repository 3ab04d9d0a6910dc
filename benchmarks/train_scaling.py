"""Cost of whole train sets (issue 25): `vtim run` with the built-in train of 1, 2, 4, 8 and 16
cars, co-simulated (direct feedthrough through the FMUs) and monolithic, in one run of this
script. It prints µs per step, µs per wheelset-step and peak RSS, the ratio of each to one car,
and co-simulation over monolithic.

    python benchmarks/train_scaling.py [--cars 1 2 4 8 16] [--distance 40] [--repeat 3]

Each run is its own `vtim run` process (peak RSS is ru_maxrss of that process) on the default
scenario (Chinese ballastless spectrum, Δt = 0.1 ms, 350 km/h), every 10th step recorded, no
plots, one BLAS thread. The time per step is the CPU time (user + system, of the run's process)
of the steps a long run makes beyond a short one, so that the start-up and the first step's
set-up cancel. CPU time rather than wall time: the machine this runs on is shared and loaded,
and CPU time does not count the time other processes hold the cores (it still feels their
load on caches and memory). Each case is run ``--repeat`` times and the least time is kept
(the least disturbed; the spread is printed beside it).
"""
from __future__ import annotations

import argparse
import resource

from _runs import vtim_run, workdir

TARGET_SCALING = 16.0  # 16 cars co-simulated at no more than 16 x one car
TARGET_MONOLITHIC = 1.5  # at 16 cars co-simulation within 1.5 x of monolithic


SHORT_M = 3.0  # the short run of each pair: its time holds the first step's set-up (K_eff⁻¹ rows), as the long one's


ONE_THREAD = {name: "1" for name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")}


def _cpu_s() -> float:
    """CPU time (user + system, s) of the child processes waited for so far."""
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def case(cars: int, coupling: str, distance: float, tmp, repeat: int) -> dict:
    """µs per step: the difference of the CPU times of a run of ``distance`` and one of
    :data:`SHORT_M` over the difference of their steps (what the start-up and the first step
    set up cancels; CPU time, not wall time, as other processes load the machine), the least
    of ``repeat`` such pairs, their spread, and the peak RSS (MB) of the long runs."""
    times, rss = [], 0.0
    for k in range(repeat):
        runs = []
        for length in (SHORT_M, distance):
            before = _cpu_s()
            summary, _ = vtim_run({"vehicle": {"model": "train", "build": {"n_cars": cars}},
                                   "run": {"distance_m": length, "coupling": coupling},
                                   "output": {"plots": False, "every": 10}}, tmp, f"{coupling}-{cars}-{length:g}-{k}",
                                  env=ONE_THREAD)
            runs.append((summary, _cpu_s() - before))
        (short, short_cpu), (long_, long_cpu) = runs
        times.append((long_cpu - short_cpu) / (long_["steps"] - short["steps"]) * 1e6)
        rss = max(rss, long_["peak_rss_mb"])
    return {"us": min(times), "spread": max(times) / min(times) - 1.0, "rss": rss, "wheelsets": 4 * cars}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cars", type=int, nargs="+", default=[1, 2, 4, 8, 16])
    parser.add_argument("--distance", type=float, default=40.0, help="m of the long run of each case")
    parser.add_argument("--repeat", type=int, default=3, help="runs per case (the least time is kept)")
    args = parser.parse_args()
    tmp = workdir()
    results = {(c, mode): case(c, mode, args.distance, tmp, args.repeat)
               for c in args.cars for mode in ("feedthrough", "monolithic")}
    base = {mode: results[(args.cars[0], mode)] for mode in ("feedthrough", "monolithic")}
    print(f"train scaling: steps of {args.distance:g} m beyond {SHORT_M:g} m, least of {args.repeat} pairs of runs "
          "(spread: slowest/least - 1)")
    print(f"{'cars':>4} {'ws':>3} | {'co-sim us/step':>14} {'us/ws-step':>10} {'x 1 car':>7} {'spread':>6} "
          f"{'RSS MB':>7} | {'mono us/step':>12} {'us/ws-step':>10} {'x 1 car':>7} {'RSS MB':>7} | {'co/mono':>7}")
    for c in args.cars:
        co, mono = results[(c, "feedthrough")], results[(c, "monolithic")]
        print(f"{c:>4} {co['wheelsets']:>3} | {co['us']:>14.0f} {co['us'] / co['wheelsets']:>10.1f} "
              f"{co['us'] / base['feedthrough']['us']:>7.2f} {co['spread']:>6.0%} {co['rss']:>7.0f} | "
              f"{mono['us']:>12.0f} {mono['us'] / mono['wheelsets']:>10.1f} {mono['us'] / base['monolithic']['us']:>7.2f} "
              f"{mono['rss']:>7.0f} | {co['us'] / mono['us']:>7.2f}")
    last, first = args.cars[-1], args.cars[0]
    co, mono = results[(last, "feedthrough")], results[(last, "monolithic")]
    scale = co["us"] / base["feedthrough"]["us"]
    print(f"co-simulated, {last} cars / {first} car: {scale:.2f} x (target <= {TARGET_SCALING:g} x for 16 / 1)")
    print(f"{last} cars, co-simulated / monolithic: {co['us'] / mono['us']:.2f} (target <= {TARGET_MONOLITHIC:g})")
    for mode in ("feedthrough", "monolithic"):  # memory: what each wheelset adds, between consecutive sizes
        steps = [(results[(b, mode)]["rss"] - results[(a, mode)]["rss"]) / (4 * (b - a))
                 for a, b in zip(args.cars, args.cars[1:])]
        print(f"{mode}: peak RSS added per wheelset between consecutive sizes (MB): "
              + ", ".join(f"{s:.2f}" for s in steps) + " (linear memory: no growth along the row)")


if __name__ == "__main__":
    main()
