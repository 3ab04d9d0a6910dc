"""Track irregularity probabilistic model (TIPM, MODEL.md §6, paper §4.2, Xu & Zhai 2017).

From a long record r(x) the TIPM replaces one long coupled run by a few short ones:

1. :func:`segment_psds` splits the record into N segments of equal length and estimates each
   segment's spatial PSD (``statistics.spatial_psd``, Welch) on one common frequency grid,
   optionally averaged over fractional-octave bands (``smoothing``) to cut estimator noise.
2. :func:`fit_distribution` fits, at every grid frequency, a lognormal (default) or gamma
   distribution to the N segment values by matching their sample mean and variance, and
   measures the fit (Kolmogorov–Smirnov distance per frequency).
3. :func:`draw_psds` draws Ñ ≪ N representative PSDs from the fitted distributions. The
   values at different frequencies are drawn through a Gaussian copula whose correlation is
   the empirical correlation of the segments' normal scores (a segment that is rough at one
   wavelength is rough at the others), or independently (``correlation="independent"``).
4. :func:`sample_profile` turns each drawn PSD into a random-phase sample: the table is made
   a :class:`~orchestrator.irregularity.Psd` by :func:`tabulated_psd` and handed to
   ``irregularity.generate_profile`` (seeded, IFFT).
5. :func:`run_tipm` writes each sample (and one stretch of the record for the long reference
   run) as a profile file, runs the coupled model on each in a subprocess (``vtim run``)
   through an executor (:class:`LocalExecutor`: local cores; the seam for a cluster), and
   compares PDFs and ensemble-average PSDs of four responses, long run against TIPM, with
   the cost of both (paper Figs. 7–8). ``vtim tipm`` is the command line for it.

Units: x, wavelengths in m; n in cycles/m; spatial PSDs in m²/(cycles/m); time PSDs in
unit²/Hz. See docs/tipm.md for the method, the choices and the demo figures.
"""
from __future__ import annotations

import argparse
import concurrent.futures
import dataclasses
import json
import math
import os
import shutil
import subprocess
import sys
import time
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Sequence

import numpy as np


class _Lazy:
    """A module imported on first use: ``vtim`` imports this file for every command (to
    register ``tipm``), so scipy.stats and the irregularity module load only when needed."""

    def __init__(self, name: str):
        self._name = name

    def __getattr__(self, attr):
        import importlib

        return getattr(importlib.import_module(self._name, __package__), attr)


irr = _Lazy(".irregularity")
st = _Lazy(".statistics")
_stats = _Lazy("scipy.stats")

__all__ = [
    "TipmError", "SegmentPsds", "PsdDistribution", "split_record", "segment_psds",
    "fit_distribution", "draw_psds", "tabulated_psd", "sample_profile", "run_profile",
    "Job", "JobResult", "LocalExecutor", "run_command", "scenario_toml",
    "RESPONSES", "read_responses", "compare", "TipmConfig", "run_tipm", "analyse", "markdown_table",
    "register", "main",
]


class TipmError(ValueError):
    """A TIPM input that cannot be used; the message says which and why."""


# --------------------------------------------------------------------------- segments, PSDs


@dataclass(frozen=True)
class SegmentPsds:
    """PSD estimates of N record segments on one grid.

    ``n`` (cycles/m, increasing, inside ``band``), ``psd`` (N × len(n), m²/(cycles/m)),
    ``lines`` (Welch lines averaged into each grid point; 1 without smoothing).
    """

    n: np.ndarray
    psd: np.ndarray
    lines: np.ndarray
    segment_length: float
    dx: float
    band: tuple[float, float]
    nperseg: int

    @property
    def n_segments(self) -> int:
        return int(self.psd.shape[0])


def _uniform(record: irr.IrregularityProfile) -> irr.IrregularityProfile:
    if record.is_uniform:
        return record
    x = record.x[0] + np.arange(record.x.size) * record.dx
    return irr.IrregularityProfile(x=x, r=np.interp(x, record.x, record.r), psd=record.psd,
                                   seed=record.seed, band=record.band,
                                   source=f"resampled({record.source or 'record'}, dx={record.dx:g})")


def split_record(record: irr.IrregularityProfile, n_segments: int) -> tuple[np.ndarray, float]:
    """The record's values cut into ``n_segments`` equal pieces: (array N × m, length m·dx in m).

    A non-uniformly sampled record is first interpolated (linearly) onto its mean spacing.
    Trailing points that do not fill a segment (fewer than N) are dropped.
    """
    if isinstance(n_segments, bool) or not isinstance(n_segments, (int, np.integer)) or n_segments < 2:
        raise TipmError(f"the number of segments must be a whole number >= 2, got {n_segments!r}")
    record = _uniform(record)
    m = record.r.size // int(n_segments)
    if m < 8:
        raise TipmError(f"{n_segments} segments of a {record.r.size}-point record would have {m} "
                        "points each; use fewer segments or a longer record")
    pieces = record.r[: m * n_segments].reshape(n_segments, m)
    return pieces, m * record.dx


def _octave_bands(n_lo: float, n_hi: float, fraction: float) -> np.ndarray:
    count = max(1, math.ceil(math.log2(n_hi / n_lo) / fraction - 1e-9))
    return n_lo * (n_hi / n_lo) ** (np.arange(count + 1) / count)


def segment_psds(record: irr.IrregularityProfile, n_segments: int, *, band: tuple[float, float],
                 nperseg: int | None = None, smoothing: float | None = 1 / 6) -> SegmentPsds:
    """Welch PSD of each of ``n_segments`` equal segments on a common grid (TIPM steps 1–2).

    ``band`` (λ_min, λ_max) in m: the wavelengths of interest; every segment must be at least
    λ_max long. ``nperseg`` (default: the smallest power of two covering λ_max, at most the
    segment) sets the Welch resolution 1/(nperseg·dx); Hann windows, 50 % overlap. Lines with
    1/λ_max ≤ n ≤ 1/λ_min are kept. ``smoothing`` (a fraction of an octave, e.g. 1/6; None or
    0 for the raw lines) averages the lines in each fractional-octave band; the grid point is
    the geometric mean of the band's lines, and empty bands are dropped.
    """
    lam_min, lam_max = (float(b) for b in band)
    if not 0 < lam_min < lam_max:
        raise TipmError(f"band must satisfy 0 < lambda_min < lambda_max, got {band!r}")
    pieces, seg_len = split_record(record, n_segments)
    dx = _uniform(record).dx
    if seg_len < lam_max * (1 - 1e-9):
        most = int(math.floor(record.length / lam_max))
        raise TipmError(
            f"segment length {seg_len:.4g} m (record {record.length:.4g} m / {n_segments} segments) "
            f"is shorter than the longest wavelength of interest {lam_max:g} m; use at most "
            f"{most} segments or a band with a smaller lambda_max")
    if lam_min < 2 * dx * (1 - 1e-9):
        raise TipmError(f"the record spacing dx={dx:g} m cannot hold wavelengths below {2 * dx:g} m; "
                        f"lambda_min={lam_min:g} m is too short")
    m = pieces.shape[1]
    if nperseg is None:
        nperseg = min(m, 1 << math.ceil(math.log2(lam_max / dx)))
    nperseg = int(nperseg)
    if not 8 <= nperseg <= m:
        raise TipmError(f"nperseg must lie between 8 and the segment's {m} points, got {nperseg}")
    n_lo, n_hi = 1.0 / lam_max, 1.0 / lam_min
    rows = []
    for piece in pieces:
        n, g = st.spatial_psd(piece, dx, nperseg=nperseg)
        rows.append(g)
    n = np.asarray(n)
    keep = (n >= n_lo * (1 - 1e-9)) & (n <= n_hi * (1 + 1e-9))
    if not np.any(keep):
        raise TipmError(f"no Welch line of resolution {1 / (nperseg * dx):.3g} 1/m falls in the band "
                        f"{lam_min:g}-{lam_max:g} m")
    n, g = n[keep], np.array(rows)[:, keep]
    lines = np.ones(n.size, dtype=int)
    if smoothing:
        fraction = float(smoothing)
        if not (math.isfinite(fraction) and 0 < fraction <= 4):
            raise TipmError(f"smoothing must be a fraction of an octave in (0, 4], got {smoothing!r}")
        edges = _octave_bands(n_lo, n_hi, fraction)
        which = np.clip(np.searchsorted(edges, n, side="right") - 1, 0, edges.size - 2)
        centres, values, counts = [], [], []
        for b in np.unique(which):
            sel = which == b
            centres.append(math.exp(np.mean(np.log(n[sel]))))
            values.append(g[:, sel].mean(axis=1))
            counts.append(int(sel.sum()))
        n, g, lines = np.array(centres), np.column_stack(values), np.array(counts)
    return SegmentPsds(n=n, psd=g, lines=lines, segment_length=seg_len, dx=dx,
                       band=(lam_min, lam_max), nperseg=nperseg)


