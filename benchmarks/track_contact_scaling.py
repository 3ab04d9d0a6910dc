"""Cost of the track with contact (the FMU for generic masters) per step against the train's
length (issue 25): 1, 4 and 16 cars, with the banded interface (compliance_reach 3, the band
Newton) and, before it, every entry (reach n − 1, the dense Newton), in one run of this script.

    python benchmarks/track_contact_scaling.py [--cars 1 4 16] [--steps 600] [--warmup 200] [--instructions 300]

Each case is a child process that runs the pythonfmu slave (fmu_track/vtim_track_contact_slave.py)
in process as a fixed-step master drives it every step: one write of every input it has (the
wheelsets' x, z, vz, az and the vehicle's compliance entries, 1.5e-12·e^(−3|i−k|) m/N), doStep,
one read of the forces. The wheels ride at 350 km/h and move at 20 Hz (0.1 mm) on a perfect
rail, Δt = 0.1 ms, so the contact Newton iterates. The figure is the child's CPU time per step
over ``--steps`` steps after ``--warmup`` (the machine is shared: CPU time does not count the
time other processes hold the cores), its ratio to one car, and before / after.
``--instructions N`` also counts instructions per step under valgrind (the difference of runs
of 100 and 100 + N steps; below step 1000, where the track makes its periodic full step): a
figure that the machine's load does not change.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
DT, SPEED = 1e-4, 97.2  # s, m/s


def child(cars: int, reach: int, warmup: int, steps: int) -> dict:
    import numpy as np

    from fmu_track.vtim_track_contact_slave import VtimTrackContact
    from fmu_vehicle.model import Train
    from fmu_vehicle.parameters import TrainParams
    from orchestrator.coupling.driver import make_in_process_slave

    n = 4 * cars
    train = Train(TrainParams(n_cars=cars))
    x0 = train.wheelset_x(0.0)
    slave, names = make_in_process_slave(VtimTrackContact, {}, {"n_contacts": n, "compliance_reach": reach})
    vr = {name: var.value_reference for name, var in names.items()}
    entries = [(i, k) for i in range(n) for k in range(n) if f"wheelset[{i + 1}].compliance[{k + 1}]" in vr]
    compliance = np.array([1.5e-12 * np.exp(-3.0 * abs(i - k)) for i, k in entries])
    motion = [vr[f"wheelset[{i + 1}].{q}"] for q in ("x", "z", "vz", "az") for i in range(n)]
    inputs = motion + [vr[f"wheelset[{i + 1}].compliance[{k + 1}]"] for i, k in entries]
    forces = [vr[f"wheelset[{i + 1}].force"] for i in range(n)]
    slave.set_real([vr[f"wheelset[{i + 1}].{q}"] for q in ("x", "static_load") for i in range(n)],
                   np.concatenate([x0, train.static_loads]).tolist())
    slave.exit_initialization_mode()
    omega, phase = 2 * np.pi * 20, np.arange(n)

    def step(k: int) -> None:
        t = k * DT
        z = 1e-4 * np.sin(omega * t + phase)
        values = np.concatenate([x0 + SPEED * t, z, 1e-4 * omega * np.cos(omega * t + phase), -omega**2 * z,
                                 compliance])
        slave.set_real(inputs, values.tolist())
        if not slave.do_step(t, DT):
            raise RuntimeError(f"step {k} refused")
        slave.get_real(forces)

    for k in range(warmup):
        step(k)
    start = time.process_time()
    for k in range(warmup, warmup + steps):
        step(k)
    return {"cpu_us_per_step": 1e6 * (time.process_time() - start) / steps, "inputs": len(inputs),
            "kernels": slave.model.kernels}


def measure(cars: int, reach: int, warmup: int, steps: int, valgrind: bool = False) -> dict:
    env = {**os.environ, "PYTHONPATH": str(ROOT), "OPENBLAS_NUM_THREADS": "1"}
    if valgrind:  # one hash seed for every count: the interpreter's dict probes vary with it
        env["PYTHONHASHSEED"] = "0"
    prefix = ["valgrind", "--tool=cachegrind", "--cache-sim=no", "--cachegrind-out-file=/dev/null"] if valgrind else []
    proc = subprocess.run(prefix + [sys.executable, __file__, "--child", str(cars), str(reach), str(warmup), str(steps)],
                          cwd=ROOT, env=env, capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(f"{cars} cars, reach {reach} failed ({proc.returncode}): {proc.stderr.strip()[-800:]}")
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    if valgrind:  # "==pid== I   refs:      1,234,567"
        line = next(line for line in proc.stderr.splitlines() if "I   refs" in line or "I refs" in line)
        result["instructions"] = int(line.split(":")[-1].replace(",", ""))
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cars", type=int, nargs="+", default=[1, 4, 16])
    parser.add_argument("--steps", type=int, default=600)
    parser.add_argument("--warmup", type=int, default=200)
    parser.add_argument("--instructions", type=int, default=0, metavar="STEPS",
                        help="also count instructions per step under valgrind (minutes per case)")
    parser.add_argument("--child", nargs=4, type=int, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        print(json.dumps(child(*args.child)))
        sys.stdout.flush()
        os._exit(0)  # (numpy FMU code ran in this process: leave without exit handlers, docs/fmus.md)
    if args.warmup + args.steps >= 1000 or 100 + args.instructions >= 1000:
        raise SystemExit("--warmup + --steps and 100 + --instructions must stay below 1000 (the track's periodic "
                         "full step)")
    cases = {(cars, kind): (3 if kind == "banded" else 4 * cars - 1) for cars in args.cars for kind in ("full", "banded")}
    results = {case: measure(case[0], reach, args.warmup, args.steps) for case, reach in cases.items()}
    first = args.cars[0]
    print(f"track with contact: CPU µs per step ({args.steps} steps after {args.warmup}; inputs written every step)")
    print(f"{'cars':>4} {'ws':>3} | {'full (reach n-1)':>16} {'inputs':>6} {'x 1 car':>7} | "
          f"{'banded (reach 3)':>16} {'inputs':>6} {'x 1 car':>7} | {'full/banded':>11}")
    for cars in args.cars:
        full, band = results[cars, "full"], results[cars, "banded"]
        print(f"{cars:>4} {4 * cars:>3} | {full['cpu_us_per_step']:>16.0f} {full['inputs']:>6} "
              f"{full['cpu_us_per_step'] / results[first, 'full']['cpu_us_per_step']:>7.2f} | "
              f"{band['cpu_us_per_step']:>16.0f} {band['inputs']:>6} "
              f"{band['cpu_us_per_step'] / results[first, 'banded']['cpu_us_per_step']:>7.2f} | "
              f"{full['cpu_us_per_step'] / band['cpu_us_per_step']:>11.2f}")
    print(f"(contact kernels: {results[first, 'banded']['kernels']})")
    if args.instructions:
        print(f"\ninstructions per step (valgrind, {args.instructions} steps beyond 100)")
        counts = {}
        for (cars, kind), reach in cases.items():
            short = measure(cars, reach, 0, 100, valgrind=True)["instructions"]
            long = measure(cars, reach, 0, 100 + args.instructions, valgrind=True)["instructions"]
            counts[cars, kind] = (long - short) / args.instructions
        for cars in args.cars:
            full, band = counts[cars, "full"], counts[cars, "banded"]
            print(f"{cars:>4} cars: full {full:>12,.0f} ({full / counts[first, 'full']:.2f} x 1 car), banded "
                  f"{band:>12,.0f} ({band / counts[first, 'banded']:.2f} x 1 car), full/banded {full / band:.2f}",
                  flush=True)


if __name__ == "__main__":
    main()
