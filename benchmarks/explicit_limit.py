"""Where the explicit coupling schemes diverge with the built-in car and track: the peak force
over 20 m at 350 km/h for jacobi and gauss-seidel at several Δt, as a ratio to feedthrough's at
the same Δt (the basis of orchestrator.plausibility.EXPLICIT_UNSTABLE_DT_S).

    python benchmarks/explicit_limit.py [--distance 20] [--dt 1e-4 8e-5 5e-5]
"""
from __future__ import annotations

import argparse
import os
import sys
import warnings


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--distance", type=float, default=20.0)
    parser.add_argument("--dt", type=float, nargs="+", default=[1.2e-4, 1e-4, 8e-5, 5e-5])
    args = parser.parse_args()
    from orchestrator import api
    from orchestrator.errors import PlausibilityWarning

    warnings.simplefilter("ignore", PlausibilityWarning)
    print(f"peak wheelset force over {args.distance:g} m at 350 km/h, ratio to feedthrough at the same dt")
    print("| dt [s] | feedthrough peak [kN] | jacobi / feedthrough | gauss-seidel / feedthrough | contact lost (jacobi, gauss-seidel) |")
    print("|---|---|---|---|---|")
    for dt in args.dt:
        peaks, lost = {}, {}
        for scheme in ("feedthrough", "jacobi", "gauss-seidel"):
            summary = api.simulate({"run": {"distance_m": args.distance, "dt_s": dt, "coupling": scheme}}).summary
            peaks[scheme] = summary["wheel_rail_force_max_N"]
            lost[scheme] = summary["contact_loss_first"] is not None
        base = peaks["feedthrough"]
        print(f"| {dt:g} | {base / 1e3:.1f} | {peaks['jacobi'] / base:.3f} | {peaks['gauss-seidel'] / base:.3f} | "
              f"{'yes' if lost['jacobi'] else 'no'}, {'yes' if lost['gauss-seidel'] else 'no'} |", flush=True)
    sys.stdout.flush()
    os._exit(0)  # pythonfmu FMUs ran in this process: skip the interpreter's exit (docs/api.md)


if __name__ == "__main__":
    main()
