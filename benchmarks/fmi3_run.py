"""`vtim run` of the default scenario on the native FMUs as FMI 2.0 and as FMI 3.0 (issue 24), in
the same benchmark: wall time of the stepping, µs per step, the ratio FMI 3.0 / FMI 2.0, and
whether the forces are the same bits.

    python benchmarks/fmi3_run.py [--distance 1000] [--dt 1e-4] [--repeat 2] [--vehicle car]

Each run is its own `vtim run` process. The two versions run in turn, ``--repeat`` times each
(FMI 2.0, FMI 3.0, FMI 2.0, …), so that a change of the machine's load falls on both; the
fastest run of each is compared. The FMUs are built (or taken from the cache) before the first
timed run.
"""
from __future__ import annotations

import argparse

import numpy as np

from _runs import forces, vtim_run, workdir


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--distance", type=float, default=1000.0, help="m (default 1000)")
    parser.add_argument("--dt", type=float, default=1e-4, help="s (default 1e-4)")
    parser.add_argument("--repeat", type=int, default=2, help="runs of each version (default 2)")
    parser.add_argument("--vehicle", default="car", help="built-in vehicle (default car; train: 3 cars)")
    args = parser.parse_args()
    tmp = workdir()

    def sections(fmi: int, distance: float) -> dict:
        return {"vehicle": {"model": args.vehicle},
                "run": {"distance_m": distance, "dt_s": args.dt, "fmus": "native", "fmi": fmi,
                        "coupling": "feedthrough"}, "output": {"plots": False}}

    for fmi in (2, 3):  # build or fetch the FMUs: not timed
        vtim_run(sections(fmi, 10 * args.dt * 350 / 3.6), tmp, f"warm-{fmi}")
    best, force, steps = {2: np.inf, 3: np.inf}, {}, 0
    for k in range(args.repeat):
        for fmi in (2, 3):
            summary, folder = vtim_run(sections(fmi, args.distance), tmp, f"fmi{fmi}-{k}")
            best[fmi] = min(best[fmi], summary["wall_time_s"])
            force[fmi], steps = forces(folder), summary["steps"]
    print(f"default scenario ({args.vehicle}), {args.distance:g} m at dt = {args.dt:g} s, native FMUs, "
          f"feedthrough; fastest of {args.repeat} runs each")
    print(f"{'FMI':<6}{'steps':>9}{'wall [s]':>10}{'us/step':>9}{'this/FMI 2.0':>14}")
    for fmi in (2, 3):
        print(f"{fmi}.0{'':<3}{steps:>9}{best[fmi]:>10.2f}{best[fmi] / steps * 1e6:>9.1f}{best[fmi] / best[2]:>14.2f}")
    same = force[2].tobytes() == force[3].tobytes()
    print(f"forces FMI 3.0 vs FMI 2.0: {'the same bits' if same else 'DIFFER'} "
          f"(max |dF| {np.max(np.abs(force[3] - force[2])):.3g} N)")


if __name__ == "__main__":
    main()
