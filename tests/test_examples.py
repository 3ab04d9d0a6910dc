"""Every example in examples/ runs (issue 26), at a short distance: the scenarios with the
monolithic scheme in process (the same cores as the FMUs, no FMU loaded), the study's first
case, the TIPM script's command parsed (its run, ≈ 1–2 min, is marked slow)."""
from __future__ import annotations

import shlex
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from orchestrator.run import run
from orchestrator.scenario import from_dict, from_toml

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
SHORT = {"train.toml": ["run.distance_m=15"], "moving-loads.toml": ["run.distance_m=15"],
         "measured-record.toml": ["run.distance_m=15"], "paper-fig8.toml": ["run.distance_m=10"],
         "fixed-point.toml": ["run.duration_s=0.15"]}


def test_every_example_is_covered():
    assert {p.name for p in EXAMPLES.glob("*.toml")} == set(SHORT) | {"slab-joint-study.toml",
                                                                      "train-set-8-cars.toml"}  # (tests/test_trains.py)


@pytest.mark.parametrize("name", sorted(SHORT))
def test_a_scenario_example_runs(name, tmp_path):
    settings = SHORT[name] + ["run.coupling=monolithic", "output.plots=false", "output.statistics_from_m=0"]
    scenario = from_toml(EXAMPLES / name, settings)
    summary = run(scenario, tmp_path / "run", progress=False)
    n = {"train.toml": 12, "moving-loads.toml": 4}.get(name, 4)
    assert len(summary["static_wheelset_load_N"]) == n
    assert 0.5 < summary["wheel_rail_force_min_N"] / min(summary["static_wheelset_load_N"]) <= 1.0 + 1e-9 \
        or name == "paper-fig8.toml"  # (short waves: the force dips further)
    assert summary["contact_loss_fraction"] == [0.0] * n
    if name == "moving-loads.toml":  # constant loads on a perfect rail: the force is the load
        assert summary["wheel_rail_force_max_N"] == pytest.approx(1.5e5, rel=2e-2)


def test_the_measured_record_is_read_in_mm():
    scenario = from_toml(EXAMPLES / "measured-record.toml")
    x, r = np.loadtxt(EXAMPLES / "data" / "record-mm.txt", unpack=True)
    from orchestrator.scenario import make_irregularity

    profile = make_irregularity(scenario)
    inside = (x > 0) & (x < 300)
    assert np.allclose(profile.at(x[inside]), r[inside] * 1e-3, atol=1e-9)


def test_the_slab_joint_study_expands_and_its_first_case_runs(tmp_path):
    from orchestrator.study.spec import load

    study = load(EXAMPLES / "slab-joint-study.toml", check_cases=False)
    assert len(study.cases) == 3 * 3
    case = study.cases[0].scenario
    case = {**case, "run": {**case["run"], "distance_m": 15.0, "coupling": "monolithic"},
            "output": {**case.get("output", {}), "plots": False, "statistics_from_m": 0.0}}
    summary = run(from_dict(case), tmp_path / "case", progress=False)
    assert summary["slab_displacement_max_m"] > 0


def _tipm_command() -> list[str]:
    line = [ln for ln in (EXAMPLES / "tipm.sh").read_text().splitlines() if ln.startswith("vtim ")][0]
    return shlex.split(line.replace('"$@"', ""))[1:]


def test_the_tipm_example_command_parses():
    from orchestrator.cli import _parser

    args = _parser("tipm").parse_args(_tipm_command())
    assert args.command == "tipm" and args.segments == 40 and args.samples == 8


@pytest.mark.slow
def test_the_tipm_example_runs_small(tmp_path):
    small = ["--demo-km", "0.5", "--segments", "4", "--samples", "2", "--length-m", "30", "--long-m", "200",
             "--band", "2", "50", "--out", str(tmp_path / "tipm")]
    done = subprocess.run([sys.executable, "-m", "orchestrator.cli", *_tipm_command(), *small],
                          capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, done.stderr
    assert (tmp_path / "tipm" / "tipm.json").exists()
