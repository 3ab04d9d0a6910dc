"""Compiled stepping kernels (fmu_track/_kernels.c) against the plain numpy/scipy path and
against an independent sparse direct solve.

The two paths compute the same formulas in another order (the compiled banded solve works on a
unit-diagonal factor, with FMA where the processor has it; the history product sums over
symmetric upper bands), so they agree
to round-off, not bit for bit; each is deterministic (co-simulation == monolithic bit for bit
is checked per path by tests/test_master.py).
"""
import json
import os
import subprocess
import sys

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from fmu_track import kernels
from fmu_track.model import SlabTrack
from fmu_track.newmark import GeneralizedAlphaStepper, NewmarkStepper, generalized_alpha
from fmu_track.parameters import MeshParams, TrackParams, WindowParams
from test_track import CAR_OFFSETS, P0, SPEED

DT = 1e-4
needs_compiled = pytest.mark.skipif(not kernels.available(), reason="fmu_track._kernels not built (no C compiler)")
# buffer_length 23 m: the first window shift comes ~155 steps after the start
WINDOW = WindowParams(buffer_length=23.0)
VARIANTS = {
    "P-STE, generalised-α": (TrackParams(), MeshParams()),
    "P-STE, Newmark": (TrackParams(), MeshParams(rho_infinity=1.0)),
    "continuous slab, generalised-α": (TrackParams(continuous_slab=True), MeshParams()),
    "continuous slab, Newmark": (TrackParams(continuous_slab=True), MeshParams(rho_infinity=1.0)),
    "rigid slab, generalised-α": (TrackParams(rigid_slab=True), MeshParams()),
    "rigid slab, Newmark": (TrackParams(rigid_slab=True), MeshParams(rho_infinity=1.0)),
}


def _run(kernel: str, track: TrackParams, mesh: MeshParams, steps: int):
    """Four moving loads with varying forces, split as the co-simulation does it."""
    x0 = 100.0 + CAR_OFFSETS
    model = SlabTrack(x0, track, mesh, WINDOW, kernels=kernel)
    assert model.kernels == kernel
    model.static(np.full(4, P0))
    z, rates = [], []
    for k in range(steps):
        F = P0 * (1 + 0.2 * np.sin(0.05 * k + np.arange(4)))
        model.predict(x0 + SPEED * DT * (k + 1), DT)
        response = model.contact_response(F)
        z.append(response["z"])
        rates.append((response["vz"], response["az"]))
        model.commit(F)
    return model, np.array(z), np.array(rates)


@needs_compiled
@pytest.mark.parametrize("variant", list(VARIANTS))
def test_compiled_steps_agree_with_numpy_to_round_off(variant):
    track, mesh = VARIANTS[variant]
    # 1100 steps: past a window shift and past Newmark's full step every 1000 (both branches)
    plain, z_plain, rates_plain = _run("numpy", track, mesh, 1100)
    compiled, z_compiled, rates_compiled = _run("compiled", track, mesh, 1100)
    assert plain.shifts >= 1 and plain.shifts == compiled.shifts
    # achieved ≈ 1e-13 on z, up to ≈ 3e-10 on a (the solve's round-off times K_eff's condition)
    assert np.max(np.abs(z_compiled - z_plain)) <= 1e-11 * np.max(np.abs(z_plain))
    for j, (name, tol) in enumerate((("vz", 1e-9), ("az", 1e-8))):  # the rail's rates at the contacts too
        ref = rates_plain[:, j]
        assert np.max(np.abs(rates_compiled[:, j] - ref)) <= tol * np.max(np.abs(ref)), name
    for name, tol in (("u", 1e-10), ("v", 1e-9), ("a", 1e-8)):
        ref = getattr(plain, name)
        assert np.max(np.abs(getattr(compiled, name) - ref)) <= tol * np.max(np.abs(ref)), name


_FMA_CHILD = r"""
import json, sys
import numpy as np
sys.path.insert(0, sys.argv[1])
from test_kernels import VARIANTS, _run
z = {kernel: _run(kernel, *VARIANTS["P-STE, generalised-α"], 300)[1].tolist() for kernel in ("compiled", "numpy")}
print(json.dumps(z))
"""


