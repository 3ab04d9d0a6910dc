"""Plausibility warnings (issue 26): each warning, the loss-of-contact figures against a recount
from results.h5, the Newton failure's hint. Runs are monolithic in process (no FMU loaded)."""
from __future__ import annotations

import json
import warnings

import h5py
import numpy as np
import pytest

from orchestrator import excitation as irr
from orchestrator import plausibility
from orchestrator.errors import CouplingError, PlausibilityWarning
from orchestrator.run import _monolithic_cores, run
from orchestrator.scenario import Scenario


@pytest.fixture(scope="module")
def defaults():
    _, (vehicle, track) = _monolithic_cores(Scenario(coupling="monolithic", distance_m=1.0))
    return vehicle, track


def test_a_parameter_100_times_from_its_default_is_named_with_its_default(defaults):
    _, track = defaults
    assert track["pad_stiffness"] == 60e6
    with pytest.warns(PlausibilityWarning, match=r"track\.parameters\.pad_stiffness = 60 .*default 6e\+07 N/m"):
        plausibility.far_from_default("track", {"pad_stiffness": 60}, track, {"pad_stiffness": "N/m"})
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # 99 times is not reported, nor a boolean or a zero
        assert plausibility.far_from_default("track", {"pad_stiffness": 60e6 * 99, "rigid_slab": True,
                                                       "joint_bending_stiffness": 1e9}, track) == []


def test_irregularity_rms_is_a_over_root_two_for_a_harmonic():
    """The RMS the warning uses, against the closed form A/√2 of a harmonic (whole waves)."""
    rail = irr.harmonic(0.004, 2.0)
    assert plausibility.irregularity_rms(rail, 0.0, 100.0) == pytest.approx(0.004 / np.sqrt(2), rel=1e-3)


def test_a_rail_rougher_than_10_mm_rms_is_reported_and_a_real_one_is_not():
    with pytest.warns(PlausibilityWarning, match=r"RMS of 14\.1\d* mm .*r_unit"):
        plausibility.rough_rail(irr.harmonic(0.020, 10.0), 0.0, 1000.0)  # a mm record read as m, roughly
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert plausibility.rough_rail(irr.harmonic(0.014, 10.0), 0.0, 1000.0) == []  # 9.9 mm


def test_an_explicit_scheme_at_its_unstable_step_is_reported_with_the_scheme_that_would_run():
    with pytest.warns(PlausibilityWarning, match=r'"jacobi" is explicit .* feedthrough or rollback would run'):
        plausibility.unstable_scheme("jacobi", 1e-4, ["feedthrough", "rollback"])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert plausibility.unstable_scheme("jacobi", 5e-5, ["feedthrough"]) == []
        assert plausibility.unstable_scheme("feedthrough", 1e-3, ["feedthrough"]) == []


def _dip(depth_m: float) -> Scenario:
    """60 m over a 1 m cosine dip at 30 m: 10 mm lifts wheelset 1 off the rail, 0.1 mm does not."""
    return Scenario(distance_m=60.0, coupling="monolithic", plots=False,
                    irregularity={"type": "dip", "depth_m": depth_m, "length_m": 1.0, "position_m": 30.0})


@pytest.fixture(scope="module")
def lifted(tmp_path_factory):
    folder = tmp_path_factory.mktemp("lift") / "run"
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        summary = run(_dip(0.010), folder, progress=False)
    return summary, folder, [str(w.message) for w in caught if w.category is PlausibilityWarning]


def test_a_dip_that_lifts_a_wheel_gives_the_fraction_and_the_place(lifted):
    """The summary's contact figures against a recount of the force histories in results.h5."""
    summary, folder, _ = lifted
    with h5py.File(folder / "results.h5") as f:
        force, x, t = f["force"][:], f["x"][:], f["t"][:]
    off = force <= 0.0
    assert off[:, 0].any()  # the dip does lift wheelset 1
    assert summary["contact_loss_fraction"] == pytest.approx(off.mean(axis=0).tolist())
    row, wheelset = np.argwhere(off)[0]
    first = summary["contact_loss_first"]
    assert first == {"wheelset": wheelset + 1, "x_m": pytest.approx(x[row, wheelset]), "t_s": pytest.approx(t[row])}
    assert 30.0 <= first["x_m"] <= 32.0  # in the dip, or just past it
    assert json.loads((folder / "summary.json").read_text())["contact_loss_first"]["wheelset"] == first["wheelset"]


def test_a_lift_and_its_impact_are_warned_during_the_run(lifted):
    summary, _, messages = lifted
    assert any(m.startswith(f"wheelset 1 lost contact with the rail at x = {summary['contact_loss_first']['x_m']:.2f} m")
               for m in messages), messages
    assert summary["wheel_rail_force_max_N"] > 5 * max(summary["static_wheelset_load_N"])
    assert any("more than 5 times the static load" in m for m in messages), messages


def test_a_shallow_dip_keeps_contact_and_warns_nothing(tmp_path):
    with warnings.catch_warnings():
        warnings.simplefilter("error", PlausibilityWarning)
        summary = run(_dip(0.0001), tmp_path / "run", progress=False)
    assert summary["contact_loss_fraction"] == [0.0] * 4
    assert summary["contact_loss_first"] is None


def test_a_newton_failure_names_the_likely_causes(tmp_path, monkeypatch):
    from fmu_track.contact import ContactNotConverged
    from orchestrator.coupling import schemes

    def fail(self, t):
        raise ContactNotConverged("contact Newton did not converge in 30 iterations")

    monkeypatch.setattr(schemes.Monolithic, "advance", schemes.Scheme.advance)  # step by step, in Python
    monkeypatch.setattr(schemes.Monolithic, "step", fail)
    with pytest.raises(CouplingError, match=r"step 1 .*did not converge.*likely causes: .*unit.*dt_s.*coupling"):
        run(_dip(0.0001), tmp_path / "run", progress=False)


def _vtim_run(tmp_path, *settings):
    import subprocess
    import sys

    args = [sys.executable, "-m", "orchestrator.cli", "run", "--no-progress", "--out", str(tmp_path / "run"),
            "--set", "run.distance_m=20", "--set", "output.plots=false", *[f"--set={s}" for s in settings]]
    return subprocess.run(args, capture_output=True, text=True, timeout=600)


@pytest.mark.parametrize("dt, diverges", [(1e-4, True), (8e-5, False)])
def test_jacobi_diverges_from_the_step_the_warning_names_and_not_below(tmp_path, dt, diverges):
    """The limit in EXPLICIT_UNSTABLE_DT_S, checked on the FMUs: at 0.1 ms the explicit jacobi
    scheme is warned about before the first step and its force then passes 5 static loads;
    at 80 µs neither happens."""
    done = _vtim_run(tmp_path, "run.coupling=jacobi", f"run.dt_s={dt}")
    assert done.returncode == 0, done.stderr
    warned = [line for line in done.stderr.splitlines() if line.startswith("vtim: warning: ")]
    assert any('"jacobi" is explicit' in w and "feedthrough" in w for w in warned) == diverges, warned
    assert any("more than 5 times the static load" in w for w in warned) == diverges, warned
