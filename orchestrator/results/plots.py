"""The plots of a run (``vtim run``): force, car-body acceleration and rail displacement, each
as a trace and a smoothed PSD, read back from ``results.h5``."""
from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np

from .writer import past_preliminary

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