# --------------------------------------------------------------------------- distributions

FAMILIES = ("lognormal", "gamma")


@dataclass(frozen=True)
class PsdDistribution:
    """Per-frequency distributions of the segment PSDs (TIPM step 3).

    ``mean``/``var``: sample mean and variance (ddof=1) of the N segment values at each
    frequency; the fitted distribution has exactly these moments. Lognormal: ln P ~ N(mu, s²)
    with s² = ln(1 + var/mean²), mu = ln(mean) − s²/2. Gamma: shape = mean²/var,
    scale = var/mean. ``scores`` (N × lines) are the segments' normal scores
    Φ⁻¹(F(P)), standardised per frequency, for the copula of :func:`draw_psds`. ``ks`` is the
    KS distance of the segment values from the fitted distribution at each frequency.
    """

    n: np.ndarray
    family: str
    mean: np.ndarray
    var: np.ndarray
    params: tuple[np.ndarray, np.ndarray]
    scores: np.ndarray
    ks: np.ndarray
    band: tuple[float, float]

    @property
    def std(self) -> np.ndarray:
        return np.sqrt(self.var)

    @property
    def n_segments(self) -> int:
        return int(self.scores.shape[0])

    def frozen(self, j: int):
        """scipy.stats frozen distribution at grid frequency index ``j``."""
        a, b = self.params
        if self.family == "lognormal":
            return _stats.lognorm(s=max(b[j], 1e-300), scale=math.exp(a[j]))
        return _stats.gamma(a=a[j], scale=b[j])

    def cdf(self, values: np.ndarray) -> np.ndarray:
        """F_j(values[..., j]) for every frequency j."""
        a, b = self.params
        values = np.asarray(values, dtype=float)
        if self.family == "lognormal":
            with np.errstate(divide="ignore", invalid="ignore"):
                z = (np.log(values) - a) / np.where(b > 0, b, np.inf)
            return _stats.norm.cdf(z)
        return _stats.gamma.cdf(values, a=a, scale=b)

    def ppf(self, u: np.ndarray) -> np.ndarray:
        """F_j⁻¹(u[..., j]) for every frequency j."""
        a, b = self.params
        if self.family == "lognormal":
            return np.exp(a + b * _stats.norm.ppf(u))
        return _stats.gamma.ppf(u, a=a, scale=b)

    @property
    def ks_critical(self) -> float:
        """Approximate 5 % critical KS distance with fitted parameters (Lilliefors, 0.886/√N)."""
        return 0.886 / math.sqrt(self.n_segments)


def fit_distribution(segments: SegmentPsds, family: str = "lognormal") -> PsdDistribution:
    """Fit ``family`` (lognormal or gamma) at each frequency by the method of moments."""
    if family not in FAMILIES:
        raise TipmError(f"distribution family must be one of {', '.join(FAMILIES)}, got {family!r}")
    p = np.asarray(segments.psd, dtype=float)
    if p.ndim != 2 or p.shape[0] < 2:
        raise TipmError("fitting needs the PSDs of at least 2 segments")
    if not np.all(np.isfinite(p)) or np.any(p <= 0):
        raise TipmError("segment PSDs must be finite and > 0 in the band (is the record flat there?)")
    mean = p.mean(axis=0)
    var = p.var(axis=0, ddof=1)
    if family == "lognormal":
        s2 = np.log1p(var / mean**2)
        params = (np.log(mean) - s2 / 2, np.sqrt(s2))
    else:
        tiny = np.maximum(var, 1e-30 * mean**2)
        params = (mean**2 / tiny, tiny / mean)
    dist = PsdDistribution(n=np.array(segments.n), family=family, mean=mean, var=var, params=params,
                           scores=np.zeros_like(p), ks=np.zeros(mean.size), band=segments.band)
    u = np.clip(dist.cdf(p), 1e-12, 1 - 1e-12)
    z = _stats.norm.ppf(u)
    z = z - z.mean(axis=0)
    sd = z.std(axis=0, ddof=1)
    scores = np.where(sd > 0, z / np.where(sd > 0, sd, 1.0), 0.0)
    ks = np.array([_stats.kstest(p[:, j], dist.frozen(j).cdf).statistic for j in range(mean.size)])
    return dataclasses.replace(dist, scores=scores, ks=ks)


CORRELATIONS = ("empirical", "independent")


def draw_psds(dist: PsdDistribution, n_samples: int, *, seed: int,
              correlation: str = "empirical") -> np.ndarray:
    """Ñ representative PSDs (Ñ × lines) drawn from the fitted distributions (TIPM step 4).

    Each draw is P_j = F_j⁻¹(Φ(z_j)). ``correlation="empirical"``: z = Σ_k w_k a_k / √(N−1)
    with w_k ~ N(0, 1) independent and a_k the N standardised normal scores of the segments,
    so every z_j is N(0, 1) and corr(z_i, z_j) is the segments' sample correlation (a
    Gaussian copula of rank ≤ N−1). ``"independent"``: the z_j are independent N(0, 1).
    Either way each P_j has the fitted distribution, hence the fitted mean and variance.
    ``numpy.random.default_rng(seed)``: the same seed gives the same draw.
    """
    if isinstance(n_samples, bool) or not isinstance(n_samples, (int, np.integer)) or n_samples < 1:
        raise TipmError(f"the number of samples must be a whole number >= 1, got {n_samples!r}")
    if correlation not in CORRELATIONS:
        raise TipmError(f"correlation must be one of {', '.join(CORRELATIONS)}, got {correlation!r}")
    rng = np.random.default_rng(seed)
    lines = dist.mean.size
    if correlation == "empirical":
        n_seg = dist.n_segments
        w = rng.standard_normal((int(n_samples), n_seg))
        z = w @ dist.scores / math.sqrt(n_seg - 1)
    else:
        z = rng.standard_normal((int(n_samples), lines))
    u = np.clip(_stats.norm.cdf(z), 1e-15, 1 - 1e-15)
    return np.maximum(dist.ppf(u), 1e-300)


