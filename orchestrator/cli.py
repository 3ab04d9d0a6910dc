"""The ``vtim`` command line: run a scenario, build the FMUs.

Exit status: 0 on success, 2 on bad input (one line on stderr saying why; no result folder
is left behind), 1 when a run fails part-way (the incomplete results.h5 is kept and says so),
130 / 143 on SIGINT / SIGTERM (results flushed to the last completed step, marked incomplete,
a checkpoint to ``--resume`` from). Warnings are one line, ``vtim: warning: …``. The unzipped
FMUs are removed from the temp folder before every exit.
The process leaves with ``os._exit`` after flushing, because pythonfmu FMUs that used numpy
can abort the interpreter's normal exit.
"""
from __future__ import annotations

import argparse
import datetime
import importlib
import importlib.util
import json
import os
import secrets
import signal
import sys
import warnings
from pathlib import Path

from .errors import RunError, describe_os_error
from .interrupts import Interrupted, install_signal_handlers, interrupt_requested


class _Parser(argparse.ArgumentParser):
    """argparse with a usage error as one line, ``vtim: error: …`` (exit 2), naming the command."""

    def error(self, message: str):
        print(f"vtim: error: {self.prog}: {' '.join(message.split())} (see {self.prog} --help)", file=sys.stderr)
        raise SystemExit(2)


def _parser(command: str | None = None) -> argparse.ArgumentParser:
    """The command line. ``command`` (the first argument) imports only the module of that
    command: ``vtim run`` (each case of a study is one) and ``vtim build`` import none of
    :data:`EXTRA_COMMANDS`; anything else (``--help``, a typo) gets them all."""
    parser = _Parser(
        prog="vtim",
        description="Vehicle–slab track interaction as an FMI 2.0 co-simulation (Xu, Chen & Zhai 2017).",
    )
    parser.add_argument("--version", action="version", version=f"vtim {_version()}")
    sub = parser.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="run a scenario (default: the paper's car and track at 350 km/h over 1 km)",
                         description="Run a coupled simulation and write results.h5, summary.json and plots "
                                     "into a new folder. Without SCENARIO the built-in default scenario runs.")
    run.add_argument("scenario", nargs="?", help="scenario TOML file (docs/scenario.md)")
    run.add_argument("--out", help="result folder to create (default: runs/<scenario>-<time>)")
    run.add_argument("--distance", type=float, help="override run.distance_m")
    run.add_argument("--coupling", help="override run.coupling (auto, feedthrough, rollback, contact-fmu, jacobi, gauss-seidel, "
                                        "monolithic; auto: the best scheme the two FMUs support)")
    run.add_argument("--fmus", choices=("python", "native"), help="override run.fmus: build the built-in FMUs "
                     "with pythonfmu (default) or in C, without Python at run time (docs/native-fmus.md)")
    run.add_argument("--fmi", type=int, choices=(2, 3), help="override run.fmi: the FMI version of the native "
                     "built-in FMUs (with --fmus native; default 2; FMU files given by path run in their own)")
    run.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE", dest="settings",
                     help="override a scenario key, typed as in TOML and checked like the file, e.g. "
                          "--set run.speed_kmh=300 --set track.parameters.pad_stiffness=6e7 (repeatable)")
    run.add_argument("--no-progress", action="store_true", help="no progress bar (for logs and batch jobs)")
    run.add_argument("--resume", metavar="DIR", help="go on with the interrupted or killed run in DIR from its last "
                                                     "checkpoint (bit-identical to an uninterrupted run)")
    run.add_argument("--checkpoint-every", type=float, metavar="SECONDS", default=None,
                     help="wall time between checkpoints (default 60; 0: none)")
    run.add_argument("--max-steps", type=int, metavar="N", help="allow a run of up to N steps (default limit "
                                                                "200,000,000; also run.max_steps)")
    build = sub.add_parser("build", help="build the shipped FMUs into a folder",
                           description="Build the shipped FMUs (track, car, train, moving-loads) with pythonfmu.")
    build.add_argument("names", nargs="*", help="FMUs to build (default: all)")
    build.add_argument("--dest", default="fmus", help="output folder (default: ./fmus)")
    build.add_argument("--n-contacts", type=int, help="track: number of contacts (default 4)")
    build.add_argument("--n-cars", type=int, help="train: number of cars (default 3)")
    build.add_argument("--n-loads", type=int, help="moving-loads: number of loads (default 4)")
    build.add_argument("--compliance-reach", type=int,
                       help="track (also --contact hertz: its compliance inputs), train: the compliance "
                            "entries exist for |j - k| <= it (default 3; docs/model.md \"Sparse compliance\")")
    build.add_argument("--native", action="store_true",
                       help="build native C FMUs, which need no Python at run time (docs/native-fmus.md); "
                            "default names: every model with a native build")
    build.add_argument("--fmi", default="2", metavar="{2,3}",
                       help="with --native: the FMI version (default 2; 3: arrays for the per-wheelset and "
                            "per-contact quantities, docs/native-fmus.md)")
    build.add_argument("--contact", choices=("hertz",),
                       help="track: the variant with the Hertz contact, irregularity and static offset inside "
                            "(track-contact.fmu, for FMI masters without vtim's coupling)")
    run.set_defaults(handler=_run)
    build.set_defaults(handler=_build)
    chosen = [command] if command in EXTRA_COMMANDS else [] if command in ("run", "build") else EXTRA_COMMANDS
    for name in chosen:
        importlib.import_module(EXTRA_COMMANDS[name]).register(sub)
    return parser


