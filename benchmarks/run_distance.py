"""Wall time, µs per step and peak memory of `vtim run` on the default scenario for 1 km and
10 km, co-simulated (direct feedthrough) next to the monolithic reference in the same run,
and the co-simulation's force error against the monolithic solution (issue 4).

    python benchmarks/run_distance.py [--distances 1000 10000] [--dt 5e-5]

Each run is its own `vtim run` process, so peak memory (ru_maxrss) is per run.
"""
from __future__ import annotations

import argparse

import numpy as np

from _runs import forces, vtim_run, workdir


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--distances", type=float, nargs="+", default=[1000.0, 10000.0])
    parser.add_argument("--dt", type=float, default=5e-5)
    parser.add_argument("--every", type=int, default=10, help="record every n-th step")
    args = parser.parse_args()
    tmp = workdir()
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


if __name__ == "__main__":
    main()
