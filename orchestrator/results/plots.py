"""The plots of a run (``vtim run``): force per wheel, car-body acceleration, rail displacement
and acceleration, slab displacement and the irregularity, each as a trace, a zoomed stretch and
a smoothed PSD, read back from ``results.h5`` (docs/results.md)."""
from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np

from .writer import past_preliminary

PSD_FRACTION = 6  # PSDs in the plots: 1/6-octave smoothing (statistics.fractional_octave_psd)
PSD_DECADES = 6  # a PSD's y axis reaches this many decades below its peak, no further
ZOOM_M = 20.0  # the middle panel: this stretch of track after the statistics start, drawn in full

PLOT_BINS = 1500  # line plots: the min and max of each of this many runs of points (envelope)
SERIES = {
    # file name: (dataset, wheelset column or None, quantity, unit, factor SI → unit)
    "wheel_rail_force": ("force", 0, "wheel–rail force per wheel (half the wheelset's), wheelset 1", "kN", 0.5e-3),
    "carbody_acceleration": ("carbody_az", None, "car-body vertical acceleration", "m/s²", 1.0),
    "rail_displacement": ("rail_z", 0, "rail displacement under wheelset 1, downward", "mm", 1e3),
    "rail_acceleration": ("rail_az", 0, "rail acceleration under the moving wheelset 1, downward", "m/s²", 1.0),
    "slab_displacement": ("slab_z", 0, "slab displacement under wheelset 1, downward", "mm", 1e3),
    "irregularity": ("irregularity", 0, "rail irregularity under wheelset 1, downward", "mm", 1e3),
}
P2_BAND_HZ = (60.0, 75.0)
"""The P2 resonance (the wheelset bouncing on the track) of the built-in car on the built-in track,
where its force PSD peaks under short-wave excitation (examples/paper-fig8.toml). Marked on the
force and rail PSDs when the excitation band reaches it."""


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


def _psd_line(values: np.ndarray, fs: float, band: tuple[float, float]):
    """(f, P) of the 1/6-octave PSD as drawn: the first and last bins (half outside the band)
    dropped, and repeats of one value (bands too narrow to hold a second periodogram line)
    kept once, so that no staircase is drawn."""
    freq, psd, _ = response_psd(values, fs, band)
    freq, psd = freq[1:-1], psd[1:-1]
    keep = np.concatenate([[True], np.diff(psd) != 0]) if psd.size else np.zeros(0, bool)
    return freq[keep], psd[keep]


_SUPERSCRIPT = str.maketrans("-0123456789", "⁻⁰¹²³⁴⁵⁶⁷⁸⁹")


def power_of_ten(value: float, _position=None) -> str:
    """A decade's tick label as 10ⁿ in Unicode superscripts (10⁻⁵, 10²): the look of
    matplotlib's mathtext labels without their parser (≈ 0.4 s per figure)."""
    exponent = int(round(np.log10(value))) if value > 0 else 0
    return f"10{str(exponent).translate(_SUPERSCRIPT)}"


def _log_axes(ax, psd: np.ndarray) -> None:
    """10ⁿ ticks on both axes, no minor ticks on y, and the y range at most
    :data:`PSD_DECADES` below the peak."""
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter, NullLocator

    positive = psd[psd > 0]
    if positive.size:
        top = positive.max()
        ax.set_ylim(max(positive.min(), top * 10.0 ** -PSD_DECADES) / 2, top * 3)
    ax.yaxis.set_major_locator(LogLocator(base=10, numticks=8))
    ax.yaxis.set_minor_locator(NullLocator())
    for axis in (ax.xaxis, ax.yaxis):
        axis.set_major_formatter(FuncFormatter(power_of_ten))
    ax.xaxis.set_minor_formatter(NullFormatter())


