"""Results: time histories streamed to HDF5, the summary, and plots.

``results.h5`` holds one dataset per quantity, rows = recorded steps, columns = wheelsets,
written in chunks while the run goes (memory does not grow with distance). Its attribute
``complete`` is false until the run has finished, so an interrupted run leaves a readable
file that says it is incomplete.
"""
from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np

from .coupling import RECORD_FIELDS, StepData

SCALARS = {"t": "s", "carbody_az": "m/s²", "carbody_z": "m", "iterations": "-"}


class ResultWriter:
    """Buffers :class:`StepData` rows and appends them to resizable HDF5 datasets."""

    def __init__(self, path: Path, n: int, attrs: dict, chunk: int = 2048, statistics_from_s: float = 0.0):
        self.path, self.n, self.chunk = Path(path), n, chunk
        # Rows are appended once and never read back: a small chunk cache keeps memory flat.
        self.file = h5py.File(self.path, "w", rdcc_nbytes=64 * 1024)
        self.file.attrs["complete"] = False
        self.file.attrs["statistics_from_s"] = statistics_from_s  # where the summary statistics start
        for key, value in attrs.items():
            self.file.attrs[key] = json.dumps(value) if isinstance(value, (dict, list)) else value
        self.sets = {}
        for name, unit in {**RECORD_FIELDS, **SCALARS}.items():
            shape = (0, n) if name in RECORD_FIELDS else (0,)
            ds = self.file.create_dataset(name, shape=shape, maxshape=(None,) + shape[1:],
                                          chunks=(chunk,) + shape[1:], dtype="f8")
            ds.attrs["unit"] = unit
            self.sets[name] = ds
        self.buffer: list[StepData] = []
        self.rows = 0
        self.stats = RunningStats(statistics_from_s)

    def add(self, data: StepData) -> None:
        self.buffer.append(data)
        if len(self.buffer) >= self.chunk:
            self.flush()

    def flush(self) -> None:
        if not self.buffer:
            return
        block = {name: np.array([getattr(d, name) for d in self.buffer], dtype=float)
                 for name in {**RECORD_FIELDS, **SCALARS}}
        m = len(self.buffer)
        for name, values in block.items():
            ds = self.sets[name]
            ds.resize(self.rows + m, axis=0)
            ds[self.rows:] = values
        self.rows += m
        self.stats.update(block)
        self.buffer.clear()
        self.file.flush()

    def close(self, complete: bool, note: str = "") -> None:
        self.flush()
        self.file.attrs["complete"] = complete
        if note:
            self.file.attrs["note"] = note
        self.file.close()


def past_preliminary(t: np.ndarray, from_s: float) -> np.ndarray:
    """Which recorded end-of-step times ``t`` lie past the preliminary stage that ends at ``from_s``."""
    return t >= from_s * (1 - 1e-12)


class RunningStats:
    """Extremes and sums over the recorded steps from ``from_s`` on (the preliminary stage
    before it is left out), updated per written block."""

    def __init__(self, from_s: float = 0.0):
        self.from_s = from_s
        self.f_max, self.f_min = -np.inf, np.inf
        self.az_sq, self.az_max, self.az_count = 0.0, 0.0, 0
        self.rail_max = 0.0

    def update(self, block: dict) -> None:
        if self.from_s > 0:
            kept = past_preliminary(block["t"], self.from_s)
            if not kept.any():
                return
            block = {name: values[kept] for name, values in block.items()}
        force = block["force"]
        self.f_max = max(self.f_max, float(force.max()))
        self.f_min = min(self.f_min, float(force.min()))
        az = block["carbody_az"]
        az = az[np.isfinite(az)]
        self.az_sq += float(np.sum(az**2))
        self.az_count += az.size
        if az.size:
            self.az_max = max(self.az_max, float(np.max(np.abs(az))))
        self.rail_max = max(self.rail_max, float(np.max(block["rail_z"])))


def summary(scenario, steps: int, wall_time: float, stats: RunningStats, static_loads, peak_rss_mb: float) -> dict:
    """``summary.json`` with the INTERFACE.md keys."""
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
        "carbody_acceleration_rms_m_s2": float(np.sqrt(stats.az_sq / stats.az_count)) if has_car else None,
        "carbody_acceleration_max_m_s2": stats.az_max if has_car else None,
        "rail_displacement_max_m": stats.rail_max,
        "wheel_load_reduction_max": (p0 - stats.f_min) / p0,
        "statistics_from_m": scenario.statistics_from_m,
        "static_wheelset_load_N": [float(v) for v in static_loads],
        "peak_rss_mb": peak_rss_mb,
    }


def plot(folder: Path) -> list[Path]:
    """PNG plots of wheel–rail force, car-body acceleration and rail displacement versus
    distance, and their PSDs, from ``results.h5``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from scipy.signal import welch

    with h5py.File(folder / "results.h5", "r") as f:
        t = f["t"][:]
        scenario = json.loads(f.attrs["scenario"])
        # distance run: where wheelset 1 is, or in fixed-point mode how far the rail has moved
        x = scenario["x_start_m"] + scenario["speed_m_s"] * t
        preliminary_m = scenario.get("statistics_from_m", 0.0)
        from_s = float(f.attrs.get("statistics_from_s", 0.0))
        series = {
            "wheel_rail_force": (f["force"][:, 0] / 1e3, "wheel–rail force, wheelset 1 [kN]"),
            "carbody_acceleration": (f["carbody_az"][:], "car-body vertical acceleration [m/s²]"),
            "rail_displacement": (f["rail_z"][:, 0] * 1e3, "rail displacement under wheelset 1 [mm]"),
        }
    written = []
    fs = 1.0 / np.median(np.diff(t)) if t.size > 1 else 1.0
    for name, (values, label) in series.items():
        if not np.isfinite(values).any():
            continue
        fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(9, 6.5))
        ax1.plot(x, values, lw=0.6)
        if preliminary_m > 0:
            ax1.axvspan(scenario["x_start_m"], scenario["x_start_m"] + preliminary_m, color="grey", alpha=0.15,
                        label=f"first {preliminary_m:g} m: not in the summary statistics or the PSD")
            ax1.legend(loc="upper right", fontsize=8)
        ax1.set_xlabel("distance run [m] (position of wheelset 1 when moving)")
        ax1.set_ylabel(label)
        ax1.grid(alpha=0.3)
        kept = values[past_preliminary(t, from_s)]
        nper = min(len(kept), 2**14)
        if nper > 16:
            freq, psd = welch(kept - np.mean(kept), fs=fs, nperseg=nper)
            ax2.loglog(freq[1:], psd[1:], lw=0.7)
        ax2.set_xlabel("frequency [Hz]")
        ax2.set_ylabel("PSD [unit²/Hz]")
        ax2.grid(alpha=0.3, which="both")
        fig.tight_layout()
        path = folder / f"{name}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        written.append(path)
    return written
