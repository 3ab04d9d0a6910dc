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
    """Copies :class:`StepData` rows into a fixed buffer of ``chunk`` rows and appends it to
    resizable HDF5 datasets (one per quantity) when full: what the writer holds (the buffer,
    the file's chunk cache, :class:`RunningStats`) has one size for a run of any length.

    The buffer is one structured array whose fields are StepData's, in its order, so that a
    row is one assignment (13 numpy assignments cost 1.6 times as much); ``buffer[name]`` are
    its fields' views."""

    def __init__(self, path: Path, n: int, attrs: dict, chunk: int = 2048, statistics_from_s: float = 0.0,
                 resume: dict | None = None):
        self.path, self.n, self.chunk = Path(path), n, chunk
        self.rows_buffer = np.empty(chunk, dtype=[(name, "f8", (n,)) if name in RECORD_FIELDS else (name, "f8")
                                                  for name in StepData._fields])
        self.buffer = {name: self.rows_buffer[name] for name in StepData._fields}
        for values in self.buffer.values():  # (NaN now, so that its memory is resident from the start:
            values[...] = np.nan             # a short run holds as much as a long one)
        self.buffered = 0
        self.rows = 0
        self.stats = RunningStats(statistics_from_s)
        if resume is not None:  # a checkpoint's position (:meth:`state`): cut the file back to it
            self.file = h5py.File(self.path, "r+", rdcc_nbytes=64 * 1024)
            self.sets = {name: self.file[name] for name in self.buffer}
            self.rows = resume["rows"]
            for ds in self.sets.values():
                ds.resize(self.rows, axis=0)
            self.buffered = len(resume["buffer"]["t"])
            for name, values in resume["buffer"].items():
                self.buffer[name][:self.buffered] = values
            self.stats = resume["stats"]
            self.file.attrs["complete"] = False
            self.file.attrs.pop("note", None)
            return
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

    def state(self) -> dict:
        """The writer's position for a checkpoint: the rows in the file, the rows still
        buffered (not flushed, so that blocks and the statistics' sums come out as in an
        uninterrupted run) and the statistics; the file is flushed to disk first."""
        import copy

        self.file.flush()
        return {"rows": self.rows, "buffer": {name: values[:self.buffered].copy() for name, values in self.buffer.items()},
                "stats": copy.deepcopy(self.stats)}

    def add(self, data: StepData) -> None:
        i = self.buffered
        self.rows_buffer[i] = data
        self.buffered = i + 1
        if self.buffered == self.chunk:
            self.flush()

    def flush(self) -> None:
        m = self.buffered
        if not m:
            return
        block = {name: values[:m] for name, values in self.buffer.items()}
        for name, values in block.items():
            ds = self.sets[name]
            ds.resize(self.rows + m, axis=0)
            ds[self.rows:] = values
        self.rows += m
        self.stats.update(block)
        self.buffered = 0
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


def excitation_attrs(irregularity) -> dict:
    """``results.h5`` attributes naming the irregularity's wavelength band (for the plots'
    marks): {"irregularity_band_m": [λ_min, λ_max]}, or {} for a perfect rail."""
    band = getattr(irregularity, "band", None)
    if band is None and hasattr(irregularity, "shortest_wavelength"):  # a measured record
        band = (irregularity.shortest_wavelength, irregularity.length)
    return {} if band is None else {"irregularity_band_m": [float(band[0]), float(band[1])]}


WHEELS_PER_WHEELSET = 2  # MODEL.md §1: the contact force is per wheelset (two wheels, the same δ)


def summary(scenario, steps: int, wall_time: float, stats: RunningStats, static_loads, peak_rss_mb: float) -> dict:
    """``summary.json`` with the INTERFACE.md keys, and per-wheel forces beside the per-wheelset
    ones (README "Scenario reference")."""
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
                       "*_per_wheel_* and static_wheel_load_N per wheel, half of them (MODEL.md §1)",
        "carbody_acceleration_rms_m_s2": float(np.sqrt(stats.az_sq / stats.az_count)) if has_car else None,
        "carbody_acceleration_max_m_s2": stats.az_max if has_car else None,
        "rail_displacement_max_m": stats.rail_max,
        "wheel_load_reduction_max": (p0 - stats.f_min) / p0,
        "statistics_from_m": scenario.statistics_start_m,
        "statistics_from_rule": scenario.statistics_rule,
        "static_wheelset_load_N": [float(v) for v in static_loads],
        "static_wheel_load_N": [float(v) / WHEELS_PER_WHEELSET for v in static_loads],
        "peak_rss_mb": peak_rss_mb,
    }


