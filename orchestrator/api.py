"""The Python API: run a scenario and get its figures and time histories as numpy arrays.

    >>> from orchestrator import api
    >>> result = api.simulate({"run": {"distance_m": 50}})
    >>> result.summary["wheel_rail_force_per_wheel_max_N"]  # doctest: +SKIP
    >>> result.force.shape                                  # (recorded steps, wheelsets)

``scenario`` is what ``vtim run`` takes, in any of three forms: a dict of TOML sections (keys
as in docs/scenario.md), a path to a TOML file, or a :class:`~orchestrator.scenario.Scenario`.
Every key is checked as in a file, and errors are the same :class:`~orchestrator.errors.ScenarioError`.
The arrays are those of ``results.h5`` (docs/results.md: z positive downward, forces per
wheelset). A run with the FMUs loads them into this process; see docs/api.md for the exit of a
process that ran pythonfmu FMUs.
"""
from __future__ import annotations

import tempfile
from dataclasses import dataclass, replace
from pathlib import Path

import h5py
import numpy as np

from .results.record import RECORD_FIELDS
from .results.summary import WHEELS_PER_WHEELSET
from .results.writer import SCALARS
from .run import run
from .scenario import Scenario, apply_settings, from_dict, from_toml


@dataclass(frozen=True)
class Result:
    """A finished run: ``summary`` (summary.json's figures), ``folder`` (the result folder, or
    None if the run was made in a temporary one) and ``histories``, the datasets of results.h5
    by name, also read as attributes: ``t`` (s, the recorded steps) and per wheelset (columns)
    ``x``, ``force``, ``wheel_z``, ``rail_z``, ``rail_vz``, ``rail_az``, ``slab_z``, ``csl_z``,
    ``irregularity``; the car body's ``carbody_z``, ``carbody_az`` (NaN where the vehicle has
    none); ``iterations``, the contact Newton's per step."""

    summary: dict
    folder: Path | None
    histories: dict

    def __getattr__(self, name: str) -> np.ndarray:
        histories = self.__dict__.get("histories", {})
        if name in histories:
            return histories[name]
        raise AttributeError(f"Result has no {name!r}; the time histories are {', '.join(histories)}")

    @property
    def force_per_wheel(self) -> np.ndarray:
        """The wheel–rail force per wheel (N): half the wheelset's (docs/model.md)."""
        return self.force / WHEELS_PER_WHEELSET


def scenario_of(scenario: dict | str | Path | Scenario, settings: list[str] = ()) -> Scenario:
    """A checked :class:`Scenario` from a dict of TOML sections, a TOML path or a Scenario,
    with ``settings`` (``section.key=value``, as ``vtim run --set``)."""
    if isinstance(scenario, Scenario):
        if settings:
            raise TypeError("settings apply to a dict or a TOML file, not to a Scenario (use dataclasses.replace)")
        return scenario
    if isinstance(scenario, dict):
        return from_dict(apply_settings(scenario, settings), source="scenario")
    if isinstance(scenario, (str, Path)):
        return from_toml(scenario, settings)
    raise TypeError(f"scenario = {scenario!r} is not allowed: a dict of TOML sections, a TOML path or a Scenario")


def read(folder: str | Path, summary: dict | None = None) -> Result:
    """The :class:`Result` of a result folder (``vtim run``'s, complete or not)."""
    import json

    folder = Path(folder)
    if summary is None:
        path = folder / "summary.json"
        summary = json.loads(path.read_text()) if path.exists() else {}
    with h5py.File(folder / "results.h5", "r") as f:
        histories = {name: f[name][:] for name in (*RECORD_FIELDS, *SCALARS)}
    return Result(summary=summary, folder=folder, histories=histories)


def simulate(scenario: dict | str | Path | Scenario = None, *, out: str | Path | None = None,
             settings: list[str] = (), progress: bool = False) -> Result:
    """Run ``scenario`` (default: the built-in one) and return its :class:`Result`.

    ``out``: a new result folder to keep (results.h5, summary.json and, if the scenario asks,
    the plots); None: a temporary folder, removed once the arrays are read (no plots drawn).
    ``progress``: show the progress bar on stderr."""
    chosen = scenario_of({} if scenario is None else scenario, settings)
    if out is not None:
        summary = run(chosen, Path(out), progress=progress)
        return read(out, summary)
    with tempfile.TemporaryDirectory(prefix="vtim_api_") as tmp:
        summary = run(replace(chosen, plots=False), Path(tmp) / "run", progress=progress)
        return replace(read(Path(tmp) / "run", summary), folder=None)