@needs_compiled
def test_banded_solve_with_and_without_fma_agree_with_numpy_to_round_off():
    """The solve's two builds (fused multiply-adds column by column where the processor has FMA;
    the plain one, also chosen by VTIM_FMA=0) each agree with numpy's to round-off."""
    runs = {}
    for fma in ("0", "1"):
        done = subprocess.run([sys.executable, "-c", _FMA_CHILD, os.path.dirname(__file__)], capture_output=True,
                              text=True, env={**os.environ, "VTIM_FMA": fma}, timeout=300)
        assert done.returncode == 0, done.stderr
        runs[fma] = {kernel: np.array(z) for kernel, z in json.loads(done.stdout).items()}
    reference = runs["0"]["numpy"]
    np.testing.assert_array_equal(runs["1"]["numpy"], reference)  # (numpy's path is not affected)
    for fma, z in runs.items():
        assert np.max(np.abs(z["compiled"] - reference)) <= 1e-11 * np.max(np.abs(reference)), fma  # achieved ≈ 1e-13
    cpu = open("/proc/cpuinfo").read().split() if os.path.exists("/proc/cpuinfo") else []
    if "fma" in cpu:  # both builds ran: they round differently (≈ 3e-14 of the peak here)
        assert not np.array_equal(runs["0"]["compiled"], runs["1"]["compiled"])


def _matrices(n=60, seed=1, kd=3):
    """Symmetric positive definite banded M, C, K (half-bandwidth kd) of a random chain."""
    rng = np.random.default_rng(seed)
    def spd(scale):
        A = (sp.diags([rng.uniform(1, 2, n - k) for k in range(1, kd + 1)], list(range(1, kd + 1)), shape=(n, n))
             if kd else sp.csr_matrix((n, n)))
        return (A + A.T + sp.diags(np.full(n, 4.0 * kd + 10.0))) * scale
    return spd(1.0), spd(30.0), spd(1e6)


@needs_compiled
@pytest.mark.parametrize("n, kd", [(1, 0), (5, 3), (21, 11), (22, 11), (40, 11), (45, 9), (13, 5)])
def test_compiled_banded_solve_of_any_size_agrees_with_a_sparse_direct_solve(n, kd):
    """Sizes around the FMA build's blocks of kd rows (n < 2 kd: all in memory; else blocks
    and the rows left over) and a diagonal system (kd = 0), for both integrators."""
    M, C, K = (A.tolil() for A in _matrices(n, seed=n, kd=kd))
    rng = np.random.default_rng(3)
    Y = rng.standard_normal(3 * n)
    stepper = NewmarkStepper(M.tocsr(), C.tocsr(), K.tocsr(), 1e-3, kernels="compiled")
    assert stepper.compiled is not None and stepper.compiled.struct.kd == kd
    K_eff = K + stepper.a0 * M + stepper.a1 * C
    ref = spla.spsolve(K_eff.tocsc(), sp.hstack([-K, stepper.a2 * M + C, M]) @ Y)
    d = stepper.free_increment(Y)
    assert np.max(np.abs(d - ref)) <= 1e-12 * np.max(np.abs(ref))  # achieved ≈ 1e-16


@needs_compiled
@pytest.mark.parametrize("scheme", ["newmark", "generalised-alpha"])
def test_compiled_free_increment_solves_the_stepping_equation(scheme):
    """d against scipy's sparse direct solve of K_eff d = B Y + r f_n (− K_eff⁻¹ f₀)."""
    M, C, K = _matrices()
    n, dt = M.shape[0], 1e-3
    rng = np.random.default_rng(2)
    Y = rng.standard_normal(3 * n)
    dofs, values = np.array([3, 7, 7, 40]), rng.standard_normal(4)
    if scheme == "newmark":
        stepper = NewmarkStepper(M, C, K, dt, kernels="compiled")
        K_eff = K + stepper.a0 * M + stepper.a1 * C
        B = sp.hstack([-K, stepper.a2 * M + C, M])
        d = stepper.free_increment(Y)
        sub = rng.standard_normal(n)
        B_eq = sp.hstack([stepper.a2 * M + 2 * C, 2 * M])
        d_eq = stepper.free_increment(Y, load_response=sub)
        ref_eq = spla.spsolve(K_eff.tocsc(), B_eq @ Y[n:]) - sub
        assert np.max(np.abs(d_eq - ref_eq)) <= 1e-12 * np.max(np.abs(ref_eq))
        rhs = B @ Y
    else:
        stepper = GeneralizedAlphaStepper(M, C, K, dt, 0.8, kernels="compiled")
        rhs = stepper._B @ Y
        np.add.at(rhs, dofs, stepper.previous_load_factor * values)
        d = stepper.free_increment(Y, dofs, values)
        p = generalized_alpha(0.8)
        beta, gamma = p["beta"], p["gamma"]
        s = (1 - p["alpha_m"]) / (1 - p["alpha_f"])
        K_eff = K + s / (beta * dt**2) * M + gamma / (beta * dt) * C
    ref = spla.spsolve(K_eff.tocsc(), rhs)
    assert np.max(np.abs(d - ref)) <= 1e-12 * np.max(np.abs(ref))  # achieved ≈ 1e-15
    # advance: Newmark's update of (u, v, a) with the scheme's β, γ
    Y1 = stepper.advance(Y, d)
    G = stepper.free_from_contacts
    ref1 = (G @ np.vstack([Y.reshape(3, n), d])).ravel()
    assert np.max(np.abs(Y1 - ref1)) <= 1e-14 * np.max(np.abs(ref1))


