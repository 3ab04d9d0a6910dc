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
the difference. Compared: the forces over 0.3–0.4 s, once the start's transient has died out.
(That transient is the FMU's: under vehicle-first the forces agree from the first step, but
under parallel and track-first the first step is 17 kN off: x_end = 2x − x_before, with
x_before set to the start positions, predicts the wheels where they stood instead of v·Δt on
(in a copy of the slave whose first step moves them on, 48 N). It decays to 0.4 N at 0.2 s and
0.11 N at 0.3 s. Left as it is here: a finding for the slave's owner.)

Tolerances, each within 20× of what is achieved:
* parallel and track-first: 1 N (achieved 0.11 N, margin 9×). The velocity correction by 1/Δt
  instead of 2/Δt gives 3.5 N (benchmarks/mutation.py);
* vehicle-first: 1.5e-7 N (achieved 9.8e-9 N, the contact Newton's tolerance; margin 15×).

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
STEADY_FROM_S = 0.3
TOLERANCE_N = {"parallel": 1.0, "track-first": 1.0, "vehicle-first": 1.5e-7}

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


@pytest.mark.parametrize("kind", ["python", "native"])
@pytest.mark.parametrize("order", ["parallel", "track-first", "vehicle-first"])
def test_the_track_fmu_predicts_a_lagging_wheel_like_the_implicit_run(case, order, kind, request):
    folder, t_ref, F_ref = case
    osp = folder / "osp" if kind == "python" else request.getfixturevalue("native_osp")
    result = run_master(osp, order, len(t_ref), DT)
    np.testing.assert_allclose(result["t"], t_ref, rtol=0, atol=1e-9)
    F = forces(result)
    if order == "track-first":  # its forces at t + Δt come out after the next step
        F, F_ref, t_ref = F[1:], F_ref[:-1], t_ref[:-1]
    assert F_ref.min() > 0.5 * F_ref.max() > 0  # in contact throughout, a force that varies
    steady = t_ref >= STEADY_FROM_S
    error = np.abs(F[steady] - F_ref[steady]).max()
    change = np.abs(np.diff(F_ref[steady], axis=0)).max()
    print(f"\n{kind}, {order}: max |F - F(vtim run)| over {STEADY_FROM_S}-{t_ref[-1]:.1f} s = {error:.3g} N "
          f"(forces {F_ref[steady].min() / 1e3:.0f}-{F_ref[steady].max() / 1e3:.0f} kN, up to {change / 1e3:.1f} kN per step)")
    assert error <= TOLERANCE_N[order]
