"""TIPM end to end (TIPM step 5): profiles of the drawn samples and of a stretch of the record,
one coupled run of each on the study engine (orchestrator.study.engine: Dask, each run a
``vtim run`` process), then the report."""
from __future__ import annotations

import dataclasses
import json
import math
import shutil
import time
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from .. import excitation as irr
from .common import TipmError
from .plots import plot_irregularity
from .report import analyse
from .sampling import band_limited_stretch, draw_psds, job_seed, run_profile, sample_profile, wheelset_span
from .statistics import _cell_widths, _uniform, fit_distribution, segment_psds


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
    of the draws and phases; workers: parallel runs on a local Dask cluster, or scheduler: the
    address of an existing one; base: the scenario whose vehicle, track and coupling are used
    (default Scenario()).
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
    scheduler: str | None = None
    base: object = None
    band_hz: tuple[float, float] = (1.0, 200.0)


def positive(name, value) -> float:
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


def run_tipm(record: irr.IrregularityProfile, out: Path, config: TipmConfig = TipmConfig(), *,
             progress: Callable[[str], None] = print, target: irr.Psd | None = None) -> dict:
    """TIPM end to end into the new folder ``out``; returns the report (also out/tipm.json).

    Writes profiles/, scenarios/, runs/<name>/ (each ``vtim run``), tipm_irregularity.png,
    tipm_pdf.png, tipm_psd.png, tipm_table.md and tipm.json. Raises :class:`TipmError` on bad
    input (before anything runs) and :class:`RuntimeError` if a run fails.
    """
    from ..errors import ScenarioError
    from ..scenario import Scenario, from_dict
    from ..study.engine import Case, CaseResult, open_client, run_cases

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
    speed = positive("speed", config.speed_m_s)
    dt = positive("dt", config.dt_s)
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

    span = wheelset_span(base)
    x_start = max(float(base.x_start_m), span + 1.0)
    lead_in = span + ramp + 20.0 if config.lead_in_m is None else float(config.lead_in_m)
    if not (math.isfinite(lead_in) and lead_in >= span + ramp):
        raise TipmError(f"lead_in_m = {config.lead_in_m!r} is too short: every wheelset must have passed "
                        f"the {ramp:g} m fade-in ({span:g} m wheelset span + ramp = {span + ramp:g} m)")
    sample_len = segments.segment_length if config.sample_length_m is None else positive("length_m", config.sample_length_m)
    tail = 2.0
    long_len = record.length - tail if config.long_length_m is None else positive("long_m", config.long_length_m)
    if long_len > record.length - tail + 1e-9:
        raise TipmError(f"long_m = {long_len:g} m is longer than the record ({record.length:g} m) "
                        f"less {tail:g} m of margin")
    if long_len <= lead_in + 1.0:
        raise TipmError(f"the long run ({long_len:g} m) must be longer than the lead-in ({lead_in:g} m)")

    out.mkdir(parents=True)
    try:
        for sub in ("profiles", "runs"):
            (out / sub).mkdir()
        progress(f"tipm: record {record.length / 1e3:.4g} km, dx {record.dx:g} m, band {band[0]:.4g}-{band[1]:.4g} m; "
                 f"{n_seg} segments of {segments.segment_length:.4g} m, {segments.n.size} frequencies; "
                 f"{n_smp} samples of {sample_len:.4g} m; long run {long_len:.4g} m; lead-in {lead_in:.4g} m")
        for note in notes:
            progress(f"tipm: note: {note}")

        def write(name: str, profile: irr.IrregularityProfile, distance: float) -> Case:
            ppath = (out / "profiles" / f"{name}.txt").resolve()
            irr.write_profile(profile, ppath)
            scenario = dataclasses.replace(
                base, speed_m_s=speed, distance_m=float(distance), duration_s=None, dt_s=dt, x_start_m=x_start,
                irregularity={"type": "file", "path": str(ppath), "r_unit": "mm"}, output_every=1, plots=False,
                statistics_from_m=0.0)  # the TIPM cuts its own lead-in (report.py)
            case = Case(name, scenario.to_dict())
            try:
                from_dict(case.scenario, source=name)  # validate before anything runs
            except ScenarioError as exc:
                raise TipmError(f"run {name}: {exc}") from None
            return case

        cases = [write("long", run_profile(band_limited_stretch(record, band, record.x[0], long_len + tail), record.dx,
                                          x_start=x_start, ramp=ramp, band=band, psd=record.psd, seed=record.seed,
                                          source=f"record stretch 0-{long_len:g} m of {record.source}"), long_len)]
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            for i, g in enumerate(drawn):
                seed_i = job_seed(config.seed, i)
                s = sample_profile(dist.n, g, lead_in + sample_len + tail, record.dx, seed=seed_i, band=band,
                                   name=f"tipm-{i + 1}")
                cases.append(write(f"sample-{i + 1:02d}", run_profile(s.r, record.dx, x_start=x_start, ramp=ramp,
                                                                      band=band, psd=s.psd, seed=seed_i,
                                                                      source=s.source), lead_in + sample_len))
        for note in dict.fromkeys(str(w.message) for w in caught):
            progress(f"tipm: note: {note}")

        # FMUs are built once here: parallel runs would otherwise race to build them into the cache.
        from ..run import resolve_fmu, track_options

        resolve_fmu(base.vehicle, base.vehicle_build, base.fmus, base.fmi)
        resolve_fmu(base.track, track_options(base), base.fmus, base.fmi)
    except BaseException:
        shutil.rmtree(out, ignore_errors=True)  # bad input leaves nothing behind
        raise

    done = []

    def on_done(res: CaseResult):
        done.append(res.id)
        failure = "" if res.ok else f" FAILED: {res.error}"
        progress(f"tipm: [{len(done)}/{len(cases)}] {res.id} finished in {res.wall_time_s or 0:.1f} s{failure}")

    with open_client(config.workers, config.scheduler, say=lambda m: progress(f"tipm: {m}")) as client:
        workers = sum(client.nthreads().values())
        progress(f"tipm: running {len(cases)} coupled runs ({workers} in parallel)")
        started = time.perf_counter()
        results = run_cases(cases, out / "runs", client, progress=False, on_done=on_done)
        elapsed = time.perf_counter() - started
    failed = [r for r in results if not r.ok]
    if failed:
        lines = "; ".join(f"{r.id}: {r.error}" for r in failed)
        raise RuntimeError(f"{len(failed)} of {len(results)} runs failed ({lines}); see {out / 'runs'}")

    (out / "jobs.json").write_text(json.dumps(
        {"elapsed_s": elapsed, "workers": workers,
         "jobs": [{"name": r.id, "out": str((out / "runs" / r.id).resolve()), "returncode": r.returncode,
                   "wall_s": r.wall_time_s, "cpu_s": r.cpu_s, "worker": r.worker} for r in results]}, indent=2))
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
