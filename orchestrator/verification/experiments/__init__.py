"""Verification computations: each function computes one quantity by the model and its
reference by an independent route (a closed form, a second method, a long fixed track, the
monolithic scheme, the fixed-point excitation method) and returns both, with the histories a
plot needs. No pass/fail here: :mod:`orchestrator.verification.suite` applies the tolerances, and tests
can call these functions with their own.

Units are SI throughout. "Rail" is the combined rail line (two rails as one, MODEL.md §1).

The computations live in modules by concern; every name is importable from here as before:
:mod:`.common` (constants, moving loads), :mod:`.track` (closed forms, the layered track, slab
joints, the load's position), :mod:`.vehicle` (the car), :mod:`.window` (the moving window
against a long fixed track), :mod:`.runs` (coupled runs), :mod:`.irregularity` (spectra) and
:mod:`.coupled` (the whole coupled system in the frequency domain).
"""
from __future__ import annotations

from .common import (  # noqa: F401
    CAR_OFFSETS, CHINA_PIECES, G_ACC, P0, PLAIN_ENDS, SPEED, foundation_constants, moving_loads_history,
    rail_on_dense_pads)
from .track import (  # noqa: F401
    boef_static, fixed_track, fryba_steady_state, joint_to_continuous, joint_track, layered_harmonic,
    layered_moving_load, layered_static, layered_track_with_dense_pads, load_position, slab_joint)
from .vehicle import vehicle_frf, vehicle_harmonic_response  # noqa: F401
from .window import acceleration_spectrum, ccm_vs_fixed_moving_loads, rail_acceleration_runs  # noqa: F401
from .runs import (  # noqa: F401
    UNDAMPED_TRACK, coupled_scenario, harmonic_amplitudes, perfect_rail_at_speed, read_run, run_scenario,
    run_scenarios_in_parallel, scenario_toml, undamped_energy_history)
from .irregularity import chinese_octave_targets, octave_powers, octaves, psd_ensemble  # noqa: F401
from .coupled import RampedHarmonic, coupled_frf, coupled_harmonic_response  # noqa: F401