def test_kernel_choice_is_checked(monkeypatch):
    monkeypatch.setenv(kernels.KERNELS_ENV, "fast")
    with pytest.raises(ValueError, match="VTIM_KERNELS = 'fast' is not allowed: must be one of auto, compiled, numpy"):
        kernels.choose()
    with pytest.raises(ValueError, match="kernels = 'C' is not allowed"):
        kernels.choose("C")
    monkeypatch.setenv(kernels.KERNELS_ENV, "numpy")
    assert SlabTrack(100.0 + CAR_OFFSETS).kernels == "numpy"
    monkeypatch.setattr(kernels, "_lib", None)
    assert kernels.choose("auto") == "numpy"
    with pytest.raises(ValueError, match="'compiled' is not possible"):
        kernels.choose("compiled")


_CHILD = r"""
import json, os, sys
import numpy as np
from orchestrator.fmus.instance import FmuInstance  # the master imports no fmu_track: the FMU's own copy runs
assert "fmu_track" not in sys.modules
P0, DT, SPEED = 80e3, 1e-4, 350 / 3.6
x0 = 100.0 + np.array([0.0, -2.5, -17.5, -20.0])
out = {}
for kernel in sys.argv[2:]:
    os.environ["VTIM_KERNELS"] = kernel
    inst = FmuInstance(sys.argv[1], f"track-{kernel}")
    inst.initialize()
    set_x = inst.real_setter([f"contact[{j + 1}].x" for j in range(4)])
    set_F = inst.real_setter([f"contact[{j + 1}].force" for j in range(4)])
    get_z = inst.real_getter([f"contact[{j + 1}].z" for j in range(4)])
    set_x(x0); set_F(np.full(4, P0))
    inst.exit_initialization()
    z = []
    for k in range(50):
        set_x(x0 + SPEED * DT * (k + 1))
        assert inst.do_step(k * DT, DT)
        set_F(np.full(4, P0) * (1 + 0.1 * k / 50))
        z.append(list(get_z()))
    out[kernel] = {"log": [r.message for r in inst.log if "kernels" in r.message], "z": z}
    inst.free()
print(json.dumps(out))
sys.stdout.flush()
os._exit(0)
"""


@needs_compiled
def test_built_fmu_runs_with_the_compiled_kernels_and_says_so(build):
    """The FMU carries the compiled library; in a master that has not imported fmu_track it
    loads its own copy, logs the path it takes, and agrees with the numpy path to round-off."""
    done = subprocess.run([sys.executable, "-c", _CHILD, str(build("track")), "compiled", "numpy"],
                          capture_output=True, text=True, timeout=120, env={**os.environ, "PYTHONPATH": ""},
                          cwd="/")
    assert done.returncode == 0, done.stderr
    out = json.loads(done.stdout.strip().splitlines()[-1])
    assert out["compiled"]["log"] == ["track stepping kernels: compiled"]
    assert out["numpy"]["log"] == ["track stepping kernels: numpy"]
    z_c, z_n = np.array(out["compiled"]["z"]), np.array(out["numpy"]["z"])
    assert np.max(np.abs(z_c - z_n)) <= 1e-11 * np.max(np.abs(z_n))  # round-off, as in process