# The modules that add a subcommand, by its name: each has ``register(subparsers)``, which adds its
# parser and sets ``handler`` (a function of the parsed arguments returning the exit status).
EXTRA_COMMANDS = {name: module for name, module in (
    ("study", "orchestrator.study"), ("tipm", "orchestrator.tipm"), ("validate", "orchestrator.verification.cli"),
    ("export", "orchestrator.export")) if importlib.util.find_spec(module) is not None}


def _run(args) -> int:
    from dataclasses import replace

    from .errors import ScenarioError
    from .results import checkpoint
    from .run import resume, run
    from .scenario import check_before_run

    every = checkpoint.DEFAULT_INTERVAL_S if args.checkpoint_every is None else args.checkpoint_every
    if not (every >= 0 and every < float("inf")):
        raise ScenarioError(f"--checkpoint-every {args.checkpoint_every:g} is not allowed: a number of seconds >= 0")
    every = every or None
    if args.resume:
        given = [name for name, value in (("SCENARIO", args.scenario), ("--out", args.out), ("--distance", args.distance),
                                          ("--coupling", args.coupling), ("--fmus", args.fmus), ("--fmi", args.fmi), ("--max-steps", args.max_steps),
                                          ("--set", args.settings or None)) if value is not None]
        if given:
            raise ScenarioError(f"--resume {args.resume} takes the run's own scenario and folder; drop {', '.join(given)}")
        result = resume(Path(args.resume), progress=not args.no_progress, checkpoint_s=every)
        print(json.dumps(result, indent=2))
        print(f"results in {args.resume}/")
        return _late_signal(Path(args.resume))
    scenario = _scenario(args.scenario, args.settings)
    overrides = {}
    if args.distance is not None:
        if scenario.duration_s is not None:
            raise ScenarioError(f"--distance {args.distance:g} is not allowed: the scenario sets run.duration_s")
        overrides["distance_m"] = args.distance
    if args.coupling is not None:
        overrides["coupling"] = args.coupling
    if args.fmus is not None:
        overrides["fmus"] = args.fmus
    if args.fmi is not None:
        overrides["fmi"] = args.fmi
    if args.max_steps is not None:
        if args.max_steps < 1:
            raise ScenarioError(f"--max-steps {args.max_steps} is not allowed: a whole number >= 1")
        overrides["max_steps"] = args.max_steps
    if overrides:
        scenario = replace(scenario, **overrides)
        check_before_run(scenario)
    stem = Path(args.scenario).stem if args.scenario else "default"
    folder = Path(args.out) if args.out else Path("runs") / f"{stem}-{run_stamp()}"
    result = run(scenario, folder, progress=not args.no_progress, checkpoint_s=every)
    print(json.dumps(result, indent=2))
    print(f"results in {folder}/")
    return _late_signal(folder)