PSD_FRACTION = 6  # PSDs in the plots: 1/6-octave smoothing (statistics.fractional_octave_psd)

PLOT_BINS = 1500  # line plots: the min and max of each of this many runs of points (envelope)
SERIES = {
    # file name: (dataset, wheelset column or None, quantity, unit, factor SI → unit)
    "wheel_rail_force": ("force", 0, "wheel–rail force, wheelset 1", "kN", 1e-3),
    "carbody_acceleration": ("carbody_az", None, "car-body vertical acceleration", "m/s²", 1.0),
    "rail_displacement": ("rail_z", 0, "rail displacement under wheelset 1", "mm", 1e3),
}


def _squared(unit: str) -> str:
    return f"({unit})²" if "/" in unit else f"{unit}²"


def response_psd(values: np.ndarray, fs: float, band_hz: tuple[float, float]):
    """The PSD the plots show: :func:`statistics.fractional_octave_psd` (1/6 octave) over
    ``band_hz``: (f, P, independent lines per band)."""
    from .statistics import fractional_octave_psd

    return fractional_octave_psd(values, fs, fraction=PSD_FRACTION, f_min=band_hz[0], f_max=band_hz[1])


def marks(scenario: dict, band_m) -> dict:
    """Frequencies (Hz) marked on the PSDs: the excitation band's edges v/λ_max and v/λ_min
    (``band_m`` of the irregularity, None if it has none) and, when the vehicle moves, the
    fastener-passing frequency v/spacing."""
    from fmu_track.parameters import TrackParams

    speed = float(scenario["speed_m_s"])
    out = {}
    if band_m is not None and speed > 0:
        out[f"excitation band edge v/λ_min = {speed / band_m[0]:.4g} Hz"] = speed / band_m[0]
        out[f"longest wave v/λ_max = {speed / band_m[1]:.3g} Hz"] = speed / band_m[1]
    if scenario.get("mode", "moving") == "moving" and speed > 0:
        spacing = float(scenario.get("track_parameters", {}).get("fastener_spacing", TrackParams().fastener_spacing))
        out[f"fastener passing v/{spacing:g} m = {speed / spacing:.4g} Hz"] = speed / spacing
    return out


