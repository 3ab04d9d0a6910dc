"""The moving window (CCM) against a long fixed track: moving loads, and the rail acceleration under
the wheels."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from fmu_track.model import SlabTrack
from fmu_track.parameters import WindowParams

from .common import CAR_OFFSETS, P0, PLAIN_ENDS, SPEED, moving_loads_history
from .runs import coupled_scenario, run_scenario


# -- CCM against a long fixed track ---------------------------------------------------------------
def ccm_vs_fixed_moving_loads(distance: float = 300.0, fixed_length: float = 480.0, dt: float = 5e-4,
                              x_front: float = 40.0, with_doubled_buffer: bool = True,
                              reference_rear_m: float = 100.0) -> dict:
    """The paper car's four static loads at 350 km/h on the default slab track: CCM window
    against one fixed track covering the whole run, rail displacement under every load; and
    the CCM answer with the buffer L doubled. The fixed track starts ``reference_rear_m``
    behind the rear load (its buffer), so that its own rear end is far from the loads."""
    x = x_front + CAR_OFFSETS
    loads = np.full(4, P0)
    steps = int(distance / (SPEED * dt))
    cyclic = SlabTrack(x)
    z_cyclic = moving_loads_history(cyclic, x, loads, SPEED, dt, steps)
    fixed = SlabTrack(x, window=WindowParams(cyclic=False, fixed_track_length=fixed_length,
                                             buffer_length=reference_rear_m, **PLAIN_ENDS))
    z_fixed = moving_loads_history(fixed, x, loads, SPEED, dt, steps)
    out = {"distance": SPEED * dt * np.arange(1, steps + 1), "cyclic": z_cyclic, "fixed": z_fixed,
           "fixed_range": fixed.window_range,
           "shifts": cyclic.shifts, "buffer": cyclic.window.buffer_length}
    if with_doubled_buffer:
        doubled = SlabTrack(x, window=WindowParams(buffer_length=2 * WindowParams().buffer_length))
        out["doubled"] = moving_loads_history(doubled, x, loads, SPEED, dt, steps)
    return out




# -- rail acceleration: the moving window against a long fixed track ----------------------------------
def acceleration_spectrum(az: np.ndarray, dt: float) -> dict:
    """σ of a rail-acceleration record (its mean removed) and how its variance splits at
    0.8 × Nyquist: ``high`` = variance above (m²/s⁴), from the periodogram (Parseval)."""
    a = np.asarray(az, dtype=float) - np.mean(az)
    power = np.abs(np.fft.rfft(a)) ** 2
    f = np.fft.rfftfreq(a.size, dt)
    variance = float(np.var(a))
    return {"sigma": math.sqrt(variance), "high": variance * float(power[f >= 0.4 / dt].sum() / power.sum())}


def rail_acceleration_runs(folder: Path, *, distance: float, dt: float, fixed_track_m: float,
                           reference_rear_m: float, start_m: float) -> dict:
    """The default coupled case (monolithic) with the cyclic window against a long fixed track,
    rail acceleration under wheelset 1 after ``start_m``. Runs: window and fixed track with
    the defaults, and with the paper's Newmark (ρ∞ = 1); the window at Δt/2 and with the buffer
    L doubled; and the window as it was before issue 14 (Newmark, the absorbing zones' dashpots
    equal on every layer). Returns per run the records (x, az, force, rail_z of every
    wheelset, dt) and the :func:`acceleration_spectrum` of the acceleration."""
    import h5py

    newmark = {"rho_infinity": 1.0}
    fixed = {"cyclic": False, "fixed_track_length": fixed_track_m, "buffer_length": reference_rear_m, **PLAIN_ENDS}
    variants = {"window": ({}, dt), "fixed track": (fixed, dt), "window, Δt/2": ({}, dt / 2),
                "window, L × 2": ({"buffer_length": 2 * WindowParams().buffer_length}, dt),
                "window, Newmark": (newmark, dt), "fixed track, Newmark": ({**fixed, **newmark}, dt),
                "window, Newmark, equal dashpots": ({**newmark, "absorbing_by_mass": False}, dt)}
    out = {}
    for k, (name, (params, step)) in enumerate(variants.items()):
        run_folder = Path(folder) / f"run{k}"
        run_scenario(coupled_scenario(distance_m=distance, coupling="monolithic", dt_s=step, track_parameters=params),
                     run_folder)
        with h5py.File(run_folder / "results.h5", "r") as f:
            x, az = f["x"][:, 0], f["rail_az"][:, 0]
            record = {"x": x, "az": az, "force": f["force"][:], "rail_z": f["rail_z"][:], "dt": step}
        after = x - x[0] >= start_m
        record.update(acceleration_spectrum(az[after], step))
        out[name] = record
    return out
