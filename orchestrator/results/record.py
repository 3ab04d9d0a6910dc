"""The record of one communication point, as the coupling gives it to the results writer."""
from __future__ import annotations

from typing import NamedTuple

import numpy as np


class StepData(NamedTuple):
    """What one communication point gives the results writer (arrays per wheelset), in the
    order of the writer's row (:class:`~orchestrator.results.writer.ResultWriter` copies it in one
    assignment). The FMU outputs (wheel_z, the rail's and the car body's) may be views of the
    master's read buffers, valid until the next step: the writer copies them at once."""

    t: float
    x: np.ndarray
    force: np.ndarray
    wheel_z: np.ndarray
    rail_z: np.ndarray
    rail_vz: np.ndarray
    rail_az: np.ndarray
    slab_z: np.ndarray
    csl_z: np.ndarray
    irregularity: np.ndarray
    carbody_az: float
    carbody_z: float
    iterations: int


RECORD_FIELDS = {
    "x": "m", "force": "N", "wheel_z": "m", "rail_z": "m", "rail_vz": "m/s", "rail_az": "m/s²",
    "slab_z": "m", "csl_z": "m", "irregularity": "m",
}