def _scenario(path: str | None, settings: list[str]):
    """The scenario file (or the built-in default) with the ``--set`` overrides."""
    from .scenario import Scenario, apply_settings, from_dict, from_toml

    if path:
        return from_toml(path, settings)
    return from_dict(apply_settings({}, settings), source="--set") if settings else Scenario()


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("vtim")
    except PackageNotFoundError:  # run from a source tree that is not installed
        return "unknown (not installed)"


def _late_signal(folder: Path) -> int:
    """0, or 128 + the signal when a SIGINT/SIGTERM came after the last step and an FMU call
    (freeing the FMUs) swallowed it: the run is complete, and one line says so."""
    return _swallowed_signal(f"after the last step: {folder}/results.h5 is complete") or 0


def _swallowed_signal(when: str) -> int | None:
    """128 + the signal, with the line ``vtim: interrupted (SIGINT) <when>``, if a SIGINT/SIGTERM
    was requested that an FMU call swallowed (or turned into its own error); else None."""
    signum = interrupt_requested()
    if signum is None:
        return None
    print(f"vtim: interrupted ({signal.Signals(signum).name}) {when}", file=sys.stderr)
    return 128 + signum


def run_stamp() -> str:
    """A run folder's unique suffix: local time to the microsecond and 4 random hex digits."""
    return f"{datetime.datetime.now():%Y%m%d-%H%M%S-%f}-{secrets.token_hex(2)}"


def _warning(message, category, filename, lineno, file=None, line=None) -> None:
    """Python warnings as one line, ``vtim: warning: …``."""
    print(f"vtim: warning: {' '.join(str(message).split())}", file=sys.stderr)


def _build(args) -> int:
    from .errors import BuildError
    from .fmus.build import SHIPPED, build_fmu
    from .fmus.native_build import NATIVE, build_native_fmu

    reach = {"compliance_reach": args.compliance_reach}
    options = {"track": {"n_contacts": args.n_contacts, **reach}, "train": {"n_cars": args.n_cars, **reach},
               "moving-loads": {"n_loads": args.n_loads}}
    options["track-contact"] = options["track"]
    names = args.names or [name for name in (NATIVE if args.native else SHIPPED) if name != "track-contact"]
    builder = build_native_fmu if args.native else build_fmu
    if args.contact:  # vtim build track --contact hertz
        if "track" not in names:
            raise ValueError("--contact hertz is a variant of the track: vtim build track --contact hertz")
        names = ["track-contact" if name == "track" else name for name in names]
    if args.fmi not in ("2", "3"):
        raise ValueError(f"--fmi {args.fmi} is not allowed; choose 2 or 3")
    if args.fmi != "2" and not args.native:
        raise ValueError(f"--fmi {args.fmi} is not allowed without --native; the pythonfmu FMUs are FMI 2.0")
    version = {"fmi": int(args.fmi)} if args.native else {}
    known, kind = (NATIVE, "native") if args.native else (SHIPPED, "shipped")
    unknown = [name for name in names if name not in known]
    if unknown:
        raise BuildError(f"unknown FMU {unknown[0]!r}; the {kind} FMUs are {', '.join(known)}")
    for option in ("n_contacts", "n_cars", "n_loads", "compliance_reach"):
        owners = [name for name in names if option in SHIPPED[name].options]
        if getattr(args, option) is not None and not owners:
            flag = "--" + option.replace("_", "-")
            has = [name for name, fmu in SHIPPED.items() if option in fmu.options and name != "track-contact"]
            raise BuildError(f"{flag} {getattr(args, option)} is not allowed for {', '.join(names)}: it is a build "
                             f"option of {' and '.join(has)} only")
    for name in names:
        chosen = {k: v for k, v in options.get(name, {}).items() if v is not None}
        try:
            print(builder(name, args.dest, **version, **chosen))
        except OSError as exc:
            from .errors import HostEnvironmentError

            raise HostEnvironmentError(f"--dest {args.dest} cannot take the FMUs: {describe_os_error(exc)}") from None
    return 0