@needs_compiled
@pytest.mark.parametrize("lift", [0.0, 1e-3])
def test_compiled_contact_newton_agrees_with_numpy_and_solves_hertz(lift):
    """The compiled Newton against the numpy one (same iteration: round-off) and against the
    equation it solves, F = Hertz(δ(F)); ``lift`` takes wheel 2 off the rail (F = 0 there)."""
    from fmu_track.contact import Hertz, solve_contact

    hertz = Hertz()
    rng = np.random.default_rng(3)
    n = 4
    A = rng.uniform(0.1, 0.3, (n, n)) * 1e-9
    coupling = -(A @ A.T * 1e9 + np.diag(np.full(n, 2e-9)))  # negative definite, m/N
    guess = np.full(n, 1.1e5)
    gap = hertz.compression(guess) + rng.uniform(-2e-5, 2e-5, n)
    gap[1] -= lift
    F_c, it_c = solve_contact(hertz, gap, coupling, guess, kernels="compiled")
    F_n, it_n = solve_contact(hertz, gap, coupling, guess, kernels="numpy")
    assert it_c == it_n
    assert np.max(np.abs(F_c - F_n)) <= 1e-12 * np.max(np.abs(F_n))  # achieved ≈ 1e-16
    delta = gap + coupling @ (F_c - guess)
    assert np.max(np.abs(F_c - hertz.force(delta))) <= 1e-8 * np.max(F_c)  # tol = 1e-9 of the force
    assert (F_c[1] == 0.0) == (lift > 0)


@needs_compiled
def test_compiled_contact_step_is_the_gap_and_the_solve_in_numpy():
    """contact_step (the gap, the coupling and the extrapolated start in C, then the solve) gives
    the numbers of those steps in numpy followed by the compiled solve, bit for bit: both the
    schemes and the monolithic loop rely on it."""
    from fmu_track.contact import Hertz, contact_step, contact_work, solve_contact

    hertz = Hertz()
    rng = np.random.default_rng(5)
    n = 4
    A = rng.uniform(0.1, 0.3, (n, n)) * 1e-9
    rail_C = A @ A.T * 1e9 + np.diag(np.full(n, 2e-9))
    wheel_C = -np.diag(rng.uniform(1e-9, 2e-9, n))
    force, before = np.full(n, 1.1e5) + rng.uniform(-1e4, 1e4, n), np.full(n, 1.1e5)
    before[2] = 3e5  # (a negative extrapolated start: clipped to 0)
    wheel_z, rail_z, r = (rng.uniform(-1e-3, 1e-3, n) for _ in range(3))
    offset = hertz.compression(force) + rail_z + r - wheel_z + rng.uniform(-2e-5, 2e-5, n)
    F, iterations = contact_step(hertz, wheel_z, offset, rail_z, r, wheel_C, rail_C, force, before, 1e-9, 30,
                                 contact_work(n))
    start = np.maximum(2.0 * force - before, 0.0)
    ref, ref_iterations = solve_contact(hertz, wheel_z + offset - rail_z - r, wheel_C - rail_C, force, 1e-9, 30, start,
                                        kernels="compiled")
    np.testing.assert_array_equal(F, ref)
    assert iterations == ref_iterations and start[2] == 0.0 and F.min() > 0


@needs_compiled
def test_compiled_contact_step_on_banded_compliances_is_the_dense_one():
    """contact_step with banded compliances (a train's wheelsets, n × (2b + 1), the band LU of
    contact_core.h) against the same step on the dense matrices that band fills
    (dense_from_band): the same gap, the same extrapolated start max(2 F − F_before, 0), so the
    same iterations and forces to round-off (1e-12 of the force; elimination orders differ)."""
    from fmu_track.contact import Hertz, contact_step, contact_work, dense_from_band

    hertz = Hertz()
    rng = np.random.default_rng(7)
    n, b = 8, 1
    rail_band = np.zeros((n, 2 * b + 1))
    rail_band[:, b] = rng.uniform(1.5e-9, 2.5e-9, n)
    rail_band[1:, 0] = rail_band[:-1, 2] = rng.uniform(1e-10, 3e-10, n - 1)  # symmetric
    wheel_band = np.zeros((n, 2 * b + 1))
    wheel_band[:, b] = -rng.uniform(1e-9, 2e-9, n)
    force, before = np.full(n, 1.1e5) + rng.uniform(-1e4, 1e4, n), np.full(n, 1.1e5)
    before[5] = 3e5  # (a negative extrapolated start: clipped to 0)
    wheel_z, rail_z, r = (rng.uniform(-1e-3, 1e-3, n) for _ in range(3))
    offset = hertz.compression(force) + rail_z + r - wheel_z + rng.uniform(-2e-5, 2e-5, n)
    args = (wheel_z, offset, rail_z, r)
    F, iterations = contact_step(hertz, *args, wheel_band, rail_band, force, before, 1e-9, 30, contact_work(n))
    ref, ref_iterations = contact_step(hertz, *args, dense_from_band(wheel_band), dense_from_band(rail_band), force,
                                       before, 1e-9, 30, contact_work(n))
    np.testing.assert_allclose(F, ref, rtol=1e-12, atol=0)
    assert iterations == ref_iterations and F.min() > 0