# --------------------------------------------------------------------------- samples


def tabulated_psd(n, g, band: tuple[float, float], name: str = "tabulated") -> irr.Psd:
    """A :class:`~orchestrator.irregularity.Psd` from a table G(n) (m²/(cycles/m)) over ``band``.

    G is interpolated linearly in log n–log G between the table's points (exact for a power
    law between them), held constant from the outermost points to the band edges; the valid
    band is ``band`` (λ_min, λ_max) in m.
    """
    n = np.asarray(n, dtype=float)
    g = np.asarray(g, dtype=float)
    if n.ndim != 1 or n.shape != g.shape or n.size < 1:
        raise TipmError(f"a tabulated PSD needs 1-D n and G of one shape, got {n.shape}, {g.shape}")
    if not (np.all(np.isfinite(n)) and np.all(np.isfinite(g)) and np.all(n > 0) and np.all(g > 0)):
        raise TipmError("a tabulated PSD needs finite n > 0 and G > 0")
    if np.any(np.diff(n) <= 0):
        raise TipmError("a tabulated PSD needs strictly increasing n")
    lam_min, lam_max = (float(b) for b in band)
    ln, lg = np.log(n), np.log(g)

    def function(q):
        q = np.asarray(q, dtype=float)
        return np.exp(np.interp(np.log(np.maximum(q, 1e-300)), ln, lg))

    return irr.Psd(name, function, 1.0 / lam_max, 1.0 / lam_min,
                   f"tabulated PSD, {n.size} points, wavelengths {lam_min:g}-{lam_max:g} m",
                   breakpoints=tuple(float(v) for v in n))


def sample_profile(n, g, length: float, dx: float, *, seed: int,
                   band: tuple[float, float], name: str = "tipm") -> irr.IrregularityProfile:
    """A seeded random-phase sample (IFFT) of the tabulated PSD (n, g) over ``band``, on
    x = 0, dx, …, ≤ length (m): ``irregularity.generate_profile`` of :func:`tabulated_psd`."""
    return irr.generate_profile(tabulated_psd(n, g, band, name), length, dx, seed=seed, band=band)


def run_profile(values: np.ndarray, dx: float, *, x_start: float, ramp: float, band, psd=None,
                seed=None, source: str = "") -> irr.IrregularityProfile:
    """The profile a run reads: flat (r = 0) for x < x_start, where the wheelsets stand at
    t = 0, then ``values`` (sampled every dx from x_start on) faded in by a raised cosine over
    ``ramp`` m, so the run starts in static equilibrium without an impact."""
    values = np.asarray(values, dtype=float)
    k0 = int(math.ceil(x_start / dx - 1e-9))
    x = np.arange(k0 + values.size) * dx
    u = x[k0:] - x[k0]
    w = 0.5 * (1 - np.cos(np.pi * np.clip(u / ramp, 0.0, 1.0))) if ramp > 0 else np.ones(u.size)
    r = np.concatenate([np.zeros(k0), w * values])
    return irr.IrregularityProfile(x=x, r=r, psd=psd, seed=seed, band=band, source=source)


# --------------------------------------------------------------------------- executor seam


@dataclass(frozen=True)
class Job:
    """One coupled run: ``command`` (argv) writes its results into ``out`` (must not exist)."""

    name: str
    command: tuple[str, ...]
    out: Path


@dataclass(frozen=True)
class JobResult:
    job: Job
    returncode: int
    wall_s: float
    stdout: str
    stderr: str
    cpu_s: float | None = None

    @property
    def ok(self) -> bool:
        return self.returncode == 0


def run_command(scenario_path: Path, out: Path) -> tuple[str, ...]:
    """``vtim run SCENARIO --out OUT --no-progress`` with this interpreter."""
    return (sys.executable, "-m", "orchestrator.cli", "run", str(scenario_path), "--out", str(out),
            "--no-progress")


class LocalExecutor:
    """Runs jobs as subprocesses on the local cores (``workers``, default os.cpu_count()).

    This is the seam for other executors: anything with ``map(jobs, on_done=None) ->
    list[JobResult]`` (results in the order of ``jobs``; ``on_done(result)`` called as each
    finishes) can replace it, e.g. one that submits the same commands to a cluster queue.
    Each job is self-contained: a scenario TOML and a profile file with absolute paths, and
    an output folder, so only a shared file system is needed. Subprocesses are used because
    a process that ran pythonfmu FMUs may abort at exit and FMUs cannot be reloaded in one
    process from several paths.
    """

    def __init__(self, workers: int | None = None):
        if workers is None:
            workers = os.cpu_count() or 1
        if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
            raise TipmError(f"workers must be a whole number >= 1, got {workers!r}")
        self.workers = workers

    @staticmethod
    def _one(job: Job) -> JobResult:
        """Run one job; its CPU time (user + system) comes from os.wait4 on the child."""
        import tempfile

        started = time.perf_counter()
        with tempfile.TemporaryFile("w+") as out, tempfile.TemporaryFile("w+") as err:
            proc = subprocess.Popen(list(job.command), stdout=out, stderr=err, text=True)
            cpu = None
            try:
                _, status, usage = os.wait4(proc.pid, 0)
                proc.returncode = os.waitstatus_to_exitcode(status)
                cpu = usage.ru_utime + usage.ru_stime
            except (AttributeError, ChildProcessError):   # no wait4 on this platform
                proc.wait()
            wall = time.perf_counter() - started
            out.seek(0)
            err.seek(0)
            return JobResult(job, proc.returncode, wall, out.read(), err.read(), cpu)

    def map(self, jobs: Sequence[Job], on_done: Callable[[JobResult], None] | None = None) -> list[JobResult]:
        results: dict[int, JobResult] = {}
        with concurrent.futures.ThreadPoolExecutor(max_workers=self.workers) as pool:
            futures = {pool.submit(self._one, job): i for i, job in enumerate(jobs)}
            for future in concurrent.futures.as_completed(futures):
                result = future.result()
                results[futures[future]] = result
                if on_done is not None:
                    on_done(result)
        return [results[i] for i in range(len(jobs))]


# --------------------------------------------------------------------------- scenarios


def _toml_value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        value = float(value)
        if not math.isfinite(value):
            raise TipmError(f"cannot write the non-finite number {value!r} to a scenario")
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{json.dumps(str(k))} = {_toml_value(v)}" for k, v in value.items()) + "}"
    raise TipmError(f"cannot write {value!r} to a scenario")


def scenario_toml(scenario) -> str:
    """The TOML text of a :class:`~orchestrator.scenario.Scenario` (``vtim run`` reads it back)."""
    s = scenario
    tables = {
        "vehicle": {"model": s.vehicle, "parameters": s.vehicle_parameters, "build": s.vehicle_build},
        "track": {"fmu": s.track, "parameters": s.track_parameters},
        "run": {"speed_m_s": s.speed_m_s, "distance_m": s.distance_m, "dt_s": s.dt_s,
                "x_start_m": s.x_start_m, "coupling": s.coupling, "extrapolate": s.extrapolate,
                "mode": s.mode, **({} if s.duration_s is None else {"duration_s": s.duration_s})},
        "irregularity": s.irregularity,
        "output": {"every": s.output_every, "plots": s.plots},
        "contact": {"wheel_radius_m": s.wheel_radius_m},
    }
    lines = []
    for name, table in tables.items():
        lines.append(f"[{name}]")
        lines += [f"{key} = {_toml_value(value)}" for key, value in table.items()]
        lines.append("")
    return "\n".join(lines)


