"""Cost of the track with contact (the FMU for generic masters) per step against the train's
length (issue 25): 1, 4 and 16 cars, with the banded interface (compliance_reach 3, the band
Newton) and, before it, every entry (reach n − 1, the dense Newton), in one run of this script.

    python benchmarks/track_contact_scaling.py [--cars 1 4 16] [--steps 600] [--warmup 200] [--native]
                                               [--instructions 300]

Each case is a child process that runs the pythonfmu slave (fmu_track/vtim_track_contact_slave.py)
in process, and with ``--native`` also the native twin's FMU through fmpy, as a fixed-step
master drives it every step: one write of every input it has (the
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


class _Slave:
    """The pythonfmu slave in process, written and read as a master does through FMI."""

    def __init__(self, n: int, reach: int):
        from fmu_track.vtim_track_contact_slave import VtimTrackContact
        from orchestrator.coupling.driver import make_in_process_slave

        self.slave, names = make_in_process_slave(VtimTrackContact, {}, {"n_contacts": n, "compliance_reach": reach})
        self.vr = {name: var.value_reference for name, var in names.items()}
        self.kernels = lambda: self.slave.model.kernels

    def setter(self, names):
        vrs = [self.vr[name] for name in names]
        return lambda values: self.slave.set_real(vrs, values.tolist())

    def getter(self, names):
        vrs = [self.vr[name] for name in names]
        return lambda: self.slave.get_real(vrs)

    def exit_initialization(self):
        self.slave.exit_initialization_mode()

    def do_step(self, t, dt):
        return self.slave.do_step(t, dt)


class _Native:
    """The native twin (FMI 2.0, C) through fmpy."""

    def __init__(self, n: int, reach: int):
        from orchestrator.fmus.instance import FmuInstance
        from orchestrator.fmus.native_build import ensure_built_native

        self.fmu = FmuInstance(ensure_built_native("track-contact", n_contacts=n, compliance_reach=reach), "native")
        self.fmu.initialize()
        self.vr = {v.name: v.valueReference for v in self.fmu.model_description.modelVariables}
        self.setter, self.getter = self.fmu.real_setter, self.fmu.real_getter
        self.kernels = lambda: "native C"

    def exit_initialization(self):
        self.fmu.exit_initialization()

    def do_step(self, t, dt):
        return self.fmu.do_step(t, dt)


def child(native: int, cars: int, reach: int, warmup: int, steps: int) -> dict:
    import numpy as np

    from fmu_vehicle.model import Train
    from fmu_vehicle.parameters import TrainParams

    n = 4 * cars
    train = Train(TrainParams(n_cars=cars))
    x0 = train.wheelset_x(0.0)
    fmu = (_Native if native else _Slave)(n, reach)
    entries = [(i, k) for i in range(n) for k in range(n) if f"wheelset[{i + 1}].compliance[{k + 1}]" in fmu.vr]
    compliance = np.array([1.5e-12 * np.exp(-3.0 * abs(i - k)) for i, k in entries])
    inputs = [f"wheelset[{i + 1}].{q}" for q in ("x", "z", "vz", "az") for i in range(n)]
    inputs += [f"wheelset[{i + 1}].compliance[{k + 1}]" for i, k in entries]
    write, read = fmu.setter(inputs), fmu.getter([f"wheelset[{i + 1}].force" for i in range(n)])
    fmu.setter([f"wheelset[{i + 1}].{q}" for q in ("x", "static_load") for i in range(n)])(
        np.concatenate([x0, train.static_loads]))
    fmu.exit_initialization()
    omega, phase = 2 * np.pi * 20, np.arange(n)

    def step(k: int) -> None:
        t = k * DT
        z = 1e-4 * np.sin(omega * t + phase)
        write(np.concatenate([x0 + SPEED * t, z, 1e-4 * omega * np.cos(omega * t + phase), -omega**2 * z, compliance]))
        if not fmu.do_step(t, DT):
            raise RuntimeError(f"step {k} refused")
        read()

    for k in range(warmup):
        step(k)
    start = time.process_time()
    for k in range(warmup, warmup + steps):
        step(k)
    return {"cpu_us_per_step": 1e6 * (time.process_time() - start) / steps, "inputs": len(inputs),
            "kernels": fmu.kernels()}


def measure(native: bool, cars: int, reach: int, warmup: int, steps: int, valgrind: bool = False) -> dict:
    env = {**os.environ, "PYTHONPATH": str(ROOT), "OPENBLAS_NUM_THREADS": "1"}
    if valgrind:  # one hash seed for every count: the interpreter's dict probes vary with it
        env["PYTHONHASHSEED"] = "0"
    prefix = ["valgrind", "--tool=cachegrind", "--cache-sim=no", "--cachegrind-out-file=/dev/null"] if valgrind else []
    case = [str(int(native)), str(cars), str(reach), str(warmup), str(steps)]
    proc = subprocess.run(prefix + [sys.executable, __file__, "--child", *case], cwd=ROOT, env=env,
                          capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(f"{cars} cars, reach {reach} failed ({proc.returncode}): {proc.stderr.strip()[-800:]}")
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    if valgrind:  # "==pid== I   refs:      1,234,567"
        line = next(line for line in proc.stderr.splitlines() if "I   refs" in line or "I refs" in line)
        result["instructions"] = int(line.split(":")[-1].replace(",", ""))
    return result


def _table(title: str, cars_list: list[int], figure) -> None:
    """One line per train length: full (reach n − 1) and banded (reach 3), each with its ratio
    to the first length, and full / banded; ``figure(cars, kind)`` -> (value, inputs)."""
    first = cars_list[0]
    print(title)
    print(f"{'cars':>4} {'ws':>3} | {'full (reach n-1)':>16} {'inputs':>6} {'x 1 car':>7} | "
          f"{'banded (reach 3)':>16} {'inputs':>6} {'x 1 car':>7} | {'full/banded':>11}")
    for cars in cars_list:
        (full, n_full), (band, n_band) = figure(cars, "full"), figure(cars, "banded")
        print(f"{cars:>4} {4 * cars:>3} | {full:>16,.0f} {n_full:>6} {full / figure(first, 'full')[0]:>7.2f} | "
              f"{band:>16,.0f} {n_band:>6} {band / figure(first, 'banded')[0]:>7.2f} | {full / band:>11.2f}",
              flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cars", type=int, nargs="+", default=[1, 4, 16])
    parser.add_argument("--steps", type=int, default=600)
    parser.add_argument("--warmup", type=int, default=200)
    parser.add_argument("--native", action="store_true", help="also the native twin (C, through fmpy)")
    parser.add_argument("--instructions", type=int, default=0, metavar="STEPS",
                        help="also count instructions per step under valgrind (minutes per case)")
    parser.add_argument("--child", nargs=5, type=int, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.child:
        print(json.dumps(child(*args.child)))
        sys.stdout.flush()
        os._exit(0)  # (numpy FMU code ran in this process: leave without exit handlers, docs/fmus.md)
    if args.warmup + args.steps >= 1000 or 100 + args.instructions >= 1000:
        raise SystemExit("--warmup + --steps and 100 + --instructions must stay below 1000 (the track's periodic "
                         "full step)")
    reach = {(cars, kind): (3 if kind == "banded" else 4 * cars - 1)
             for cars in args.cars for kind in ("full", "banded")}
    for native in (False, True) if args.native else (False,):
        name = "native twin (fmpy)" if native else "pythonfmu slave (in process)"
        results = {case: measure(native, case[0], r, args.warmup, args.steps) for case, r in reach.items()}
        _table(f"\ntrack with contact, {name}: CPU µs per step ({args.steps} steps after {args.warmup}; every input "
               f"written every step; kernels: {results[args.cars[0], 'banded']['kernels']})", args.cars,
               lambda cars, kind: (results[cars, kind]["cpu_us_per_step"], results[cars, kind]["inputs"]))
        if args.instructions:
            counts = {}
            for case, r in reach.items():
                short = measure(native, case[0], r, 0, 100, valgrind=True)
                long = measure(native, case[0], r, 0, 100 + args.instructions, valgrind=True)
                counts[case] = ((long["instructions"] - short["instructions"]) / args.instructions, long["inputs"])
            _table(f"\ntrack with contact, {name}: instructions per step (valgrind, {args.instructions} steps "
                   "beyond 100)", args.cars, lambda cars, kind: counts[cars, kind])


if __name__ == "__main__":
    main()