@needs_compiled
def test_kernels_refuse_arrays_that_do_not_fit():
    """A mis-sized or non-contiguous array is a ValueError, never a read past the end."""
    from fmu_track import _kernels as lib

    G = np.zeros((3, 4))
    Y, d = np.zeros(30), np.zeros(10)
    with pytest.raises(ValueError, match="advance: buffer sizes"):
        lib.advance(G, Y, d, np.zeros(29))
    with pytest.raises(ValueError, match="not C-contiguous"):
        lib.advance(G, Y, d, np.zeros(60)[::2])
    with pytest.raises(ValueError, match="free_increment: buffer sizes \\(or DOFs\\)"):  # a DOF past the end
        system = kernels.CompiledSystem((sp.eye(10), sp.eye(10), sp.eye(10)), np.ones((2, 10)))
        lib.free_increment(system.struct, np.zeros((3, 3)), Y, d, np.array([10]), np.ones(1), 1.0, None)
    model = SlabTrack(100.0 + CAR_OFFSETS, kernels="compiled")
    model.static(np.full(4, P0))
    model.stepper(DT)
    with pytest.raises(ValueError, match="track_predict: buffer sizes"):  # 3 positions for 4 contacts
        lib.track_predict(model._track.struct, np.zeros(3))
    with pytest.raises(ValueError, match="track_response: buffer sizes"):  # layers need 5 rows
        lib.track_response(model._track.struct, np.zeros(4), np.zeros(12), True)
    with pytest.raises(TypeError, match="advance takes 4 arguments"):
        lib.advance(G, Y, d)


def test_numerical_support_keeps_every_entry_above_its_part_of_the_peak():
    """The support of a row is the smallest range holding every entry above ``part`` of its
    largest magnitude; for the track's K_eff⁻¹ rows what lies outside sums to < 1e-20 of the
    row's peak times the row length (far below round-off)."""
    decay = 10.0 ** -np.abs(np.arange(40) - 12.0)  # a row peaking at 12, 1e-k at distance k
    rows = np.stack([decay, -decay[::-1]])
    support = kernels.numerical_support(rows, 1e-5)
    assert support.tolist() == [[8, 17], [23, 32]]  # |i − 12| < 5 and its mirror
    model = SlabTrack(100.0 + CAR_OFFSETS)
    model.static(np.full(4, P0))
    model.stepper(DT)
    g = model._gain_rows.dense(np.arange(model.rail_dofs.size))  # (kept over its support: zero outside)
    unit = np.zeros((model.n_dof, model.rail_dofs.size), order="F")
    unit[model.rail_dofs, np.arange(model.rail_dofs.size)] = 1.0
    full = model.stepper(DT).solver.solve(unit).T  # the whole rows, for the part left out
    np.testing.assert_array_equal(model._gain_rows.support, kernels.numerical_support(full, kernels.SUPPORT))
    assert np.max(np.abs(full - g)) <= kernels.SUPPORT * np.max(np.abs(full))
    span = kernels.numerical_support(g, kernels.SUPPORT)
    outside = np.ones_like(g, dtype=bool)
    for r, (lo, hi) in enumerate(span):
        outside[r, lo:hi] = False
    assert np.max(np.abs(g) * outside) <= kernels.SUPPORT * np.max(np.abs(g))
    assert np.mean(span[:, 1] - span[:, 0]) < 0.3 * g.shape[1]  # what pays: a fraction of the window