def _wheelset_span(scenario) -> float:
    """Distance from the first to the last wheelset of the built-in vehicles (m), else 0."""
    from fmu_vehicle.parameters import CarParams, TrainParams

    names = {f.name for f in dataclasses.fields(CarParams)}
    car_kw = {k: v for k, v in scenario.vehicle_parameters.items() if k in names}
    try:
        car = CarParams(**car_kw)
        if scenario.vehicle == "car":
            return float(car.wheelset_offsets[-1])
        if scenario.vehicle == "train":
            build = {k: v for k, v in scenario.vehicle_build.items() if k in ("n_cars", "car_length")}
            return float(TrainParams(car=car, **build).wheelset_offsets[-1])
    except (TypeError, ValueError) as exc:
        raise TipmError(f"vehicle parameters: {exc}") from None
    return 0.0


# --------------------------------------------------------------------------- responses


RESPONSES = {
    # key: (dataset, column or None, label, plot unit, factor SI → plot unit)
    "carbody_acceleration": ("carbody_az", None, "car-body acceleration", "m/s²", 1.0),
    "wheel_rail_force": ("force", 0, "wheel–rail force, wheelset 1", "kN", 1e-3),
    "rail_displacement": ("rail_z", 0, "rail displacement under wheelset 1", "mm", 1e3),
    "rail_acceleration": ("rail_az", 0, "rail acceleration under wheelset 1", "m/s²", 1.0),
}


def read_responses(folder: Path, *, x_from: float, x_to: float | None = None) -> tuple[dict, float]:
    """The four responses (SI) of a finished run while wheelset 1 is in [x_from, x_to] (m),
    and the sampling rate (Hz)."""
    import h5py

    path = Path(folder) / "results.h5"
    try:
        f = h5py.File(path, "r")
    except OSError as exc:
        raise TipmError(f"cannot read {path}: {exc}") from None
    with f:
        if not bool(f.attrs.get("complete", False)):
            raise TipmError(f"{path} is incomplete: {f.attrs.get('note', 'the run did not finish')}")
        t = f["t"][:]
        x = f["x"][:, 0]
        sel = (x >= x_from) & (x <= (np.inf if x_to is None else x_to))
        out = {}
        for key, (name, col, *_rest) in RESPONSES.items():
            data = f[name][:] if col is None else f[name][:, col]
            out[key] = data[sel]
    if sel.sum() < 16:
        raise TipmError(f"{path}: only {int(sel.sum())} samples after the lead-in; run longer")
    fs = 1.0 / float(np.median(np.diff(t)))
    return out, fs


def _pow2_floor(n: int) -> int:
    return 1 << int(math.floor(math.log2(max(n, 2))))


def compare(long: dict, samples: Sequence[dict], fs: float, *, band_hz=(1.0, 200.0),
            sample_points: int | None = None, reference_draws: int = 40, seed: int = 0,
            bins: int = 80) -> dict:
    """Long run against the TIPM ensemble for each response (finite ones only).

    KS distance between the long run's values and the pooled TIPM values; PSD ratio
    TIPM/long over ``band_hz`` (min/median/max over the lines) with Welch PSDs on a common
    grid (nperseg: a power of two ≤ half the shortest record), TIPM as the ensemble average.
    As a yardstick, ``reference`` gives the same numbers for Ñ random windows of the long run
    itself, each as long as a TIPM sample (median over ``reference_draws`` draws): what Ñ
    genuine stretches of the record achieve, with the 10–90 % range over the draws of the KS
    distance, of the median PSD ratio and of the RMS ratio. Also RMS (about the mean) and mean.
    """
    rng = np.random.default_rng(seed)
    shortest = min(min(len(s[k]) for s in samples) for k in RESPONSES)
    n_long = min(len(long[k]) for k in RESPONSES)
    nperseg = _pow2_floor(min(shortest, n_long) // 2)
    win = int(sample_points or shortest)
    table, curves = {}, {}
    for key in RESPONSES:
        a = np.asarray(long[key])
        parts = [np.asarray(s[key]) for s in samples]
        if not (np.all(np.isfinite(a)) and all(np.all(np.isfinite(p)) for p in parts)):
            continue
        pooled = np.concatenate(parts)
        f, p_long = st.welch_psd(a, fs, nperseg=nperseg)
        _, p_tipm = st.ensemble_average_psd(parts, fs, nperseg=nperseg)
        ratio = st.psd_ratio_band(f, p_tipm, p_long, band_hz)
        ref_ks, ref_ratio, ref_rms = [], [], []
        if a.size > win:
            for _ in range(reference_draws):
                starts = rng.integers(0, a.size - win + 1, size=len(parts))
                windows = [a[s0:s0 + win] for s0 in starts]
                ref_ks.append(st.ks_distance(a, np.concatenate(windows)))
                _, p_ref = st.ensemble_average_psd(windows, fs, nperseg=nperseg)
                r = st.psd_ratio_band(f, p_ref, p_long, band_hz)
                ref_ratio.append((r.min, r.median, r.max))
                ref_rms.append(float(np.std(np.concatenate(windows)) / np.std(a)))
        q = lambda v: [float(np.percentile(v, 10)), float(np.percentile(v, 90))]  # noqa: E731
        table[key] = {
            "ks": st.ks_distance(a, pooled),
            "psd_ratio": dataclasses.asdict(ratio),
            "rms_long": float(np.std(a)), "rms_tipm": float(np.std(pooled)),
            "mean_long": float(np.mean(a)), "mean_tipm": float(np.mean(pooled)),
            "reference": ({"ks": float(np.median(ref_ks)),
                           "psd_ratio_min": float(np.median([r[0] for r in ref_ratio])),
                           "psd_ratio_median": float(np.median([r[1] for r in ref_ratio])),
                           "psd_ratio_max": float(np.median([r[2] for r in ref_ratio])),
                           "ks_p10_p90": q(ref_ks), "psd_ratio_median_p10_p90": q([r[1] for r in ref_ratio]),
                           "rms_ratio_p10_p90": q(ref_rms), "draws": len(ref_ks)}
                          if ref_ks else None),
        }
        lo = min(a.min(), pooled.min())
        hi = max(a.max(), pooled.max())
        x_l, d_l = st.pdf(a, bins=bins, range=(lo, hi))
        x_t, d_t = st.pdf(pooled, bins=bins, range=(lo, hi))
        curves[key] = {"pdf_x": x_l, "pdf_long": d_l, "pdf_tipm": d_t, "f": f, "psd_long": p_long,
                       "psd_tipm": p_tipm}
    return {"nperseg": nperseg, "band_hz": list(band_hz), "responses": table, "curves": curves}


# --------------------------------------------------------------------------- plots


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _four_panels(curves: dict, path: Path, draw) -> Path:
    """The four responses in 2 × 2 panels, ``draw(ax, tag, curve, label, unit, factor)`` each."""
    plt = _plt()
    fig, axes = plt.subplots(2, 2, figsize=(10, 7.5))
    for ax, (tag, key) in zip(axes.ravel(), zip("abcd", RESPONSES)):
        if key not in curves:
            ax.set_axis_off()
            continue
        _, _, label, unit, factor = RESPONSES[key]
        draw(ax, tag, curves[key], label, unit, factor)
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_pdfs(curves: dict, path: Path) -> Path:
    """Paper Fig. 7 style: PDFs of the responses, long run against TIPM (2 × 2 panels)."""

    def draw(ax, tag, c, label, unit, factor):
        ax.plot(c["pdf_x"] * factor, c["pdf_long"] / factor, "k-", lw=1.4, label="long run (CCM-VTIM)")
        ax.plot(c["pdf_x"] * factor, c["pdf_tipm"] / factor, "r--", lw=1.4, label="TIPM-VTIM")
        ax.set_xlabel(f"{label} [{unit}]")
        ax.set_ylabel(f"PDF [1/{unit}]")
        ax.set_title(f"({tag})", loc="left")
        ax.grid(alpha=0.3)

    return _four_panels(curves, path, draw)


def plot_psds(curves: dict, path: Path, band_hz=(1.0, 200.0)) -> Path:
    """Paper Fig. 8 style: (ensemble-average) PSDs of the responses, long run against TIPM."""

    def draw(ax, tag, c, label, unit, factor):
        f = c["f"]
        sel = f > 0
        ax.loglog(f[sel], c["psd_long"][sel] * factor**2, "k-", lw=1.0, label="long run (CCM-VTIM)")
        ax.loglog(f[sel], c["psd_tipm"][sel] * factor**2, "r--", lw=1.0, label="TIPM-VTIM (ensemble average)")
        ax.axvspan(*band_hz, color="0.9", zorder=0)
        ax.set_xlabel("frequency [Hz]")
        ax.set_ylabel(f"PSD [{unit}²/Hz]")
        ax.set_title(f"({tag}) {label}", loc="left", fontsize=9)
        ax.grid(alpha=0.3, which="both")

    return _four_panels(curves, path, draw)


def plot_irregularity(segments: SegmentPsds, dist: PsdDistribution, drawn: np.ndarray, path: Path,
                      target: irr.Psd | None = None) -> Path:
    """The record's segment PSDs, the fitted per-frequency distribution, the drawn PSDs, and
    the fit quality (KS distance per frequency)."""
    plt = _plt()
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(12, 4.8), gridspec_kw={"width_ratios": [1.6, 1]})
    n = dist.n
    for row in segments.psd:
        ax1.loglog(n, row * 1e6, color="0.8", lw=0.5)
    lo, hi = (np.array([dist.frozen(j).ppf(q) for j in range(n.size)]) for q in (0.05, 0.95))
    ax1.fill_between(n, lo * 1e6, hi * 1e6, color="tab:blue", alpha=0.2, label="fitted 5–95 %")
    ax1.loglog(n, dist.mean * 1e6, "b-", lw=1.8, label=f"mean of {segments.n_segments} segments")
    for i, row in enumerate(drawn):
        ax1.loglog(n, row * 1e6, "-", lw=0.8, color="tab:red", alpha=0.7,
                   label=f"{len(drawn)} drawn representative PSDs" if i == 0 else None)
    if target is not None:
        ax1.loglog(n, target(n) * 1e6, "k:", lw=1.5, label=f"{target.name} (standard)")
    ax1.set_xlabel("spatial frequency n [1/m]")
    ax1.set_ylabel("PSD [mm²/(1/m)]")
    ax1.set_title(f"(a) segment PSDs ({segments.segment_length:g} m segments)", loc="left", fontsize=9)
    ax1.grid(alpha=0.3, which="both")
    ax1.legend(fontsize=8)
    ax2.semilogx(n, dist.ks, "b.-", lw=0.8, label=f"KS, {dist.family} fit")
    ax2.axhline(dist.ks_critical, color="r", ls="--", lw=1, label="≈5 % critical (0.886/√N)")
    ax2.semilogx(n, np.sqrt(dist.var) / dist.mean, "g.-", lw=0.8, label="coefficient of variation")
    ax2.set_xlabel("spatial frequency n [1/m]")
    ax2.set_title("(b) per-frequency fit", loc="left", fontsize=9)
    ax2.grid(alpha=0.3, which="both")
    ax2.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


