"""Cost of one slab-track step, in process and through the FMU.

Four loads of P0 (the paper car's wheelsets) move at 350 km/h, dt = 1e-4 s. In process: the
direct-feedthrough split ``predict(x, dt)`` + ``contact_response(F)`` + ``commit(F)``. Through
the FMU: setReal of the contact positions, ``doStep``, setReal of the forces, getReal of the
four rail displacements (the master's minimum per step with direct feedthrough). The runs
cross several window shifts. For the default P-STE slab track with the default integrator
(generalised-α, ρ∞ = 0.8) and with the paper's Newmark (ρ∞ = 1), and the continuous-slab model,
each on the compiled kernels and on the plain numpy path (``VTIM_KERNELS``, fmu_track/kernels.py).
Run from the repository root:

    python benchmarks/track_step.py
"""
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from fmu_track.model import SlabTrack  # noqa: E402
from fmu_track.kernels import KERNELS_ENV, available  # noqa: E402
from fmu_track.newmark import bandwidth  # noqa: E402
from fmu_track.parameters import MeshParams, TrackParams  # noqa: E402
from orchestrator.fmus.instance import FmuInstance  # noqa: E402
from orchestrator.fmus.build import build_fmu  # noqa: E402

DT = 1e-4
SPEED = 350 / 3.6
P0 = (31994 / 4 + 3333 / 2 + 1650) * 9.81  # paper car's static wheelset load
X_START = 100.0 + np.array([0.0, -2.5, -17.5, -20.0])
WARM_UP = 200
BUDGET_US = 35.0  # issue 16: the compiled in-process track step


def per_step_us(step, n: int) -> float:
    """Per-step time: the 10th percentile of n steps timed one by one (µs). On a shared machine
    most steps are slowed by other processes now and then; the lower decile is the cost of an
    undisturbed step (window shifts, one step in ~300, cost 0.1 µs a step spread out)."""
    for k in range(WARM_UP):  # caches, the stepper's factorisation and K_eff⁻¹ rows
        step(k)
    clock, times = time.perf_counter_ns, np.empty(n)
    for k in range(WARM_UP, WARM_UP + n):
        start = clock()
        step(k)
        times[k - WARM_UP] = clock() - start
    return float(np.percentile(times, 10)) / 1e3

def in_process(track: TrackParams, mesh: MeshParams, n: int) -> tuple[float, int, int]:
    model = SlabTrack(X_START, track, mesh)
    assert model.kernels == os.environ[KERNELS_ENV]
    F = np.full(4, P0)
    model.static(F)
    kd = model.stepper(DT).solver.kd  # half-bandwidth of K_eff, as factorised
    assert kd == bandwidth(model.fem.K + model.fem.M + model.fem.C)

    def step(k):
        model.predict(X_START + SPEED * DT * (k + 1), DT)
        model.contact_response(F)
        model.commit(F)

    us = per_step_us(step, n)
    assert model.shifts > 0
    return us, model.n_dof, kd


def through_fmu(path: Path, track: TrackParams, mesh: MeshParams, n: int) -> float:
    inst = FmuInstance(path, f"bench-{'continuous' if track.continuous_slab else 'pste'}-{mesh.rho_infinity:g}")
    try:
        inst.initialize(continuous_slab=track.continuous_slab, rho_infinity=mesh.rho_infinity)
        set_x = inst.real_setter([f"contact[{j + 1}].x" for j in range(4)])
        set_F = inst.real_setter([f"contact[{j + 1}].force" for j in range(4)])
        get_z = inst.real_getter([f"contact[{j + 1}].z" for j in range(4)])
        F = np.full(4, P0)
        set_x(X_START)
        set_F(F)  # static start
        inst.exit_initialization()

        def step(k):
            set_x(X_START + SPEED * DT * (k + 1))
            if not inst.do_step(k * DT, DT):
                raise RuntimeError(f"doStep {k} discarded: {inst.errors()[-1:]}")
            set_F(F)
            get_z()

        us = per_step_us(step, n)
        assert inst.get_value("window_start") > 52.0  # the window shifted
        return us
    finally:
        inst.free()


def main(n: int = 6000) -> None:
    cases = [("slab track, P-STE (default: generalised-α, ρ∞ = 0.8)", TrackParams(), MeshParams()),
             ("slab track, P-STE, the paper's Newmark (ρ∞ = 1)", TrackParams(), MeshParams(rho_infinity=1.0)),
             ("continuous slab", TrackParams(continuous_slab=True), MeshParams())]
    paths = ["compiled", "numpy"] if available() else ["numpy"]
    rows = []
    with tempfile.TemporaryDirectory(prefix="vtim_bench_") as tmp:
        fmu = build_fmu("track", Path(tmp) / "track")  # n_contacts = 4
        for name, track, mesh in cases:
            row = {}
            for path in paths:  # read by SlabTrack, also inside the FMU (it shares this interpreter)
                os.environ[KERNELS_ENV] = path
                inproc, n_dof, kd = in_process(track, mesh, n)
                row[path] = (inproc, through_fmu(fmu, track, mesh, n))
            rows.append((name, n_dof, kd, row))
    print(f"track step cost: 4 moving loads at 350 km/h, dt = {DT} s; per step the 10th percentile of {n} steps "
          f"timed one by one after {WARM_UP} warm-up steps")
    for name, n_dof, kd, row in rows:
        print(f"\n{name}")
        print(f"  window: {n_dof} DOF, half-bandwidth {kd}")
        print("  kernels    in process (predict + contact_response + commit)   through the FMU (set x, doStep, set F, get z)")
        for path, (inproc, fmu_us) in row.items():
            print(f"  {path:9s}  {inproc:8.1f} us/step{'':36s}{fmu_us:8.1f} us/step")
        if len(row) == 2:
            (c_in, c_fmu), (p_in, p_fmu) = row["compiled"], row["numpy"]
            print(f"  numpy / compiled: in process {p_in / c_in:.2f}x, through the FMU {p_fmu / c_fmu:.2f}x; "
                  f"compiled in process against the {BUDGET_US:.0f} us goal: {c_in / BUDGET_US:.2f}x")


if __name__ == "__main__":
    main()
    sys.stdout.flush()
    os._exit(0)  # pythonfmu FMUs with numpy can abort at interpreter exit (see tests/conftest.py)
