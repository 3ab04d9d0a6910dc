"""The Python API (orchestrator.api, re-exported as ``vtim``): a dict, a TOML path or a Scenario
in; the summary and the time histories out, the summary's figures recomputed from the arrays.
Monolithic runs in process (no FMU loaded)."""
from __future__ import annotations

import numpy as np
import pytest

from orchestrator import api
from orchestrator.errors import ScenarioError
from orchestrator.scenario import Scenario

SHORT = {"run": {"distance_m": 30.0, "coupling": "monolithic"}, "output": {"statistics_from_m": 5.0}}


@pytest.fixture(scope="module")
def result():
    return api.simulate(SHORT)


def test_a_dict_gives_the_summary_and_arrays_that_agree_with_it(result):
    n = len(result.summary["static_wheelset_load_N"])
    assert result.folder is None  # a temporary folder, gone
    assert result.force.shape == (result.summary["steps"], n) == result.rail_az.shape
    assert result.t.shape == result.carbody_az.shape == (result.summary["steps"],)
    kept = result.t >= result.summary["statistics_from_s"] * (1 - 1e-12)
    assert result.summary["wheel_rail_force_max_N"] == pytest.approx(result.force[kept].max(), rel=1e-12)
    assert result.summary["wheel_rail_force_per_wheel_max_N"] == pytest.approx(result.force_per_wheel[kept].max())
    rms = np.sqrt(np.mean(result.rail_az[kept] ** 2))
    assert result.summary["rail_acceleration_rms_m_s2"] == pytest.approx(rms, rel=1e-9)
    assert result.summary["rail_acceleration_max_m_s2"] == pytest.approx(np.abs(result.rail_az[kept]).max())
    assert result.summary["rail_acceleration_mean_m_s2"] == pytest.approx(result.rail_az[kept].mean(), rel=1e-9)
    assert result.summary["slab_displacement_max_m"] == pytest.approx(result.slab_z[kept].max())
    assert result.summary["wheel_rail_force_max_by_wheelset_N"] == pytest.approx(result.force[kept].max(axis=0).tolist())
    assert result.summary["wheel_rail_force_per_wheel_max_by_wheelset_N"] == pytest.approx(
        (result.force_per_wheel[kept].max(axis=0)).tolist())
    # x is wheelset 1's track position: speed × t from x_start (0)
    assert np.allclose(result.x[:, 0], result.summary["speed_m_s"] * result.t)


def test_a_toml_path_with_settings_and_a_kept_folder(tmp_path, result):
    path = tmp_path / "s.toml"
    path.write_text('[run]\ndistance_m = 100.0\ncoupling = "monolithic"\n[output]\nstatistics_from_m = 5.0\n')
    kept = api.simulate(path, settings=["run.distance_m=30", "output.plots=false"], out=tmp_path / "run")
    assert kept.folder == tmp_path / "run" and (kept.folder / "results.h5").exists()
    assert np.array_equal(kept.force, result.force)  # the same scenario as SHORT: the same run
    again = api.read(kept.folder)
    assert again.summary == kept.summary and np.array_equal(again.rail_z, kept.rail_z)


def test_a_scenario_runs_as_given_and_bad_input_is_refused_as_in_a_file():
    assert api.scenario_of(Scenario(distance_m=7.0)).distance_m == 7.0
    with pytest.raises(ScenarioError, match=r"unknown key run\.sped_kmh"):
        api.simulate({"run": {"sped_kmh": 300}})
    with pytest.raises(TypeError, match="a dict of TOML sections"):
        api.simulate(42)


def test_peak_memory_is_what_the_os_reports_at_the_end(tmp_path):
    """summary.json's peak_rss_mb is the kernel's peak RSS at the end of the run, plots drawn
    (the counter of getrusage's ru_maxrss and /usr/bin/time's): read again right after, it is
    the same."""
    import resource

    summary = api.simulate({**SHORT, "output": {"plots": True}}, out=tmp_path / "run").summary
    assert summary["peak_rss_mb"] == pytest.approx(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, abs=1.0)
