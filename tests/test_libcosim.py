"""The default scenario exported (``vtim export osp|ssp``) and run in libcosim, the Open Simulation
Platform's fixed-step master, against ``vtim run`` (feedthrough, the implicit reference).

libcosim steps both FMUs in parallel and passes values after the step, with no algebraic loop
and no rollback; the track-with-contact FMU solves the Hertz contact inside against its own
track and a predictor of the wheel (docs/model.md, "Track FMU with contact"). Reference: the
same scenario by ``vtim run`` (feedthrough, implicit to the Newton tolerance). Tolerances within
20 times what is achieved (issues 29, 28e): the force from the first step, of the peak 139 kN
(:data:`WINDOWS`): 2e-3 over the first 1 ms (achieved 22.7 N = 1.6e-4, margin 12×), 1e-4 over
1–10 ms (achieved 1.4 N = 1.0e-5, margin 10×), 1e-5 from 10 ms on (achieved 0.115 N = 8.3e-7,
the start transient's tail, margin 12×; 0.04 N from 0.1 s). The track with contact's ``speed``
moves the first step's wheels v·Δt on; without it the first step is 17 kN off and 1 N remains at
0.1 s (tests/test_contact_prediction.py). The mean force over all wheelsets after 0.1 s within
5e-9 of the static load of vtim run's mean (achieved 2.6e-10; margin 19×), and that mean within
0.1 % of the static load (-0.075 %: the long-wave irregularity on this 90 m stretch, not the
coupling, sets it).

Each libcosim run takes ~10–20 s (10 000 steps, 1 s at 0.1 ms) in a child process that leaves
with ``os._exit`` (pythonfmu FMUs can abort a normal interpreter exit).
"""
import json
import subprocess
import sys
import zipfile
from pathlib import Path

import h5py
import numpy as np
import pytest

pytest.importorskip("libcosimpy")

DURATION = 1.0
STEPS = 10_000  # 1 s at the default 0.1 ms
FORCES = tuple(f"wheelset[{i}].force" for i in range(1, 5))
# (from, to in s, max |F - F(vtim run)| / peak force) from the first step: the start transient of
# the track with contact's wheel predictor, then its second-order error
WINDOWS = ((0.0, 0.001, 2e-3), (0.001, 0.01, 1e-4), (0.01, 10.0, 1e-5))


def window_errors(t: np.ndarray, F: np.ndarray, F_ref: np.ndarray) -> list[float]:
    """max |F - F_ref| / peak |F_ref| over each of :data:`WINDOWS`."""
    error = np.abs(F - F_ref).max(axis=1) / np.abs(F_ref).max()
    return [float(error[(t >= lo) & (t < hi)].max()) for lo, hi, _ in WINDOWS]


def assert_within_windows(errors: list[float]) -> None:
    for (lo, hi, tolerance), error in zip(WINDOWS, errors):
        assert error <= tolerance, (lo, hi, error)

_CHILD = """
import json, os, sys
from orchestrator.export import libcosim_run
out = libcosim_run(sys.argv[1], int(sys.argv[2]), variables=tuple(json.loads(sys.argv[3])))
print(json.dumps(out))
sys.stdout.flush()
os._exit(0)
"""


def vtim(*args, cwd=None) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "orchestrator.cli", *args], capture_output=True, text=True,
                          timeout=900, cwd=cwd)


def libcosim(system: Path, steps: int, variables=FORCES) -> dict:
    done = subprocess.run([sys.executable, "-c", _CHILD, str(system), str(steps), json.dumps(list(variables))],
                          capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stderr[-2000:]
    result = json.loads(done.stdout.strip().splitlines()[-1])
    return {key: np.array(value) for key, value in result.items()}


@pytest.fixture(scope="module")
def scenario(tmp_path_factory) -> Path:
    """The default scenario run for 1 s (car, China PSD, 350 km/h, 0.1 ms)."""
    path = tmp_path_factory.mktemp("libcosim") / "default-1s.toml"
    path.write_text(f"[run]\nduration_s = {DURATION}\n\n[output]\nplots = false\n")
    return path


@pytest.fixture(scope="module")
def reference(scenario, build):
    build("car"), build("track")  # into the session's cache, once
    out = scenario.parent / "run"
    done = vtim("run", str(scenario), "--out", str(out), "--no-progress")
    assert done.returncode == 0, done.stderr[-2000:]
    summary = json.loads((out / "summary.json").read_text())
    with h5py.File(out / "results.h5", "r") as f:
        return f["t"][:], f["force"][:], summary


@pytest.fixture(scope="module")
def static_load():
    from fmu_vehicle import Car

    return float(Car().static_loads[0])


def compare(result: dict, reference, static_load: float, label: str) -> None:
    t_ref, F_ref, summary = reference
    assert summary["coupling"] == "feedthrough"
    t = result["t"]
    F = np.column_stack([result[name] for name in FORCES])
    np.testing.assert_allclose(t, t_ref, rtol=0, atol=1e-9)  # same communication points
    assert np.all(np.isfinite(F)) and F.min() > 0.5 * static_load  # stable, always in contact
    after = t >= 0.1
    peak = np.abs(F_ref).max()
    errors = window_errors(t, F, F_ref)
    mean = F[after].mean()
    print(f"\n{label}: max |F - F(vtim run)| / peak {peak:.0f} N: "
          + ", ".join(f"{lo}-{min(hi, t[-1]):g} s {e:.2e}" for (lo, hi, _), e in zip(WINDOWS, errors))
          + f" (after 0.1 s {np.abs(F[after] - F_ref[after]).max():.3g} N); "
          f"mean force / static load - 1 = {mean / static_load - 1:+.2e} "
          f"(vtim run {F_ref[after].mean() / static_load - 1:+.2e}, difference "
          f"{(mean - F_ref[after].mean()) / static_load:+.1e}); {result['wall_time_s']:.1f} s for {len(t)} steps")
    assert_within_windows(errors)
    assert abs(mean - F_ref[after].mean()) <= 5e-9 * static_load    # vtim run's mean: achieved 2.6e-10, margin 19×
    assert abs(mean / static_load - 1) <= 1e-3


def test_osp_export_runs_in_libcosim_like_vtim_run(scenario, reference, static_load, tmp_path):
    dest = tmp_path / "osp"
    done = vtim("export", "osp", str(scenario), "--dest", str(dest))
    assert done.returncode == 0, done.stderr
    assert sorted(p.name for p in dest.iterdir()) == ["OspSystemStructure.xml", "track-contact.fmu", "vehicle-car.fmu"]
    compare(libcosim(dest / "OspSystemStructure.xml", STEPS), reference, static_load, "libcosim, OSP")


def test_ssp_export_validates_and_runs_in_libcosim_like_vtim_run(scenario, reference, static_load, tmp_path):
    from lxml import etree
    import fmpy

    dest = tmp_path / "system.ssp"
    done = vtim("export", "ssp", str(scenario), "--dest", str(dest))
    assert done.returncode == 0, done.stderr
    with zipfile.ZipFile(dest) as archive:
        assert sorted(archive.namelist()) == ["SystemStructure.ssd", "resources/track-contact.fmu",
                                              "resources/vehicle-car.fmu"]
        ssd = etree.fromstring(archive.read("SystemStructure.ssd"))
    schema = etree.XMLSchema(etree.parse(str(Path(fmpy.__file__).parent / "ssp" / "schema"
                                             / "SystemStructureDescription.xsd")))
    assert schema.validate(ssd), schema.error_log
    compare(libcosim(dest, STEPS), reference, static_load, "libcosim, SSP")