def envelope(x: np.ndarray, y: np.ndarray, bins: int = PLOT_BINS) -> tuple[np.ndarray, np.ndarray]:
    """(x, y) thinned for a line plot: in each of ``bins`` equal runs of points the smallest and
    the largest y, in their order (a plot ~1000 pixels wide shows the same envelope, every peak
    included, as of all points; Agg draws 2·bins points instead of 100,000 or more)."""
    n = y.size
    if n <= 4 * bins:
        return x, y
    size = -(-n // bins)
    padded = np.full(size * bins, np.nan)
    padded[:n] = y
    blocks = padded.reshape(bins, size)
    usable = ~np.all(np.isnan(blocks), axis=1)
    start = np.arange(bins)[usable] * size
    blocks = blocks[usable]
    keep = np.unique(np.concatenate([start + np.nanargmin(blocks, axis=1), start + np.nanargmax(blocks, axis=1)]))
    return x[keep], y[keep]


def figures(folder: Path) -> dict:
    """Matplotlib figures of the plots (name → Figure), from ``results.h5``: each response versus
    the track position under wheelset 1, and its PSD after the start-up stage over the band
    of interest (from 1/T, T the record kept, to twice the highest marked frequency)."""
    from matplotlib.figure import Figure  # not pyplot: no GUI backend, no figure manager to close
    from matplotlib.ticker import NullLocator

    with h5py.File(folder / "results.h5", "r") as f:
        t = f["t"][:]
        scenario = json.loads(f.attrs["scenario"])
        from_s = float(f.attrs.get("statistics_from_s", 0.0))
        band_m = json.loads(f.attrs["irregularity_band_m"]) if "irregularity_band_m" in f.attrs else None
        data = {name: (f[ds][:] if col is None else f[ds][:, col]) * factor
                for name, (ds, col, _, _, factor) in SERIES.items()}
    speed = scenario["speed_m_s"]
    moving = scenario.get("mode", "moving") == "moving"
    # where wheelset 1 is on the track; in fixed-point mode the point of the rail profile under
    # the standing wheelset 1, the profile moving at the running speed
    x = scenario["x_start_m"] + speed * t
    x_label = ("position of wheelset 1 on the track [m]" if moving else
               "rail profile position under the standing wheelset 1 [m] (fixed-point: profile moves at v)")
    preliminary_m = from_s * speed
    fs = 1.0 / np.median(np.diff(t)) if t.size > 1 else 1.0
    kept = past_preliminary(t, from_s)
    duration = kept.sum() / fs
    lines = marks(scenario, band_m)
    f_hi = min(fs / 2, 2.0 * max(lines.values(), default=fs / 4))
    band_hz = (min(1.0 / duration, 0.5 * f_hi), f_hi) if duration > 0 else None
    out = {}
    for name, (_, _, quantity, unit, _) in SERIES.items():
        values = data[name]
        if not np.isfinite(values).any():
            continue
        fig = Figure(figsize=(9, 6.5))
        ax1, ax2 = fig.subplots(2, 1)
        # fixed margins (tight_layout would draw each figure once more to measure it)
        fig.subplots_adjust(left=0.1, right=0.97, bottom=0.08, top=0.95, hspace=0.32)
        ax1.plot(*envelope(x, values), lw=0.6)
        if preliminary_m > 0:
            x0 = scenario["x_start_m"]
            ax1.axvspan(x0, x0 + preliminary_m, color="grey", alpha=0.15,
                        label=f"first {preliminary_m:.4g} m: not in the summary statistics or the PSD")
            ax1.legend(loc="upper right", fontsize=8)
        if name == "wheel_rail_force":
            ax1.set_title("force per wheelset (two wheels); per wheel it is half (MODEL.md §1)", fontsize=9)
        ax1.set_xlabel(x_label)
        ax1.set_ylabel(f"{quantity} [{unit}]")
        ax1.grid(alpha=0.3)
        if band_hz is not None and kept.sum() >= 16 and np.all(np.isfinite(values[kept])):
            freq, psd, _ = response_psd(values[kept], fs, band_hz)
            ax2.loglog(freq, psd, lw=0.8, label=f"1/{PSD_FRACTION}-octave smoothed PSD of {duration:.3g} s")
            for (label, value), style in zip(lines.items(), ("--", ":", "-.")):
                if band_hz[0] <= value <= band_hz[1]:
                    ax2.axvline(value, color="k", ls=style, lw=0.8, label=label)
            ax2.set_xlim(*band_hz)
            ax2.legend(loc="lower left", fontsize=7)
            _plain_log_labels(ax2)
            # a PSD spans many decades: minor lines on its y axis are clutter (and ≈ 0.1 s to draw)
            ax2.yaxis.set_minor_locator(NullLocator())
        ax2.set_xlabel("frequency [Hz]")
        ax2.set_ylabel(f"PSD of {quantity.split(',')[0]} [{_squared(unit)}/Hz]")
        ax2.grid(alpha=0.3, which="both")
        out[name] = fig
    return out


def _plain_log_labels(ax) -> None:
    """Log-axis tick labels as plain numbers (1e-05, 0.1, 10), not mathtext (10⁻⁵): the
    mathtext parser costs the three figures of a run ≈ 0.2–0.4 s to build and parse."""
    from matplotlib.ticker import LogFormatter

    for axis in (ax.xaxis, ax.yaxis):
        axis.set_major_formatter(LogFormatter())
        axis.set_minor_formatter(LogFormatter(labelOnlyBase=False))


PNG_COMPRESSION = 1
"""zlib level of the PNG files (Pillow's default 6): ≈ 15 % larger files, written in a third
of the time (≈ 0.1 s of the three figures)."""


def plot(folder: Path) -> list[Path]:
    """Write :func:`figures` as PNG files into ``folder``."""
    written = []
    for name, fig in figures(folder).items():
        path = folder / f"{name}.png"
        fig.savefig(path, dpi=110, pil_kwargs={"compress_level": PNG_COMPRESSION})
        written.append(path)
    return written