@needs_compiled
def test_compiled_product_visits_sparse_diagonals_entry_by_entry():
    """Diagonals with few entries (under a quarter full) go through the entry list, the others
    are streamed; both give A·z of a sparse direct product, to round-off."""
    rng = np.random.default_rng(5)
    n = 50
    M, C, K = _matrices(n)
    sparse_diagonal = sp.diags([np.where(rng.uniform(size=n - 4) < 0.15, 1.0, 0.0)], [4], shape=(n, n))
    M = M + 0.5 * (sparse_diagonal + sparse_diagonal.T)  # diagonal 4 of M: a few entries (K, C: none)
    dt = 1e-3
    stepper = NewmarkStepper(M, C, K, dt, kernels="compiled")
    system = stepper.compiled
    assert system.struct.n_sparse > 0
    Y = rng.normal(size=3 * n)
    d = system.free_increment(stepper.coef, Y)
    u, v, a = Y[:n], Y[n:2 * n], Y[2 * n:]
    rhs = -K @ u + M @ (stepper.a2 * v + a) + C @ v
    exact = spla.spsolve((K + stepper.a0 * M + stepper.a1 * C).tocsc(), rhs)
    assert np.max(np.abs(d - exact)) <= 1e-12 * np.max(np.abs(exact))


def _car_run(kernel: str, monkeypatch, steps: int = 400):
    """The car's own stepping (predict, outputs, commit) under varying wheel forces."""
    from fmu_vehicle.model import Car

    monkeypatch.setenv(kernels.KERNELS_ENV, kernel)
    car = Car()
    assert (car._affine is None) == (kernel == "numpy")
    outputs = []
    for k in range(steps):
        F = car.static_loads * (1 + 0.3 * np.sin(0.07 * k + np.arange(4)))
        car.predict(DT)
        outputs.append(car.output_vector(F))
        car.commit(F)
    return car, np.array(outputs)


def test_compiled_vehicle_step_agrees_with_numpy_to_round_off(monkeypatch):
    """fmu_vehicle/_kernels.c's affine map against numpy's products: the same formulas summed
    in another order, so round-off apart (achieved ≈ 1e-15 of the peak)."""
    from fmu_vehicle import model

    if model._kernels is None:
        pytest.skip("fmu_vehicle._kernels not built (no C compiler)")
    plain, out_plain = _car_run("numpy", monkeypatch)
    compiled, out_compiled = _car_run("compiled", monkeypatch)
    assert np.max(np.abs(compiled.Y - plain.Y)) <= 1e-12 * np.max(np.abs(plain.Y))
    assert np.max(np.abs(out_compiled - out_plain)) <= 1e-12 * np.max(np.abs(out_plain))
    M, x, c, r = np.arange(6.0).reshape(2, 3), np.array([1.0, -1.0, 2.0]), np.array([0.5, 1.5]), np.array([1.0, 2.0])
    out = np.empty(2)
    model._kernels.affine(M, x, c, 3.0, r, out)
    assert out.tolist() == (M @ x + c + 3.0 * r).tolist()  # exact in binary
    with pytest.raises(ValueError, match="affine: buffer sizes"):
        model._kernels.affine(M, x, c, 0.0, None, np.empty(3))


def test_built_vehicle_fmu_carries_its_own_compiled_step(build):
    """The vehicle FMU bundles fmu_vehicle's library (and nothing of fmu_track)."""
    import zipfile

    from fmu_vehicle import model

    if model._kernels is None:
        pytest.skip("fmu_vehicle._kernels not built (no C compiler)")
    names = zipfile.ZipFile(build("car")).namelist()
    assert any(n.startswith("resources/fmu_vehicle/_kernels") and n.endswith(".so") for n in names)
    assert not any("fmu_track" in n for n in names)


def _fmu_like_run(model_cls, fused: bool, forces, xs, dt=DT):
    """A track stepped as its FMU does (commit_and_predict with the compliance table, fused) or
    by predict, commit and the compliance read apart: (z, compliance) per step."""
    model = model_cls()
    model.static(np.asarray(forces[0], dtype=float))
    model.predict(xs[0], dt)
    out, table = [], np.zeros(16)
    for F, x in zip(forces[1:], xs[1:]):
        F, x = np.array(F, dtype=float), np.array(x, dtype=float)
        if fused:
            model.commit_and_predict(F, x, dt, compliance=table)
        else:
            model.commit(F)
            model.predict(x, dt)
            model.write_compliance(table)
        out.append(np.concatenate([model.rail_response(F).ravel(), table]))
    return model, np.array(out)