# --------------------------------------------------------------------------- end to end


@dataclass(frozen=True)
class TipmConfig:
    """Settings of :func:`run_tipm` (defaults: a demo that runs in ~10 min on two cores).

    n_segments N, n_samples Ñ ≤ N; sample_length_m: run length of each TIPM sample (default
    the segment length); long_length_m: the stretch of the record (from its start) of the long
    reference run (default the whole record); band (λ_min, λ_max) m: wavelengths of interest
    (default the record's band, else 2–200 m), cut to what dt resolves at speed; lead_in_m:
    distance run before statistics start (default: wheelset span + ramp + 20 m); ramp_m: fade
    in of the irregularity; smoothing: fraction of an octave for the segment PSDs (0 = raw
    Welch lines); family: lognormal or gamma; correlation: empirical or independent; seed:
    of the draws and phases; workers: parallel runs; base: the scenario whose vehicle, track
    and coupling are used (default Scenario()).
    """

    n_segments: int = 40
    n_samples: int = 8
    sample_length_m: float | None = None
    long_length_m: float | None = None
    band: tuple[float, float] | None = None
    dt_s: float = 2e-4
    speed_m_s: float = 350 / 3.6
    lead_in_m: float | None = None
    ramp_m: float = 20.0
    smoothing: float = 1 / 6
    family: str = "lognormal"
    correlation: str = "empirical"
    seed: int = 0
    workers: int | None = None
    base: object = None
    band_hz: tuple[float, float] = (1.0, 200.0)


