"""Work-precision of the coupling schemes (issue 4): error against the monolithic reference
and wall time, for each scheme at Δt = 0.05, 0.1 and 0.2 ms over the default scenario.

    python benchmarks/coupling.py [--distance 300] [--dts 5e-5 1e-4 2e-4]

Each run is a separate `vtim run` process. The error is max |F − F_monolithic| over all
wheelsets and steps, relative to the peak monolithic force at the same Δt (the coupling
error alone). Explicit schemes that lose contact show it as a large error.
"""
from __future__ import annotations

import argparse

import numpy as np

from _runs import forces, vtim_run, workdir

SCHEMES = [("feedthrough", False), ("rollback", False), ("jacobi", False), ("jacobi", True),
           ("gauss-seidel", False), ("gauss-seidel", True)]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--distance", type=float, default=300.0)
    parser.add_argument("--dts", type=float, nargs="+", default=[5e-5, 1e-4, 2e-4])
    args = parser.parse_args()
    tmp = workdir()
    rows = []
    for dt in args.dts:
        base = {"run": {"distance_m": args.distance, "dt_s": dt}, "output": {"plots": False}}
        ref_summary, ref = vtim_run({**base, "run": {**base["run"], "coupling": "monolithic"}}, tmp, f"mono-{dt}")
        f_ref = forces(ref)
        peak = np.max(np.abs(f_ref))
        rows.append(("monolithic", dt, 0.0, ref_summary["wall_time_s"], ref_summary["steps"], 1.0))
        for scheme, extrapolate in SCHEMES:
            label = scheme + (" + extrapolation" if extrapolate else "")
            run = {**base["run"], "coupling": scheme, "extrapolate": extrapolate}
            try:
                summary, out = vtim_run({**base, "run": run}, tmp, f"{scheme}-{extrapolate}-{dt}")
            except RuntimeError as exc:
                rows.append((label, dt, float("nan"), float("nan"), 0, float("nan")))
                print(f"  {label} at dt = {dt}: {exc}")
                continue
            error = np.max(np.abs(forces(out) - f_ref)) / peak
            rows.append((label, dt, error, summary["wall_time_s"], summary["steps"],
                         summary["wall_time_s"] / ref_summary["wall_time_s"]))
            print(f"  done: {label} at dt = {dt}", flush=True)
    print(f"\nwork-precision over {args.distance:g} m, default scenario (paper car and track, 350 km/h, "
          "Chinese spectrum)\n")
    print("| scheme | Δt (ms) | error vs monolithic (of peak force) | wall time (s) | µs/step | time / monolithic |")
    print("|---|---|---|---|---|---|")
    for label, dt, error, wall, steps, ratio in rows:
        per_step = wall / steps * 1e6 if steps else float("nan")
        print(f"| {label} | {dt * 1e3:g} | {error:.2e} | {wall:.1f} | {per_step:.0f} | {ratio:.2f} |")


if __name__ == "__main__":
    main()