@needs_compiled
@pytest.mark.parametrize("variant", ["P-STE, generalised-α", "rigid slab, Newmark"])
def test_fused_track_step_is_commit_then_predict_bit_for_bit(variant, monkeypatch):
    """SlabTrack.commit_and_predict(compliance=) (one compiled call, _kernels.c track_step)
    gives the very bits of commit, predict and write_compliance, over window shifts (which
    it leaves to the general path) and Newmark's full step every 1000."""
    fused_steps = []
    step = kernels.CompiledTrack.step
    monkeypatch.setattr(kernels.CompiledTrack, "step", lambda *a: fused_steps.append(step(*a)) or fused_steps[-1])
    track, mesh = VARIANTS[variant]
    steps = 1100
    forces = [P0 * (1 + 0.2 * np.sin(0.05 * k + np.arange(4))) for k in range(steps)]
    xs = [100.0 + CAR_OFFSETS + SPEED * DT * (k + 1) for k in range(steps)]
    make = lambda: SlabTrack(100.0 + CAR_OFFSETS, track, mesh, WINDOW, kernels="compiled")  # noqa: E731
    fused, out_fused = _fmu_like_run(make, True, forces, xs)
    apart, out_apart = _fmu_like_run(make, False, forces, xs)
    assert fused.shifts >= 1 and fused.shifts == apart.shifts
    assert fused_steps.count(True) == steps - 1 - fused.shifts  # every step but the shifts in one call
    assert np.array_equal(out_fused, out_apart) and np.array_equal(fused.Y, apart.Y)
    assert fused.t == apart.t and fused._steps_in_equilibrium == apart._steps_in_equilibrium == steps - 1


@needs_compiled
def test_fused_track_step_refuses_bad_input_and_changes_nothing():
    """A non-finite force or position, or one outside the window, goes to the general path,
    which names it; the state is left as it was."""
    model = SlabTrack(100.0 + CAR_OFFSETS, kernels="compiled")
    model.static(np.full(4, P0))
    x = 100.0 + CAR_OFFSETS + SPEED * DT
    model.predict(x, DT)
    Y, table = model.Y.copy(), np.zeros(16)
    for F, x_bad, match in ((np.array([P0, np.nan, P0, P0]), x, r"contact force\[2\] = nan"),
                            (np.full(4, P0), x + np.array([0, 0, np.inf, 0]), r"contact x\[3\] = inf"),
                            (np.full(4, P0), x + np.array([1e4, 0, 0, 0]), r"contact\[1\].x = .* outside the track window")):
        with pytest.raises(ValueError, match=match):
            model.commit_and_predict(F, x_bad, DT, compliance=table)
        assert np.array_equal(model.Y, Y) and model._pending is True
    assert not table.any()


def test_fused_vehicle_step_is_commit_then_predict_bit_for_bit():
    """LinearVehicle.commit_and_predict (one compiled call, affine.h vehicle_step_c) gives the
    very bits of commit, the clock set and predict; a non-finite force is refused by commit
    with its message and changes nothing; another step size takes the general path."""
    from fmu_vehicle import model as vehicle_model
    from fmu_vehicle.model import Car, Motion

    if vehicle_model._kernels is None:
        pytest.skip("fmu_vehicle._kernels not built (no C compiler)")
    runs, fused_steps = {}, []
    for fused in (True, False):
        car = Car(motion=Motion(speed=SPEED, x_start=10.0))
        step = car._step
        car._step = lambda *a: fused_steps.append(step(*a)) or fused_steps[-1]
        car.predict(DT)
        outputs = []
        for k in range(300):
            F = car.static_loads * (1 + 0.1 * np.sin(0.07 * k + np.arange(4)))
            dt = DT if k != 150 else 2 * DT  # one other step size: the general path
            if fused:
                car.commit_and_predict(F, k * DT, dt)
            else:
                car.commit(F)
                car.t = k * DT
                car.predict(dt)
            outputs.append(car.output_vector(F))
        runs[fused] = (car, np.array(outputs))
    assert fused_steps.count(True) == 298  # all but the two steps next to the other step size
    assert np.array_equal(runs[True][1], runs[False][1]) and np.array_equal(runs[True][0].Y, runs[False][0].Y)
    car = runs[True][0]
    Y = car.Y.copy()
    with pytest.raises(ValueError, match=r"wheelset\[3\].force = nan"):
        car.commit_and_predict(np.array([1.0, 1.0, np.nan, 1.0]), 1.0, DT)
    assert np.array_equal(car.Y, Y)


