"""The progress bar of a run (issue 26): no stray comma, the distance and speed in its brackets,
and at the end it shows where the run stopped, not 100 % when it failed part-way. Monolithic
runs in process."""
from __future__ import annotations

import re

import numpy as np
import pytest

from orchestrator.errors import CouplingError
from orchestrator.run import run
from orchestrator.scenario import Scenario


def _last_state(stderr: str) -> str:
    return re.split(r"[\r\n]", stderr.strip())[-1]


def test_a_finished_run_shows_all_steps_with_distance_and_speed(tmp_path, capsys):
    scenario = Scenario(distance_m=10.0, coupling="monolithic", plots=False)
    run(scenario, tmp_path / "run", progress=True)
    last = _last_state(capsys.readouterr().err)
    assert re.search(rf"100%.*\| {scenario.steps}/{scenario.steps} steps \[[\d:]+<[\d:]+, 10 m at 350 km/h\]$", last), last
    assert ", ," not in last and "] ," not in last and "| ," not in last


class EndsAt:
    """A perfect rail that ends at ``end`` m: the run fails at the step that reaches it."""

    def __init__(self, end):
        self.end = end

    def at(self, x):
        if np.max(x) > self.end:
            raise ValueError(f"irregularity record ends at x = {self.end} m")
        return np.zeros_like(x)


def test_a_failed_run_shows_the_step_it_stopped_at(tmp_path, capsys):
    scenario = Scenario(distance_m=10.0, coupling="monolithic", plots=False)
    with pytest.raises(CouplingError, match=r"step (\d+) ") as failed:
        run(scenario, tmp_path / "run", progress=True, irregularity=EndsAt(6.0))
    step = int(re.search(r"step (\d+) ", str(failed.value)).group(1))
    last = _last_state(capsys.readouterr().err)
    assert f"| {step - 1}/{scenario.steps} steps" in last and "100%" not in last, last
