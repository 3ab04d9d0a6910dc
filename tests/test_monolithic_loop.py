"""The compiled monolithic loop (orchestrator/coupling/_monolithic.c, issue 16) against the Python step
it stands in for (:meth:`orchestrator.coupling.schemes.Monolithic.step`, itself bit-identical to
co-simulation, tests/test_master.py): every recorded quantity equal bit for bit, over window
shifts, Newmark's full step every 1000, the other track variants, a train and fixed-point
excitation; the steps it leaves to Python are only those it must. (Resumed runs, which restore
the cores the loop writes in place: tests/test_resume.py, monolithic.)"""
import h5py
import numpy as np
import pytest

import orchestrator.coupling.monolithic as monolithic
from orchestrator.coupling import schemes
from orchestrator.run import run  # (before schemes: coupling imports the schemes it defines them for)
from orchestrator.scenario import Scenario

pytestmark = pytest.mark.skipif(monolithic._monolithic is None, reason="the compiled loop was not built")

HARMONIC = {"type": "harmonic", "amplitude_m": 2e-4, "wavelength_m": 0.8}
CASES = {  # 40 m at 350 km/h: 4,115 steps, six window shifts (N = 6.5 m)
    "car, generalised-α, random rail": dict(distance_m=40.0, output_every=7),
    "car, Newmark track (a full step every 1000)": dict(distance_m=40.0, track_parameters={"rho_infinity": 1.0}),
    "train, continuous slab, harmonic rail": dict(vehicle="train", distance_m=12.0, irregularity=HARMONIC,
                                                  track_parameters={"continuous_slab": True}, output_every=3),
    "car, rigid slab, fixed-point excitation": dict(mode="fixed-point", duration_s=0.1, output_every=10,
                                                    track_parameters={"rigid_slab": True}),
}


def _records(folder):
    with h5py.File(folder / "results.h5") as f:
        return {name: f[name][:] for name in f}


@pytest.fixture
def python_steps(monkeypatch):
    """Count the monolithic steps made in Python (and let a test switch the loop off)."""
    made = []
    step = schemes.Monolithic.step

    def counted(self, t):
        made.append(t)
        return step(self, t)

    monkeypatch.setattr(schemes.Monolithic, "step", counted)
    return made


@pytest.mark.parametrize("case", list(CASES))
def test_compiled_loop_records_what_the_python_step_records(case, tmp_path, monkeypatch, python_steps):
    scenario = Scenario(coupling="monolithic", plots=False, **CASES[case])
    run(scenario, tmp_path / "compiled", progress=False)
    in_python = len(python_steps)
    monkeypatch.setattr(monolithic, "_monolithic", None)  # the Python step only
    run(scenario, tmp_path / "python", progress=False)
    assert len(python_steps) - in_python == scenario.steps  # (the reference really stepped in Python)
    compiled, python = _records(tmp_path / "compiled"), _records(tmp_path / "python")
    assert compiled.keys() == python.keys() and len(compiled) >= 10
    for name, values in python.items():
        np.testing.assert_array_equal(compiled[name], values, err_msg=name)
    assert np.ptp(python["force"]) > 1e3  # the rail moves the forces
    shifts = 0 if scenario.mode == "fixed-point" else int(scenario.run_distance // 6.5)
    assert in_python <= shifts + 1  # the loop leaves only the steps that shift the window