@pytest.mark.parametrize("kernel", ["compiled", "numpy"])
@pytest.mark.parametrize("track", [TrackParams(), TrackParams(rigid_slab=True)], ids=["layered", "rigid slab"])
def test_write_response_is_contact_response_in_table_order(kernel, track):
    """SlabTrack.write_response (the track FMU's output table) holds contact_response's
    arrays in the order z, vz, az, slab_z, csl_z, bit for bit, with a step pending and without;
    a rigid slab (no slab or CSL outputs) leaves those rows as they were."""
    if kernel == "compiled" and not kernels.available():
        pytest.skip("fmu_track._kernels not built")
    model = SlabTrack(100.0 + CAR_OFFSETS, track, kernels=kernel)
    model.static(np.full(4, P0))
    F = P0 * np.array([1.1, 0.9, 1.05, 0.95])
    for pending in (False, True):
        if pending:
            model.predict(100.0 + CAR_OFFSETS + SPEED * DT, DT)
        out = np.full(20, -7.0)
        assert model.write_response(F, out) is out
        response = model.contact_response(F)
        names = [name for name in SlabTrack.RESPONSES if name in response]
        assert names == list(SlabTrack.RESPONSES[:len(names)]) and len(names) == (3 if track.rigid_slab else 5)
        assert np.array_equal(out[:4 * len(names)], np.concatenate([response[name] for name in names]))
        assert (out[4 * len(names):] == -7.0).all()


def _exact_propagator_rows(M, C, K, dt):
    """Newmark's acceleration rows Aa = 4/Δt² (Bu H − [I 0 0]) − [0, 4/Δt I, I] in exact rational
    arithmetic from the float matrices (Bu = K_eff⁻¹ by Gauss–Jordan, H the history), as floats."""
    from fractions import Fraction

    n = len(M)
    Mf, Cf, Kf = ([[Fraction(float(x)) for x in row] for row in m] for m in (M, C, K))
    d = Fraction(dt)
    a0, a1, a2 = 4 / d**2, 2 / d, 4 / d
    aug = [[Kf[i][j] + a0 * Mf[i][j] + a1 * Cf[i][j] for j in range(n)] + [Fraction(int(i == j)) for j in range(n)]
           for i in range(n)]
    for c in range(n):
        p = next(r for r in range(c, n) if aug[r][c] != 0)
        aug[c], aug[p] = aug[p], aug[c]
        aug[c] = [x / aug[c][c] for x in aug[c]]
        for r in range(n):
            if r != c and aug[r][c] != 0:
                f = aug[r][c]
                aug[r] = [x - f * y for x, y in zip(aug[r], aug[c])]
    Bu = [row[n:] for row in aug]
    H = [[a0 * Mf[i][j] + a1 * Cf[i][j] for j in range(n)] + [a2 * Mf[i][j] + Cf[i][j] for j in range(n)]
         + [Mf[i][j] for j in range(n)] for i in range(n)]
    Au = [[sum(Bu[i][k] * H[k][j] for k in range(n)) for j in range(3 * n)] for i in range(n)]
    return np.array([[float(a0 * (Au[i][j] - (j == i)) - a2 * (j == n + i) - (j == 2 * n + i)) for j in range(3 * n)]
                     for i in range(n)])


@pytest.mark.parametrize("kernel", ["numpy", "compiled"])
def test_vehicle_propagator_against_exact_arithmetic(kernel, monkeypatch):
    """Newmark's propagator of the car (newmark_core.h where built, else numpy) against the same
    formula in exact rational arithmetic: the acceleration rows, where computing the formula as
    it reads cancels ~4e-11 of the entries away at Δt = 0.1 ms, agree to 1e-14 of the largest."""
    from fmu_vehicle import newmark
    from fmu_vehicle.model import car_matrices
    from fmu_vehicle.parameters import CarParams

    if kernel == "compiled" and newmark._compiled_propagator is None:
        pytest.skip("fmu_vehicle._kernels not built (no C compiler)")
    monkeypatch.setenv(kernels.KERNELS_ENV, kernel)
    M, C, K = car_matrices(CarParams())
    exact = _exact_propagator_rows(M, C, K, DT)
    A, B = newmark.Newmark(M, C, K).propagator(DT)
    assert np.max(np.abs(A[20:] - exact)) <= 1e-14 * np.max(np.abs(exact))
    u0, v0, a0, f1 = (np.sin(np.arange(10.0) + k) * s for k, s in enumerate((1e-3, 1e-2, 1.0, 1e4)))
    u1, v1, a1 = newmark.Newmark(M, C, K).step(u0, v0, a0, f1, DT)  # the direct solve, another method
    Y1 = A @ np.concatenate([u0, v0, a0]) + B @ f1
    assert np.max(np.abs(Y1[:10] - u1)) <= 1e-14 * np.max(np.abs(u1))
