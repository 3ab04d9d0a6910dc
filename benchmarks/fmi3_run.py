"""`vtim run` of the default scenario on the native FMUs as FMI 2.0 and as FMI 3.0 (issue 24), in
the same benchmark: wall time of the stepping, µs per step, the ratio FMI 3.0 / FMI 2.0, and
whether the forces are the same bits; then the cost of each FMI call of a step through vtim's
importer (orchestrator/fmus/instance.py), FMI 2.0 beside FMI 3.0, on the native car in this
process (it holds no Python).

    python benchmarks/fmi3_run.py [--distance 1000] [--dt 1e-4] [--repeat 2] [--vehicle car]

Each run is its own `vtim run` process. The two versions run in turn, ``--repeat`` times each
(FMI 2.0, FMI 3.0, FMI 2.0, …), so that a change of the machine's load falls on both; the
fastest run of each is compared. The FMUs are built (or taken from the cache) before the first
timed run.
"""
from __future__ import annotations

import argparse
import os
import sys
import time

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


def per_call(calls: int = 20000, repeats: int = 5) -> None:
    """µs per doStep, per write of the four forces and per read of x, z and the 4 × 4 compliance
    of the native car, FMI 2.0 and FMI 3.0: the fastest of ``repeats`` loops of ``calls``."""
    from orchestrator.fmus.instance import FmuInstance
    from orchestrator.fmus.native_build import ensure_built_native
    from orchestrator.interface import wheelset_names

    cost = {}
    for fmi in (2, 3):
        inst = FmuInstance(ensure_built_native("car", fmi), f"car-fmi{fmi}")
        forces = wheelset_names("wheelset", 4, "force")
        inst.initialize(speed=350 / 3.6, x_start=0.0)
        inst.real_setter(forces)([7.0e4] * 4)
        inst.exit_initialization()
        step = inst.stepper(1e-4)
        write, force = inst.real_writer(forces)
        force[:] = 7.0e4
        read, _ = inst.real_reader(wheelset_names("wheelset", 4, "x") + wheelset_names("wheelset", 4, "z")
                                   + [f"wheelset[{i}].compliance[{k}]" for i in range(1, 5) for k in range(1, 5)])
        cost[fmi] = {}
        for label, call in (("doStep", lambda k: step(k * 1e-4)), ("set 4 forces", lambda k: write()),
                            ("get x, z, C (24)", lambda k: read())):
            best = np.inf
            for _ in range(repeats):
                started = time.perf_counter()
                for k in range(calls):
                    call(k)
                best = min(best, (time.perf_counter() - started) / calls * 1e6)
            cost[fmi][label] = best
        inst.free()
    print(f"\nper call through FmuInstance, native car, fastest of {repeats} x {calls:,} calls")
    print(f"{'call':<18}{'FMI 2.0 [us]':>13}{'FMI 3.0 [us]':>13}{'3.0/2.0':>9}")
    for label in cost[2]:
        print(f"{label:<18}{cost[2][label]:>13.2f}{cost[3][label]:>13.2f}{cost[3][label] / cost[2][label]:>9.2f}")


if __name__ == "__main__":
    main()
    per_call()
    sys.stdout.flush()
    os._exit(0)  # (fmpy's loaded libraries stay mapped: leave without the interpreter's exit handlers)