def _positive(name, value) -> float:
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise TipmError(f"{name} must be a number > 0, got {value!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise TipmError(f"{name} must be a number > 0, got {value!r}")
    return value


def _band_of_interest(record: irr.IrregularityProfile, config: TipmConfig, notes: list) -> tuple[float, float]:
    if config.band is not None:
        band = tuple(float(b) for b in config.band)
        if len(band) != 2 or not 0 < band[0] < band[1]:
            raise TipmError(f"band must be (lambda_min, lambda_max) with 0 < lambda_min < lambda_max, got {config.band!r}")
    elif record.band is not None:
        band = record.band
    else:
        band = (max(2.0, 2 * float(np.max(np.diff(record.x)))), 200.0)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        band = irr.check_resolvable(band, config.speed_m_s, config.dt_s, mode="cut")
    notes += [str(w.message) for w in caught]
    return band


def _band_limited_stretch(record: irr.IrregularityProfile, band, x0: float, length: float) -> np.ndarray:
    """Record values from x0 over ``length`` m, restricted to ``band`` where the record holds
    other wavelengths (FFT filters of irregularity.lowpass; high-pass = record − low-pass)."""
    profile = record
    lam_min, lam_max = band
    own = record.band
    if own is None or own[0] < lam_min * (1 - 1e-9):
        profile = irr.lowpass(profile, lam_min)
    if (own is None or own[1] > lam_max * (1 + 1e-9)) and lam_max < profile.length:
        long_waves = irr.lowpass(profile, lam_max)
        profile = irr.IrregularityProfile(x=profile.x, r=profile.r - long_waves.r, psd=profile.psd,
                                          seed=profile.seed, band=band, source=profile.source)
    k0 = int(round((x0 - profile.x[0]) / profile.dx))
    k1 = k0 + int(math.ceil(length / profile.dx)) + 1
    return profile.r[k0:k1]


def _job_seed(seed: int, i: int) -> int:
    return int(np.random.SeedSequence([int(seed), 7, i]).generate_state(1)[0])


def run_tipm(record: irr.IrregularityProfile, out: Path, config: TipmConfig = TipmConfig(), *,
             executor=None, progress: Callable[[str], None] = print, target: irr.Psd | None = None) -> dict:
    """TIPM end to end into the new folder ``out``; returns the report (also out/tipm.json).

    Writes profiles/, scenarios/, runs/<name>/ (each ``vtim run``), tipm_irregularity.png,
    tipm_pdf.png, tipm_psd.png, tipm_table.md and tipm.json. Raises :class:`TipmError` on bad
    input (before anything runs) and :class:`RuntimeError` if a run fails.
    """
    from .scenario import Scenario, ScenarioError, from_toml

    out = Path(out)
    if out.exists():
        raise TipmError(f"output folder {out} exists already; choose another --out")
    base = config.base if config.base is not None else Scenario()
    if base.mode != "moving":
        raise TipmError("the TIPM needs run.mode = 'moving' in the base scenario")
    n_seg, n_smp = config.n_segments, config.n_samples
    for name, value, least in (("segments", n_seg, 2), ("samples", n_smp, 1)):
        if isinstance(value, bool) or not isinstance(value, int) or value < least:
            raise TipmError(f"--{name} must be a whole number >= {least}, got {value!r}")
    if n_smp > n_seg:
        raise TipmError(f"--samples {n_smp} is more than --segments {n_seg}: the TIPM draws Ñ <= N "
                        "representative PSDs from N segments")
    speed = _positive("speed", config.speed_m_s)
    dt = _positive("dt", config.dt_s)
    ramp = float(config.ramp_m)
    if not (math.isfinite(ramp) and ramp >= 0):
        raise TipmError(f"ramp_m must be a number >= 0, got {config.ramp_m!r}")
    notes: list[str] = []
    if not record.is_uniform:
        notes.append(f"record resampled onto its mean spacing {record.dx:g} m")
        record = _uniform(record)
    band = _band_of_interest(record, config, notes)
    segments = segment_psds(record, n_seg, band=band, smoothing=config.smoothing)
    dist = fit_distribution(segments, config.family)
    other = fit_distribution(segments, "gamma" if config.family == "lognormal" else "lognormal")
    drawn = draw_psds(dist, n_smp, seed=config.seed, correlation=config.correlation)

    span = _wheelset_span(base)
    x_start = max(float(base.x_start_m), span + 1.0)
    lead_in = span + ramp + 20.0 if config.lead_in_m is None else float(config.lead_in_m)
    if not (math.isfinite(lead_in) and lead_in >= span + ramp):
        raise TipmError(f"lead_in_m = {config.lead_in_m!r} is too short: every wheelset must have passed "
                        f"the {ramp:g} m fade-in ({span:g} m wheelset span + ramp = {span + ramp:g} m)")
    sample_len = segments.segment_length if config.sample_length_m is None else _positive("length_m", config.sample_length_m)
    tail = 2.0
    long_len = record.length - tail if config.long_length_m is None else _positive("long_m", config.long_length_m)
    if long_len > record.length - tail + 1e-9:
        raise TipmError(f"long_m = {long_len:g} m is longer than the record ({record.length:g} m) "
                        f"less {tail:g} m of margin")
    if long_len <= lead_in + 1.0:
        raise TipmError(f"the long run ({long_len:g} m) must be longer than the lead-in ({lead_in:g} m)")

    out.mkdir(parents=True)
    try:
        for sub in ("profiles", "scenarios", "runs"):
            (out / sub).mkdir()
        progress(f"tipm: record {record.length / 1e3:.4g} km, dx {record.dx:g} m, band {band[0]:.4g}-{band[1]:.4g} m; "
                 f"{n_seg} segments of {segments.segment_length:.4g} m, {segments.n.size} frequencies; "
                 f"{n_smp} samples of {sample_len:.4g} m; long run {long_len:.4g} m; lead-in {lead_in:.4g} m")
        for note in notes:
            progress(f"tipm: note: {note}")

        def write(name: str, profile: irr.IrregularityProfile, distance: float) -> Job:
            ppath = (out / "profiles" / f"{name}.txt").resolve()
            irr.write_profile(profile, ppath)
            scenario = dataclasses.replace(
                base, speed_m_s=speed, distance_m=distance, duration_s=None, dt_s=dt, x_start_m=x_start,
                irregularity={"type": "file", "path": str(ppath), "r_unit": "mm"}, output_every=1, plots=False)
            spath = (out / "scenarios" / f"{name}.toml").resolve()
            spath.write_text(scenario_toml(scenario))
            try:
                from_toml(spath)  # validate before anything runs
            except ScenarioError as exc:
                raise TipmError(f"scenario {spath}: {exc}") from None
            return Job(name, run_command(spath, (out / "runs" / name).resolve()), (out / "runs" / name).resolve())

        jobs = [write("long", run_profile(_band_limited_stretch(record, band, record.x[0], long_len + tail), record.dx,
                                          x_start=x_start, ramp=ramp, band=band, psd=record.psd, seed=record.seed,
                                          source=f"record stretch 0-{long_len:g} m of {record.source}"), long_len)]
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            for i, g in enumerate(drawn):
                seed_i = _job_seed(config.seed, i)
                s = sample_profile(dist.n, g, lead_in + sample_len + tail, record.dx, seed=seed_i, band=band,
                                   name=f"tipm-{i + 1}")
                jobs.append(write(f"sample-{i + 1:02d}", run_profile(s.r, record.dx, x_start=x_start, ramp=ramp,
                                                                      band=band, psd=s.psd, seed=seed_i,
                                                                      source=s.source), lead_in + sample_len))
        for note in dict.fromkeys(str(w.message) for w in caught):
            progress(f"tipm: note: {note}")

        # FMUs are built once here: parallel runs would otherwise race to build them into the cache.
        from .run import resolve_fmu, track_options

        resolve_fmu(base.vehicle, base.vehicle_build)
        resolve_fmu(base.track, track_options(base))
    except BaseException:
        shutil.rmtree(out, ignore_errors=True)  # bad input leaves nothing behind
        raise

    executor = executor or LocalExecutor(config.workers)
    done = [0]

    def on_done(res: JobResult):
        done[0] += 1
        tail_msg = "" if res.ok else f" FAILED (exit {res.returncode}): {res.stderr.strip().splitlines()[-1:] or ''}"
        progress(f"tipm: [{done[0]}/{len(jobs)}] {res.job.name} finished in {res.wall_s:.1f} s{tail_msg}")

    progress(f"tipm: running {len(jobs)} coupled runs ({getattr(executor, 'workers', '?')} in parallel)")
    started = time.perf_counter()
    results = executor.map(jobs, on_done=on_done)
    elapsed = time.perf_counter() - started
    failed = [r for r in results if not r.ok]
    if failed:
        lines = "; ".join(f"{r.job.name}: {(r.stderr.strip().splitlines() or ['?'])[-1]}" for r in failed)
        raise RuntimeError(f"{len(failed)} of {len(results)} runs failed ({lines}); see {out / 'runs'}")

    (out / "jobs.json").write_text(json.dumps(
        {"elapsed_s": elapsed, "workers": getattr(executor, "workers", None),
         "jobs": [{"name": r.job.name, "out": str(r.job.out), "returncode": r.returncode, "wall_s": r.wall_s,
                   "cpu_s": r.cpu_s} for r in results]}, indent=2))
    fit = {
        "family": dist.family, "ks_median": float(np.median(dist.ks)), "ks_max": float(np.max(dist.ks)),
        "ks_critical_5pc": dist.ks_critical,
        "fraction_below_critical": float(np.mean(dist.ks < dist.ks_critical)),
        "other_family": other.family, "other_ks_median": float(np.median(other.ks)),
        "other_fraction_below_critical": float(np.mean(other.ks < other.ks_critical)),
        "cv_median": float(np.median(dist.std / dist.mean)),
        "record_variance_m2": float(np.var(record.r)),
        "mean_psd_variance_m2": float(np.sum(dist.mean * _cell_widths(dist.n, band))),
        "drawn_psd_variance_m2": [float(np.sum(g * _cell_widths(dist.n, band))) for g in drawn],
    }
    report = {
        "record": {"source": record.source, "length_m": record.length, "dx_m": record.dx, "band_m": list(band)},
        "config": {"segments": n_seg, "samples": n_smp, "segment_length_m": segments.segment_length,
                   "frequencies": int(segments.n.size), "nperseg": segments.nperseg, "smoothing_octave": config.smoothing,
                   "sample_length_m": sample_len, "long_length_m": long_len, "lead_in_m": lead_in,
                   "ramp_m": ramp, "x_start_m": x_start, "dt_s": dt, "speed_m_s": speed,
                   "family": config.family, "correlation": config.correlation, "seed": config.seed,
                   "band_hz": list(config.band_hz), "vehicle": base.vehicle, "coupling": base.coupling},
        "fit": fit, "notes": notes,
    }
    (out / "tipm.json").write_text(json.dumps(report, indent=2))
    plot_irregularity(segments, dist, drawn, out / "tipm_irregularity.png", target=target)
    return analyse(out)


def analyse(out: Path) -> dict:
    """Statistics, cost, plots and table of a finished TIPM folder (also ``vtim tipm --analyse``).

    Reads out/tipm.json (record, settings, fit), out/jobs.json (times of each run; if it is
    missing, a cost entry already in tipm.json is kept) and runs/*/results.h5, and rewrites
    tipm.json, tipm_pdf.png, tipm_psd.png and tipm_table.md. Lets the statistics be redone
    without running the model again.
    """
    out = Path(out)
    try:
        report = json.loads((out / "tipm.json").read_text())
    except (OSError, ValueError) as exc:
        raise TipmError(f"{out}: not a TIPM output folder (tipm.json: {exc})") from None
    c = report["config"]
    x_from = c["x_start_m"] + c["lead_in_m"]
    runs = out / "runs"
    names = ["long"] + [f"sample-{i + 1:02d}" for i in range(c["samples"])]
    long_resp, fs = read_responses(runs / "long", x_from=x_from)
    sample_resp = [read_responses(runs / name, x_from=x_from)[0] for name in names[1:]]
    band_hz = tuple(c.get("band_hz", (1.0, 200.0)))
    cmp = compare(long_resp, sample_resp, fs, band_hz=band_hz,
                  sample_points=int(round(c["sample_length_m"] / c["speed_m_s"] * fs)), seed=c["seed"])
    sums = [json.loads((runs / name / "summary.json").read_text()) for name in names]
    cost = dict(report.get("cost", {}))
    cost.update({"long_steps": sums[0]["steps"], "tipm_steps": int(sum(s["steps"] for s in sums[1:])),
                 "long_run_wall_s": sums[0]["wall_time_s"],
                 "tipm_run_wall_s": float(sum(s["wall_time_s"] for s in sums[1:]))})
    if (out / "jobs.json").exists():
        jobs = json.loads((out / "jobs.json").read_text())
        by_name = {j["name"]: j for j in jobs["jobs"]}
        cpu = [by_name[n]["cpu_s"] for n in names]
        cost.update({"long_wall_s": by_name["long"]["wall_s"],
                     "tipm_wall_s": float(sum(by_name[n]["wall_s"] for n in names[1:])),
                     "long_cpu_s": cpu[0],
                     "tipm_cpu_s": None if None in cpu[1:] else float(sum(cpu[1:])),
                     "elapsed_s": jobs["elapsed_s"], "workers": jobs["workers"]})
    cost["ratio_steps"] = cost["tipm_steps"] / cost["long_steps"]
    if cost.get("long_wall_s"):
        cost["ratio_wall"] = cost["tipm_wall_s"] / cost["long_wall_s"]
    cost["ratio_cpu"] = (cost["tipm_cpu_s"] / cost["long_cpu_s"]
                         if cost.get("tipm_cpu_s") is not None and cost.get("long_cpu_s") else None)
    report["comparison"] = {k: v for k, v in cmp.items() if k != "curves"}
    report["cost"] = cost
    plot_pdfs(cmp["curves"], out / "tipm_pdf.png")
    plot_psds(cmp["curves"], out / "tipm_psd.png", band_hz)
    (out / "tipm.json").write_text(json.dumps(report, indent=2))
    (out / "tipm_table.md").write_text(markdown_table(report))
    return report


def _cell_widths(n: np.ndarray, band) -> np.ndarray:
    """Widths of the cells around grid points n (midpoints in log n), clipped to the band."""
    lo, hi = 1.0 / band[1], 1.0 / band[0]
    if n.size == 1:
        return np.array([hi - lo])
    mids = np.sqrt(n[:-1] * n[1:])
    edges = np.concatenate([[lo], mids, [hi]])
    return np.diff(edges)


def markdown_table(report: dict) -> str:
    """The agreement and cost tables of a :func:`run_tipm` report, as Markdown."""
    cmp = report["comparison"]
    f_lo, f_hi = cmp["band_hz"]
    n_smp = report["config"]["samples"]
    lines = [
        f"| response | KS long–TIPM | KS, {n_smp} stretches of the long run: median [10–90 %] "
        f"| PSD ratio TIPM/long {f_lo:g}–{f_hi:g} Hz: min / median / max | median PSD ratio, stretches: "
        "median [10–90 %] | RMS long | RMS TIPM (ratio) | RMS ratio, stretches [10–90 %] |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for key, row in cmp["responses"].items():
        _, _, label, unit, factor = RESPONSES[key]
        r = row["psd_ratio"]
        ref = row["reference"]
        if ref and "ks_p10_p90" in ref:
            ks_ref = f"{ref['ks']:.3f} [{ref['ks_p10_p90'][0]:.3f}–{ref['ks_p10_p90'][1]:.3f}]"
            ratio_ref = (f"{ref['psd_ratio_median']:.2f} [{ref['psd_ratio_median_p10_p90'][0]:.2f}–"
                         f"{ref['psd_ratio_median_p10_p90'][1]:.2f}]")
            rms_ref = f"[{ref['rms_ratio_p10_p90'][0]:.2f}–{ref['rms_ratio_p10_p90'][1]:.2f}]"
        else:
            ks_ref = ratio_ref = rms_ref = "–"
        lines.append(
            f"| {label} | {row['ks']:.3f} | {ks_ref} | {r['min']:.2f} / {r['median']:.2f} / {r['max']:.2f} "
            f"({r['lines']} lines) | {ratio_ref} | {row['rms_long'] * factor:.4g} {unit} "
            f"| {row['rms_tipm'] * factor:.4g} {unit} ({row['rms_tipm'] / row['rms_long']:.2f}) | {rms_ref} |")
    c = report["cost"]

    def fmt(v, spec):
        return "–" if v is None else format(v, spec)

    lines += [
        "",
        "| cost | long run | TIPM (all samples) | ratio TIPM/long |",
        "|---|---|---|---|",
        f"| wall time per run process, summed (s) | {fmt(c.get('long_wall_s'), '.1f')} | "
        f"{fmt(c.get('tipm_wall_s'), '.1f')} | {fmt(c.get('ratio_wall'), '.3f')} |",
        f"| CPU time per run process, summed (s) | {fmt(c.get('long_cpu_s'), '.1f')} | "
        f"{fmt(c.get('tipm_cpu_s'), '.1f')} | {fmt(c.get('ratio_cpu'), '.3f')} |",
        f"| time steps | {c['long_steps']} | {c['tipm_steps']} | {c['ratio_steps']:.3f} |",
        "",
        f"Elapsed for all runs: {fmt(c.get('elapsed_s'), '.1f')} s with {c.get('workers')} workers. "
        f"\"Stretches\": the same statistics for {n_smp} random windows of the long run itself, each as "
        "long as a TIPM sample (what as many genuine stretches of the record give).",
        "",
    ]
    return "\n".join(lines)


# --------------------------------------------------------------------------- command line


def register(subparsers) -> argparse.ArgumentParser:
    """Add ``vtim tipm`` to the ``vtim`` command line."""
    p = subparsers.add_parser(
        "tipm", help="track irregularity probabilistic model: few short runs instead of one long one",
        description="TIPM (paper §4.2): split a long irregularity record into N segments, fit the "
                    "distribution of the segment PSDs at each frequency, draw M representative PSDs, "
                    "run the coupled model on a sample of each (in parallel) and on the record itself, "
                    "and compare PDFs and PSDs of car-body acceleration, wheel-rail force, rail "
                    "displacement and rail acceleration (plots, tipm_table.md, tipm.json). Default "
                    "input: the synthetic demo record (irregularity.synthetic_record).")
    src = p.add_mutually_exclusive_group()
    src.add_argument("--record", help="measured record: two columns x, r (see irregularity.read_profile)")
    src.add_argument("--demo", action="store_true", help="use the synthetic demo record (the default)")
    p.add_argument("--x-unit", help="x unit of --record (m, km, mm; default m or the file header)")
    p.add_argument("--r-unit", help="r unit of --record (mm or m; default mm or the file header)")
    p.add_argument("--demo-km", type=float, default=10.0, help="length of the demo record in km (default 10)")
    p.add_argument("--quality-length", type=float, default=500.0,
                   help="demo: correlation length of the track quality in m (default 500)")
    p.add_argument("--quality-sigma", type=float, default=0.3, help="demo: log-std of the track quality (default 0.3)")
    p.add_argument("--record-seed", type=int, default=0, help="demo: seed of the record (default 0)")
    p.add_argument("--segments", type=int, default=40, help="N, number of segments (default 40)")
    p.add_argument("--samples", type=int, default=8, help="M (Ñ), number of representative PSDs and runs (default 8)")
    p.add_argument("--length-m", type=float, help="run length of each sample in m (default: the segment length)")
    p.add_argument("--long-m", type=float, help="length of the long reference run in m, from the record's start "
                                               "(default: the whole record)")
    p.add_argument("--band", type=float, nargs=2, metavar=("LMIN", "LMAX"),
                   help="wavelengths of interest in m (default: the record's band, else 2-200 m)")
    p.add_argument("--dt", type=float, default=2e-4, help="time step in s (default 2e-4)")
    p.add_argument("--speed-kmh", type=float, default=350.0, help="speed in km/h (default 350)")
    p.add_argument("--lead-in-m", type=float, help="distance before statistics start (default: span + ramp + 20 m)")
    p.add_argument("--ramp-m", type=float, default=20.0, help="fade-in length of the irregularity in m (default 20)")
    p.add_argument("--smoothing", type=float, default=1 / 6,
                   help="fractional-octave averaging of segment PSDs (default 1/6; 0 = raw Welch lines)")
    p.add_argument("--family", choices=FAMILIES, default="lognormal", help="per-frequency distribution (default lognormal)")
    p.add_argument("--correlation", choices=CORRELATIONS, default="empirical",
                   help="across frequencies: empirical Gaussian copula (default) or independent")
    p.add_argument("--seed", type=int, default=0, help="seed of the draws and the sample phases (default 0)")
    p.add_argument("--scenario", help="base scenario TOML (vehicle, track, coupling); its irregularity and "
                                      "run length are replaced")
    p.add_argument("--workers", type=int, help="parallel runs (default: the number of cores)")
    p.add_argument("--out", help="output folder to create (default runs/tipm-<time>)")
    p.add_argument("--analyse", metavar="DIR", help="only redo statistics, plots and table of the finished "
                                                  "TIPM folder DIR (no runs)")

    def one_line_error(message):
        sys.stderr.write(f"vtim tipm: error: {' '.join(str(message).split())}\n")
        sys.exit(2)

    p.error = one_line_error
    p.set_defaults(handler=main)
    return p


def main(args) -> int:
    """``vtim tipm``: the exit status (0 done, 1 a run failed; bad input raises TipmError → 2)."""
    import datetime

    from .scenario import Scenario, from_toml

    if args.analyse:
        report = analyse(Path(args.analyse))
        print(markdown_table(report))
        return 0
    if args.workers is not None and args.workers < 1:
        raise TipmError(f"--workers must be >= 1, got {args.workers}")
    target = None
    if args.record:
        record = irr.read_profile(args.record, x_unit=args.x_unit, r_unit=args.r_unit)
    else:
        if args.x_unit or args.r_unit:
            raise TipmError("--x-unit/--r-unit apply to --record only")
        record = irr.synthetic_record(_positive("--demo-km", args.demo_km), 0.25, args.record_seed,
                                      quality_sigma=args.quality_sigma, quality_length=args.quality_length)
        target = irr.psd("china-ballastless")
    base = from_toml(args.scenario) if args.scenario else Scenario()
    config = TipmConfig(
        n_segments=args.segments, n_samples=args.samples, sample_length_m=args.length_m,
        long_length_m=args.long_m, band=tuple(args.band) if args.band else None, dt_s=args.dt,
        speed_m_s=_positive("--speed-kmh", args.speed_kmh) / 3.6, lead_in_m=args.lead_in_m, ramp_m=args.ramp_m,
        smoothing=args.smoothing, family=args.family, correlation=args.correlation, seed=args.seed,
        workers=args.workers, base=base)
    out = Path(args.out) if args.out else Path("runs") / f"tipm-{datetime.datetime.now():%Y%m%d-%H%M%S}"
    say = lambda message: print(message, flush=True)  # noqa: E731
    try:
        report = run_tipm(record, out, config, progress=say, target=target)
    except RuntimeError as exc:
        print(f"vtim: run failed: {' '.join(str(exc).split())}", file=sys.stderr)
        return 1
    print(markdown_table(report))
    print(f"tipm: results in {out}/")
    return 0
