"""Cost of one vehicle step, in process and through the FMU, pythonfmu and native.

In process: ``predict(dt)`` + ``commit(F)`` of the model. Through the FMU: ``doStep`` +
setReal of the wheelset forces + getReal of the wheelset displacements (the master's minimum
per step with direct feedthrough), through fmpy from this Python process, for the pythonfmu FMU
and the native C FMU (docs/native-fmus.md) of the same model, in the same run. Run from the
repository root:

    python benchmarks/vehicle_step.py
"""
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from fmu_vehicle import Car, Train, TrainParams  # noqa: E402
from orchestrator.fmus.instance import FmuInstance  # noqa: E402
from orchestrator.fmus.build import build_fmu  # noqa: E402
from orchestrator.fmus.native_build import build_native_fmu  # noqa: E402

DT = 1e-4


def per_step_us(step, n: int) -> float:
    for k in range(min(n, 200)):  # warm up (caches, factorisation)
        step(k)
    start = time.perf_counter()
    for k in range(n):
        step(k)
    return (time.perf_counter() - start) / n * 1e6


def in_process(model, n: int) -> float:
    F = model.static_loads.copy()

    def step(k):
        model.predict(DT)
        model.commit(F)

    return per_step_us(step, n)


def through_fmu(path: Path, n: int) -> float:
    inst = FmuInstance(path, path.stem)
    inst.initialize()
    inst.exit_initialization()
    count = inst.get_value("n_wheelsets")
    forces = [inst.get_value(f"wheelset[{i + 1}].static_load") for i in range(count)]
    set_forces = inst.real_setter([f"wheelset[{i + 1}].force" for i in range(count)])
    get_z = inst.real_getter([f"wheelset[{i + 1}].z" for i in range(count)])
    clock = {"k": 0}

    def step(_):
        inst.do_step(clock["k"] * DT, DT)
        clock["k"] += 1
        set_forces(forces)
        get_z()

    return per_step_us(step, n)


def main(n: int = 20000) -> None:
    with tempfile.TemporaryDirectory(prefix="vtim_bench_") as tmp:
        rows = []
        for label, name, options, model in (("car (10 DOF)", "car", {}, Car()),
                                            ("train, 3 cars (30 DOF)", "train", {"n_cars": 3}, Train(TrainParams(n_cars=3)))):
            python_fmu = build_fmu(name, Path(tmp) / name, **options)
            native_fmu = build_native_fmu(name, Path(tmp) / f"{name}-native", **options)
            rows.append((label, in_process(model, n), through_fmu(python_fmu, n), through_fmu(native_fmu, n)))
    print(f"vehicle step cost, dt = {DT} s, {n} steps (after warm-up)")
    print(f"{'model':<24}{'in process [us]':>17}{'pythonfmu [us]':>16}{'native [us]':>13}{'pythonfmu/native':>18}")
    for name, inproc, python, native in rows:
        print(f"{name:<24}{inproc:>17.1f}{python:>16.1f}{native:>13.1f}{python / native:>18.1f}")


if __name__ == "__main__":
    main()
    sys.stdout.flush()
    os._exit(0)  # pythonfmu FMUs with numpy can abort at interpreter exit (see tests/conftest.py)
