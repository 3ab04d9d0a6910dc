"""The built-in track with the contact inside (fmu_track/vtim_track_contact_slave.py) set up for a
scenario: its parameters and the rail record it carries. ``vtim export`` bundles them in the
FMUs it writes; ``vtim run`` hands them to the track with contact when the ``contact-fmu``
scheme couples it (orchestrator/coupling/schemes.py).

The irregularity is built by the master's own code (:func:`orchestrator.scenario.make_irregularity`,
whatever ``[irregularity]`` type the scenario names), sampled every 1 cm (or a tenth of a step's
travel) over the stretch the run covers, so that whatever a scenario can describe runs in the
FMU unchanged; ``[contact]`` becomes the FMU's contact-law parameters, one per field of the law
the master builds.
"""
from __future__ import annotations

import dataclasses
import io

import numpy as np

from fmu_track.contact import Hertz

from .errors import ScenarioError
from .excitation.records import native_record_bytes
from .scenario import Scenario, make_irregularity

SAMPLE_DX_M = 0.01  # finest grid on which the irregularity is bundled in the track FMU (sample_spacing)
MAX_SAMPLES = 20_000_000  # rail samples a track with contact may carry: 320 MB of x and r, 200 km at 1 cm
RECORD = {"python": "irregularity.npz", "native": "irregularity.bin"}  # the record's file, by FMU kind


def sample_spacing(scenario: Scenario) -> float:
    """Spacing of the bundled rail samples (m): 1 cm, or a tenth of what the rail moves under a
    wheel in one step where that is more (the master reads the rail once per step)."""
    return max(SAMPLE_DX_M, 0.1 * scenario.speed_m_s * scenario.dt_s)


def irregularity_samples(scenario: Scenario, behind_m: float, irregularity=None) -> tuple[np.ndarray, np.ndarray]:
    """The scenario's rail irregularity (or ``irregularity``, one handed to the run) sampled
    (x, r in m) every 1 cm over the stretch the run covers, from ``behind_m`` behind x = 0 to
    50 m past the end: whatever the irregularity
    object is (sampled, reconstructed, analytic), its own ``at(x)`` gives the values, and the
    FMU interpolates linearly between them (exact for a profile on a grid that divides 1 cm's
    multiples, e.g. the generated 5 cm one; O(1 cm²·r'') otherwise)."""
    lo = -behind_m
    hi = scenario.x_start_m + scenario.run_distance + 50.0
    dx = sample_spacing(scenario)
    count = int(np.ceil((hi - lo) / dx)) + 1
    if count > MAX_SAMPLES:
        raise ScenarioError(f"the rail over the run's {hi - lo:,.0f} m at one sample per {dx * 100:g} cm is {count:,} "
                            f"samples ({count * 16 / 1e6:,.0f} MB), more than the limit of {MAX_SAMPLES:,} for a "
                            "system file (the track FMU with contact carries them): export or run a shorter "
                            "distance (run.distance_m)")
    irregularity = irregularity or make_irregularity(scenario, behind_m=behind_m)
    x = lo + dx * np.arange(count)
    return x, np.asarray(irregularity.at(x), dtype=float)


def irregularity_npz(x: np.ndarray, r: np.ndarray) -> bytes:
    """The bytes of a pythonfmu track's ``irregularity.npz`` (arrays x, r in m)."""
    buffer = io.BytesIO()
    np.savez(buffer, x=x, r=r)
    return buffer.getvalue()


def record_bytes(kind: str, x: np.ndarray, r: np.ndarray) -> bytes:
    """The rail record (x, r in m) as the track with contact of ``kind`` (python, native) reads it
    (:data:`RECORD`)."""
    return native_record_bytes(x, r) if kind == "native" else irregularity_npz(x, r)


def contact_start_values(scenario: Scenario) -> dict:
    """The scenario's ``[contact]`` as the track FMU's parameters: every field of the contact
    law the master builds for it (so a law's new fields flow through), but the wheel count."""
    hertz = scenario.hertz() if hasattr(scenario, "hertz") else Hertz(scenario.wheel_radius_m)
    return {f.name: getattr(hertz, f.name) for f in dataclasses.fields(hertz) if f.name != "wheels"}


def contact_track_parameters(scenario: Scenario) -> dict:
    """The scenario's parameters of the track with contact: the track's, the contact law's, the
    irregularity's speed (m/s; fixed-point runs) and the vehicle's (m/s, the first step's
    prediction of the wheels; 0 in fixed-point runs, where the wheels stand)."""
    return {**scenario.track_parameters, **contact_start_values(scenario),
            "irregularity_speed": scenario.irregularity_speed, "speed": scenario.vehicle_speed}