def main(argv=None) -> None:
    argv = sys.argv[1:] if argv is None else list(argv)
    command = argv[0] if argv else None
    if command == "run":  # first: a signal during the imports below is handled too (study and
        install_signal_handlers()  # tipm keep Python's KeyboardInterrupt, which they turn into exit 130)
    warnings.showwarning = _warning
    if not os.environ.get("VTIM_DEBUG"):  # h5py's and HDF5's "Exception ignored" tracebacks of a file
        sys.unraisablehook = lambda unraisable: None  # closed on a full disk: the error was reported once
    try:
        args = _parser(command).parse_args(argv)
        status = args.handler(args)
    except BaseException as exc:
        status = _report(exc)
    finally:
        for signum in (signal.SIGINT, signal.SIGTERM):  # reported already: let nothing cut the clean-up
            signal.signal(signum, _remember if command == "run" else signal.SIG_IGN)
        fmi = sys.modules.get(f"{__package__}.fmus.instance")
        if fmi is not None:  # else nothing was unzipped (and fmpy need not be imported to say so)
            fmi.remove_extracted()
    if command == "run" and status == 0:  # a signal during the clean-up of a complete run
        status = _swallowed_signal("after the last step, while exiting: the run is complete") or 0
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(status)


def _remember(signum, frame) -> None:
    """SIGINT/SIGTERM during the clean-up before the exit: noted (for the exit status), not raised."""
    from .interrupts import Signals

    Signals.requested = signum


def _report(exc: BaseException) -> int:
    """Print one line for ``exc`` and return the exit status by its cause (module doc,
    docs/reliability.md): bad input or environment 2, a run failed part-way 1."""
    if isinstance(exc, Interrupted):
        print(f"vtim: {exc}", file=sys.stderr)
        return exc.status
    if isinstance(exc, SystemExit):  # --help (0); usage errors are one line already (_Parser.error)
        return exc.code if isinstance(exc.code, int) else 1
    status = _swallowed_signal("while the FMUs were being set up; nothing written")
    if status is not None:
        return status
    if isinstance(exc, KeyboardInterrupt):
        print("vtim: interrupted (SIGINT)", file=sys.stderr)
        return 130
    status, line = cause(exc)
    if status == 1 and not isinstance(exc, RunError) and os.environ.get("VTIM_DEBUG"):  # a defect: VTIM_DEBUG=1
        import traceback

        traceback.print_exception(exc)
    print(f"vtim: {'error' if status == 2 else 'run failed'}: {' '.join(line.split())}", file=sys.stderr)
    return status


def cause(exc: BaseException) -> tuple[int, str]:
    """(exit status, one line) of an exception by its cause, not its type: bad input and the
    environment (a path, a permission, free space, a corrupt or foreign file: OSError, a zip or
    HDF5 error, ValueError) are 2; a run that failed part-way (RunError) is 1; anything else is
    a defect of vtim, 1, with its type named."""
    import zipfile

    if isinstance(exc, RunError):
        return 1, str(exc)
    if isinstance(exc, ValueError):  # InputError and its family, and the checks of the libraries
        return 2, str(exc)
    if isinstance(exc, OSError):  # h5py's errors are OSErrors too
        return 2, describe_os_error(exc)
    if isinstance(exc, zipfile.BadZipFile):
        return 2, f"not a readable zip file (an FMU or a system file): {exc}"
    return 1, f"{type(exc).__name__}: {exc} (a defect of vtim; VTIM_DEBUG=1 shows where)"


if __name__ == "__main__":
    main()
