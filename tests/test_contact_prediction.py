"""The track FMU with contact under a master whose vehicle lags (issue 29): its prediction of the
wheel over a step, against the implicit answer of ``vtim run`` on the same rail.

Under a parallel master (and a track-first one) the vehicle's outputs that reach the track FMU
were made with the forces before the last ones; the FMU corrects them with the vehicle's
compliance C_w (Newmark: z, vz, az by C_w·ΔF times 1, 2/Δt, 4/Δt²) and predicts the wheel at
the step's end (docs/model.md, "Track FMU with contact"). Under a vehicle-first master the
outputs are already at the step's end and the FMU solves the implicit contact exactly.

Case: the default car and track at 350 km/h for 0.4 s over a harmonic rail of 50 µm at 0.4 m
(243 Hz; forces of 84–139 kN once steady), so that the force changes by up to 4.3 kN per step
and the correction matters. Both builds of the FMUs: pythonfmu and native (C, the twin
fmu_track/native/track_contact.c). The FMU reads its rail from samples 1 cm apart, linearly interpolated; the
reference, ``vtim run`` (feedthrough, implicit to the Newton tolerance) runs on exactly those
samples (40 per wavelength: interpolated linearly, not reconstructed), so the rail is not part of
the difference. Compared: the forces over the whole run, from the first step.

The start: the track with contact's ``speed`` (m/s, set by ``vtim export`` from the scenario)
predicts the wheels at the first step, which has no earlier position, v·Δt on (later steps:
x_end = 2x − x_before). With it the first step is 48 N off under parallel and track-first
masters (the start transient that remains, as in issue 28e's measurement),
0.43 N over 0.01–0.1 s and 0.11 N from 0.1 s. With ``speed = 0`` (the FMU's default,
the old behaviour) the first step is 16.9 kN off: checked, so that the start tolerance can fail.

Tolerances, each within 20× of what is achieved:
* parallel and track-first: 500 N over the first 10 ms (achieved 48 N, margin 10×), 5 N over
  0.01–0.1 s (achieved 0.43 N, margin 12×), 1 N from 0.1 s (achieved 0.11 N, margin 9×). The
  velocity correction by 1/Δt instead of 2/Δt gives 3.5 N (benchmarks/mutation.py);
* vehicle-first: 1.5e-7 N from the first step (achieved 8.5e-8 N in the first 2 ms, 1e-8 N
  after, the contact Newton's tolerance; margin 1.8×).

Each FMU run is ~2 s of fmpy stepping in a child process (tests/fmpy_master.py); the native
build compiles once (~10 s, then cached).
"""
from __future__ import annotations

import subprocess
import sys

import h5py
import numpy as np
import pytest

from fmpy_master import run_master

WAVELENGTH = 0.4  # m
SCENARIO = f"""[run]
duration_s = 0.4

[irregularity]
type = "harmonic"
amplitude_m = 5e-5
wavelength_m = {WAVELENGTH}

[output]
plots = false
"""
DT = 1e-4
# (from, to in s, max |F - F(vtim run)| in N) over the run, from its first step
_LAGGING = [(0.0, 0.01, 500.0), (0.01, 0.1, 5.0), (0.1, 1.0, 1.0)]
TOLERANCE_N = {"parallel": _LAGGING, "track-first": _LAGGING, "vehicle-first": [(0.0, 1.0, 1.5e-7)]}

# the reference: vtim run (feedthrough) on the rail samples the exported track FMU carries
_REFERENCE = r"""
import io, os, sys, zipfile
import numpy as np
from orchestrator.excitation.profiles import IrregularityProfile, refinement
from orchestrator.run import run
from orchestrator.scenario import from_toml

scenario, fmu, out, wavelength = sys.argv[1], sys.argv[2], sys.argv[3], float(sys.argv[4])
with zipfile.ZipFile(fmu) as archive:
    rail = np.load(io.BytesIO(archive.read("resources/irregularity.npz")))
    x, r = rail["x"], rail["r"]
assert refinement(float(np.diff(x).max()), wavelength) == 1  # interpolated linearly, as the FMU does
summary = run(from_toml(scenario), out, progress=False, irregularity=IrregularityProfile(x, r, band=(wavelength, 2 * wavelength)))
assert summary["coupling"] == "feedthrough", summary["coupling"]
sys.stdout.flush()
os._exit(0)
"""