def figures(folder: Path) -> dict:
    """Matplotlib figures of the plots (name → Figure), from ``results.h5``. Each has three
    panels: the response versus the track position under wheelset 1; :data:`ZOOM_M` of it after
    the statistics start, every step drawn; its PSD after the start-up stage over the band of
    interest (from 1/T, T the record kept, to twice the highest marked frequency). The
    irregularity's PSD is over spatial frequency, against the target spectrum of the scenario
    (``irregularity_psd`` in results.h5) where it has one."""
    from matplotlib.figure import Figure  # not pyplot: no GUI backend, no figure manager to close

    with h5py.File(folder / "results.h5", "r") as f:
        t = f["t"][:]
        scenario = json.loads(f.attrs["scenario"])
        from_s = float(f.attrs.get("statistics_from_s", 0.0))
        band_m = json.loads(f.attrs["irregularity_band_m"]) if "irregularity_band_m" in f.attrs else None
        target = json.loads(f.attrs["irregularity_psd"]) if "irregularity_psd" in f.attrs else None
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
    reaches_p2 = band_m is not None and speed > 0 and speed / band_m[0] >= P2_BAND_HZ[0]
    out = {}
    for name, (_, _, quantity, unit, _) in SERIES.items():
        values = data[name]
        if not np.isfinite(values).any() or (name == "irregularity" and not np.any(values)):
            continue
        fig = Figure(figsize=(9, 9))
        ax1, ax_zoom, ax2 = fig.subplots(3, 1, height_ratios=(1, 1, 1.3))
        # fixed margins, wide enough for the labels (a layout engine measures every text
        # again at each draw: 1.5 s per figure)
        fig.subplots_adjust(left=0.11, right=0.97, bottom=0.06, top=0.96, hspace=0.36)
        ax1.plot(*envelope(x, values), lw=0.6)
        x0 = scenario["x_start_m"]
        if preliminary_m > 0:
            ax1.axvspan(x0, x0 + preliminary_m, color="grey", alpha=0.15,
                        label=f"first {preliminary_m:.4g} m: not in the summary statistics or the PSD")
        zoom_from = x0 + preliminary_m
        zoom = (x >= zoom_from) & (x <= zoom_from + ZOOM_M)
        ax1.axvspan(zoom_from, min(zoom_from + ZOOM_M, x[-1]), color="C1", alpha=0.2, label="the middle panel")
        ax1.legend(loc="upper right", fontsize=8, framealpha=0.9)
        ax1.set_xlabel(x_label)
        ax1.set_ylabel(f"[{unit}]")
        ax1.set_title(quantity, fontsize=10)
        ax1.grid(alpha=0.3)
        ax_zoom.plot(x[zoom], values[zoom], lw=0.8, color="C1")
        ax_zoom.set_xlabel(x_label)
        ax_zoom.set_ylabel(f"[{unit}]")
        ax_zoom.grid(alpha=0.3)
        if name == "irregularity":
            _irregularity_psd(ax2, values[kept] * 1e-3, fs / speed if speed > 0 else None, target)
        elif band_hz is not None and kept.sum() >= 16 and np.all(np.isfinite(values[kept])):
            freq, psd = _psd_line(values[kept], fs, band_hz)
            ax2.loglog(freq, psd, lw=0.9, label=f"1/{PSD_FRACTION}-octave smoothed PSD of {duration:.3g} s")
            for (label, value), style in zip(lines.items(), ("--", ":", "-.")):
                if band_hz[0] <= value <= band_hz[1]:
                    ax2.axvline(value, color="k", ls=style, lw=0.8, label=label)
            if reaches_p2 and name in ("wheel_rail_force", "rail_displacement", "rail_acceleration") \
                    and band_hz[0] <= P2_BAND_HZ[0] and P2_BAND_HZ[1] <= band_hz[1]:
                ax2.axvspan(*P2_BAND_HZ, color="C3", alpha=0.15, label="P2 resonance band (built-in car and track)")
            ax2.set_xlim(*band_hz)
            ax2.legend(loc="lower left", fontsize=8, framealpha=0.9)
            _log_axes(ax2, psd)
            ax2.set_xlabel("frequency [Hz]")
            ax2.set_ylabel(f"PSD [{_squared(unit)}/Hz]")
        ax2.grid(alpha=0.3, which="major")
        out[name] = fig
    return out


def _irregularity_psd(ax, r_m: np.ndarray, per_m: float | None, target: dict | None) -> None:
    """The rail's spatial PSD (m²/(1/m)) from the record under wheelset 1 (``per_m`` samples per
    metre), against the target spectrum ``target`` ({"n": …, "G": …}) where there is one."""
    if per_m is None or r_m.size < 16 or not np.all(np.isfinite(r_m)):
        return
    length = r_m.size / per_m
    n_lo = 1.0 / length
    n_hi = per_m / 2
    if target is not None:
        n_lo, n_hi = max(n_lo, min(target["n"]) / 2), min(n_hi, 2 * max(target["n"]))
    if not n_lo < n_hi:  # the record kept is shorter than the target's longest wave: no band left
        ax.text(0.5, 0.5, f"no PSD: the {length:.3g} m kept are shorter than the target spectrum's "
                f"longest wave ({1 / n_hi:.3g} m)", ha="center", va="center", transform=ax.transAxes, fontsize=9)
        ax.set_xlabel("spatial frequency [1/m]")
        ax.set_ylabel("PSD [m²/(1/m)]")
        return
    n, psd = _psd_line(r_m, per_m, (n_lo, n_hi))
    ax.loglog(n, psd, lw=0.9, label=f"1/{PSD_FRACTION}-octave smoothed PSD of the {length:.4g} m kept")
    if target is not None:
        ax.loglog(target["n"], target["G"], "k--", lw=1.0, label="target spectrum")
        psd = np.concatenate([psd, target["G"]])
    ax.set_xlim(n_lo, n_hi)
    ax.legend(loc="lower left", fontsize=8, framealpha=0.9)
    _log_axes(ax, psd)
    ax.set_xlabel("spatial frequency [1/m]")
    ax.set_ylabel("PSD [m²/(1/m)]")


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
