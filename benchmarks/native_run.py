"""`vtim run` of the default scenario through the native FMUs (docs/native-fmus.md) beside the
pythonfmu FMUs and the monolithic reference, in the same benchmark: wall time of the stepping,
µs per step, the ratio to the pythonfmu run, and the largest force difference of the native
run from the pythonfmu one (relative to the peak force).

    python benchmarks/native_run.py [--distance 10000] [--dt 1e-4]

Each run is its own `vtim run` process (pythonfmu FMUs can abort a normal interpreter exit).
The issue's target (issue 28): 10 km at dt = 0.1 ms through the native FMUs in under 30 s.
"""
from __future__ import annotations

import argparse

import numpy as np

from _runs import forces, vtim_run, workdir


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--distance", type=float, default=1000.0, help="m (default 1000)")
    parser.add_argument("--dt", type=float, default=1e-4, help="s (default 1e-4)")
    args = parser.parse_args()
    kinds = (("pythonfmu", {"fmus": "python", "coupling": "feedthrough"}),
             ("native", {"fmus": "native", "coupling": "feedthrough"}),
             ("monolithic", {"coupling": "monolithic"}))
    rows, force = [], {}
    tmp = workdir()
    for label, run in kinds:
        sections = {"run": {"distance_m": args.distance, "dt_s": args.dt, **run}, "output": {"plots": False}}
        summary, folder = vtim_run(sections, tmp, label)
        force[label] = forces(folder)
        rows.append((label, summary["steps"], summary["wall_time_s"]))
    base = rows[0][2]
    peak = float(np.max(np.abs(force["pythonfmu"])))
    print(f"default scenario, {args.distance:g} m at dt = {args.dt:g} s")
    print(f"{'FMUs':<12}{'steps':>9}{'wall [s]':>10}{'us/step':>9}{'pythonfmu/this':>16}{'10 km [s]':>11}"
          f"{'max |dF|/peak vs pythonfmu':>28}")
    for label, steps, wall in rows:
        error = float(np.max(np.abs(force[label] - force["pythonfmu"]))) / peak
        print(f"{label:<12}{steps:>9}{wall:>10.2f}{wall / steps * 1e6:>9.1f}{base / wall:>16.2f}"
              f"{wall * 10000.0 / args.distance:>11.1f}{error:>28.2e}")


if __name__ == "__main__":
    main()
