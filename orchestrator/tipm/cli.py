"""``vtim tipm``: the TIPM from the command line (imported for every ``vtim`` command, so it
imports nothing heavy until the command runs)."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .common import CORRELATIONS, FAMILIES, TipmError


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
    p.add_argument("--workers", type=int, help="parallel runs on a local Dask cluster (default: the number of cores)")
    p.add_argument("--scheduler", help="run on an existing Dask cluster: its scheduler's address, e.g. tcp://host:8786")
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

    from .. import excitation as irr
    from ..scenario import Scenario, from_toml
    from .execution import TipmConfig, positive, run_tipm
    from .report import analyse, markdown_table

    if args.analyse:
        report = analyse(Path(args.analyse))
        print(markdown_table(report))
        return 0
    if args.workers is not None and args.scheduler:
        raise TipmError("--workers and --scheduler exclude each other: the cluster at --scheduler has its own workers")
    if args.workers is not None and args.workers < 1:
        raise TipmError(f"--workers must be >= 1, got {args.workers}")
    target = None
    if args.record:
        record = irr.read_profile(args.record, x_unit=args.x_unit, r_unit=args.r_unit)
    else:
        if args.x_unit or args.r_unit:
            raise TipmError("--x-unit/--r-unit apply to --record only")
        record = irr.synthetic_record(positive("--demo-km", args.demo_km), 0.25, args.record_seed,
                                      quality_sigma=args.quality_sigma, quality_length=args.quality_length)
        target = irr.psd("china-ballastless")
    base = from_toml(args.scenario) if args.scenario else Scenario()
    config = TipmConfig(
        n_segments=args.segments, n_samples=args.samples, sample_length_m=args.length_m,
        long_length_m=args.long_m, band=tuple(args.band) if args.band else None, dt_s=args.dt,
        speed_m_s=positive("--speed-kmh", args.speed_kmh) / 3.6, lead_in_m=args.lead_in_m, ramp_m=args.ramp_m,
        smoothing=args.smoothing, family=args.family, correlation=args.correlation, seed=args.seed,
        workers=args.workers, scheduler=args.scheduler, base=base)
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
