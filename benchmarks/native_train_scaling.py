"""Cost of the native train FMU's doStep against its length (issue 25: linear cost): the native
train of 1, 2, 4, 8 and 16 cars (uncoupled, then with couplers; compliance_reach 3), stepped through fmpy with
the forces set and the wheelset outputs read each step, as a master does. It prints CPU µs per
step, µs per wheelset-step, and each size's ratio to one car, all measured in this process.

    python benchmarks/native_train_scaling.py [--cars 1 2 4 8 16] [--steps 4000]

Linear cost shows as a ratio close to the number of cars (16 cars: about 16 x one car), and
µs per wheelset-step about constant; dense operators would give a ratio near cars². Couplers
join every car to every other one through the step operators (their entries decay from car to
car but stay above 1e-20 of a row's largest over many cars), so the coupled train costs more.
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from orchestrator.fmus.instance import FmuInstance
from orchestrator.fmus.native_build import ensure_built_native

DT = 1e-4  # s


def per_step_us(cars: int, steps: int, coupled: bool) -> float:
    """CPU µs per doStep (with the forces set and z, vz and the compliance read each step)."""
    n = 4 * cars
    with FmuInstance(ensure_built_native("train", n_cars=cars, compliance_reach=3), f"train{cars}") as inst:
        inst.initialize(**({"coupler_k": 2.0e5, "coupler_c": 2.0e4} if coupled else {}))
        inst.exit_initialization()
        forces = [f"wheelset[{i}].force" for i in range(1, n + 1)]
        outputs = ([f"wheelset[{i}].z" for i in range(1, n + 1)] + [f"wheelset[{i}].vz" for i in range(1, n + 1)]
                   + [f"wheelset[{i}].compliance[{i}]" for i in range(1, n + 1)])
        write, read = inst.real_setter(forces), inst.real_getter(outputs)
        load = 1.0e5 * (1.0 + 0.05 * np.sin(np.arange(n)))
        for k in range(200):  # warm-up: the step operators are built at the first step
            inst.do_step(k * DT, DT)
            write(load)
            read()
        start = time.process_time()
        for k in range(200, 200 + steps):
            inst.do_step(k * DT, DT)
            write(load * (1.0 + 0.01 * np.sin(0.01 * k)))
            read()
        return (time.process_time() - start) / steps * 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cars", type=int, nargs="+", default=[1, 2, 4, 8, 16])
    parser.add_argument("--steps", type=int, default=4000)
    args = parser.parse_args()
    first = args.cars[0]
    print(f"native train doStep, {args.steps} steps after 200 of warm-up (CPU time of this process)")
    for coupled in (False, True):
        results = {cars: per_step_us(cars, args.steps, coupled) for cars in args.cars}
        print("coupled (coupler_k 2e5 N/m, coupler_c 2e4 N s/m)" if coupled else "uncoupled cars")
        print(f"{'cars':>4} {'ws':>3} {'us/step':>9} {'us/ws-step':>10} {'x ' + str(first) + ' car':>8}")
        for cars, us in results.items():
            print(f"{cars:>4} {4 * cars:>3} {us:>9.1f} {us / (4 * cars):>10.2f} {us / results[first]:>8.2f}")


if __name__ == "__main__":
    main()