def _vtim(*args, cwd):
    done = subprocess.run([sys.executable, "-m", "orchestrator.cli", *args], capture_output=True, text=True,
                          timeout=900, cwd=cwd)
    assert done.returncode == 0, done.stderr[-2000:]


@pytest.fixture(scope="module")
def case(tmp_path_factory, build):
    build("car"), build("track")
    folder = tmp_path_factory.mktemp("prediction")
    (folder / "h.toml").write_text(SCENARIO)
    _vtim("export", "osp", "h.toml", "--dest", "osp", cwd=folder)
    done = subprocess.run([sys.executable, "-c", _REFERENCE, "h.toml", "osp/track-contact.fmu", "run", repr(WAVELENGTH)],
                          capture_output=True, text=True, timeout=900, cwd=folder)
    assert done.returncode == 0, done.stderr[-2000:]
    with h5py.File(folder / "run" / "results.h5", "r") as f:
        return folder, f["t"][:], f["force"][:]


def forces(result: dict) -> np.ndarray:
    return np.column_stack([result[f"wheelset[{i}].force"] for i in range(1, 5)])


@pytest.fixture(scope="module")
def native_osp(case):
    folder = case[0]
    _vtim("export", "osp", "h.toml", "--native", "--dest", "osp-native", cwd=folder)
    return folder / "osp-native"


def aligned(result: dict, order: str, t_ref, F_ref):
    """(t, F, F_ref) at the same instants: a track-first master's forces at t + Δt come out
    after the next step."""
    F = forces(result)
    if order == "track-first":
        return t_ref[:-1], F[1:], F_ref[:-1]
    return t_ref, F, F_ref


@pytest.mark.parametrize("kind", ["python", "native"])
@pytest.mark.parametrize("order", ["parallel", "track-first", "vehicle-first"])
def test_the_track_fmu_predicts_a_lagging_wheel_like_the_implicit_run(case, order, kind, request):
    folder, t_ref, F_ref = case
    osp = folder / "osp" if kind == "python" else request.getfixturevalue("native_osp")
    result = run_master(osp, order, len(t_ref), DT)
    np.testing.assert_allclose(result["t"], t_ref, rtol=0, atol=1e-9)
    t_ref, F, F_ref = aligned(result, order, t_ref, F_ref)
    assert F_ref.min() > 0.5 * F_ref.max() > 0  # in contact throughout, a force that varies
    error = np.abs(F - F_ref).max(axis=1)
    change = np.abs(np.diff(F_ref, axis=0)).max()
    tolerances = TOLERANCE_N[order]
    print(f"\n{kind}, {order}: max |F - F(vtim run)| (forces {F_ref.min() / 1e3:.0f}-{F_ref.max() / 1e3:.0f} kN, "
          f"up to {change / 1e3:.1f} kN per step): first step {error[0]:.3g} N; "
          + "; ".join(f"{lo}-{hi} s {error[(t_ref >= lo) & (t_ref < hi)].max():.3g} N" for lo, hi, _ in tolerances))
    for lo, hi, tolerance in tolerances:
        inside = (t_ref >= lo) & (t_ref < hi)
        assert inside.any() and error[inside].max() <= tolerance, (lo, hi)


@pytest.mark.parametrize("kind", ["python", "native"])
@pytest.mark.parametrize("order", ["parallel", "track-first"])
def test_without_the_speed_the_first_step_puts_the_wheels_where_they_stood(case, order, kind, request):
    """``speed = 0`` (the track with contact's default, as before the parameter existed): the
    first step predicts the wheels at the start positions instead of v·Δt on, and its force is
    kN off (measured 16.9 kN): the start tolerance above does catch a first step that ignores it."""
    folder, t_ref, F_ref = case
    osp = folder / "osp" if kind == "python" else request.getfixturevalue("native_osp")
    result = run_master(osp, order, 20, DT, track_parameters={"speed": 0.0})
    _, F, F_ref = aligned(result, order, t_ref[:20], F_ref[:20])
    error = np.abs(F[0] - F_ref[0]).max()
    print(f"\n{kind}, {order}, speed = 0: first step |F - F(vtim run)| = {error:.3g} N")
    assert error > 10 * TOLERANCE_N[order][0][2]  # 5 kN: ten times what the start window allows
