"""``summary.json``: the figures of a run, per wheelset and per wheel (docs/results.md)."""
from __future__ import annotations

import numpy as np

from .writer import RunningStats


def excitation_attrs(irregularity) -> dict:
    """``results.h5`` attributes for the plots: the irregularity's wavelength band
    ({"irregularity_band_m": [λ_min, λ_max]}, none for a perfect rail) and, for a random rail,
    its target spectrum ({"irregularity_psd": {"n": 1/m, "G": m²/(1/m)}})."""
    band = getattr(irregularity, "band", None)
    if band is None and hasattr(irregularity, "shortest_wavelength"):  # a measured record
        band = (irregularity.shortest_wavelength, irregularity.length)
    out = {} if band is None else {"irregularity_band_m": [float(band[0]), float(band[1])]}
    components = getattr(irregularity, "components", None)  # a random rail: its target spectrum
    if components:
        n = np.concatenate([np.geomspace(1 / c.band[1], 1 / c.band[0], 48) for c in components])
        psd = np.concatenate([c.spec(np.geomspace(1 / c.band[1], 1 / c.band[0], 48)) for c in components])
        if band is None:
            out["irregularity_band_m"] = [float(1 / n.max()), float(1 / n.min())]
        out["irregularity_psd"] = {"n": n.tolist(), "G": psd.tolist()}  # 1/m, m²/(1/m)
    return out


WHEELS_PER_WHEELSET = 2  # docs/model.md: the contact force is per wheelset (two wheels, the same δ)


def summary(scenario, steps: int, wall_time: float, stats: RunningStats, static_loads, peak_rss_mb: float) -> dict:
    """``summary.json``: the run, the force per wheelset and per wheel, the car body, the rail
    and slab, the contact losses (every key with its unit in docs/results.md)."""
    p0 = float(np.min(static_loads))
    has_car = stats.az_count > 0
    return {
        "distance_m": scenario.run_distance,
        "speed_m_s": scenario.speed_m_s,
        "dt_s": scenario.dt_s,
        "steps": steps,
        "wall_time_s": wall_time,
        "coupling": scenario.coupling,
        "vehicle": scenario.vehicle,
        "wheel_rail_force_max_N": stats.f_max,
        "wheel_rail_force_min_N": stats.f_min,
        "wheel_rail_force_per_wheel_max_N": stats.f_max / WHEELS_PER_WHEELSET,
        "wheel_rail_force_per_wheel_min_N": stats.f_min / WHEELS_PER_WHEELSET,
        "force_basis": "wheel_rail_force_*_N and static_wheelset_load_N are per wheelset (two wheels); "
                       "*_per_wheel_* and static_wheel_load_N per wheel, half of them (docs/model.md)",
        "wheel_rail_force_max_by_wheelset_N": _listed(stats.f_max_by_wheelset),
        "wheel_rail_force_per_wheel_max_by_wheelset_N": _listed(stats.f_max_by_wheelset, 1 / WHEELS_PER_WHEELSET),
        "carbody_acceleration_rms_m_s2": _rms(stats.az_sq, stats.az_count) if has_car else None,
        "carbody_acceleration_max_m_s2": stats.az_max if has_car else None,
        "rail_displacement_max_m": stats.rail_max,
        "rail_acceleration_rms_m_s2": _rms(stats.rail_az_sq, stats.rail_az_count),
        "rail_acceleration_max_m_s2": stats.rail_az_max if stats.rail_az_count else None,
        "rail_acceleration_mean_m_s2": stats.rail_az_sum / stats.rail_az_count if stats.rail_az_count else None,
        "slab_displacement_max_m": stats.slab_max,
        "contact_loss_fraction": stats.contact_loss_fraction,
        "contact_loss_first": stats.first_loss,
        "wheel_load_reduction_max": (p0 - stats.f_min) / p0,
        "statistics_from_m": scenario.statistics_start_m,
        "statistics_from_s": scenario.statistics_from_s,
        "statistics_from_rule": scenario.statistics_rule,
        "static_wheelset_load_N": [float(v) for v in static_loads],
        "static_wheel_load_N": [float(v) / WHEELS_PER_WHEELSET for v in static_loads],
        "peak_rss_mb": peak_rss_mb,
    }


def _rms(sum_of_squares: float, count: int) -> float | None:
    return float(np.sqrt(sum_of_squares / count)) if count else None


def _listed(values, factor: float = 1.0) -> list[float] | None:
    return None if values is None else [float(v) * factor for v in values]
