"""One coupled run from a scenario to a result folder (``vtim run``)."""
from __future__ import annotations

import difflib
import json
import os
import resource
import shutil
import signal
import tempfile
import time
import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np
from tqdm import tqdm

from . import plausibility
from .coupling.driver import Coupler, make_in_process_slave, open_pair
from .coupling.schemes import AUTO, PREFERRED, ContactFmu
from .errors import HostEnvironmentError, InterfaceError, RunError, ScenarioError, describe_os_error
from .fmus.build import SHIPPED, content_digest, ensure_built, variable_table
from .fmus.instance import interface_variables, not_settable, wrong_type
from .fmus.native_build import NATIVE, ensure_built_native
from .interrupts import Interrupted, Signals as _Signals
from .results import checkpoint, lock
from .results.plots import plot
from .results.summary import excitation_attrs, summary
from .results.writer import ResultWriter
from .scenario import Scenario, check_before_run, describe

STRETCH = 500
"""Steps made in one :meth:`Coupler.advance`: a signal or a due checkpoint waits at most that
long (≈ 15–50 ms)."""


def resolve_fmu(name: str, options: dict, kind: str = "python", fmi: int = 2) -> Path:
    """A built-in FMU name (built as ``kind``, ``python`` or ``native`` for FMI ``fmi``, or taken
    from the cache) or a path to an FMU file. A built-in FMU without a native build yet (the track)
    runs as pythonfmu, and a warning says so."""
    if name in SHIPPED and kind == "native":
        if name in NATIVE:
            return ensure_built_native(name, fmi, **options)
        warnings.warn(f"FMU {name!r} has no native build yet; it runs as pythonfmu (native: {', '.join(NATIVE)})")
    if name in SHIPPED:
        return ensure_built(name, **options)
    path = Path(name)
    if not path.exists():
        raise ScenarioError(f"FMU {name!r} is neither a built-in FMU ({', '.join(SHIPPED)}) nor an existing file")
    return path


def contact_twin(scenario: Scenario, folder: Path, irregularity=None):
    """The built-in track's twin with the contact inside, for :func:`~orchestrator.coupling.driver.open_pair`:
    ``(n, wheelset x at t = 0)`` → (the track FMU with contact for n wheelsets, built as
    ``run.fmus`` or taken from the cache; its parameters: the scenario's contact law and
    irregularity speed, and the scenario's rail (or ``irregularity``, one handed to the run) as a
    record written into ``folder``, which the FMU reads at initialisation)."""
    from .contact_track import RECORD, contact_track_parameters, irregularity_samples, record_bytes

    def make(n: int, x0: np.ndarray) -> tuple[Path, dict]:
        kind = "native" if scenario.fmus == "native" and "track-contact" in NATIVE else "python"
        path = resolve_fmu("track-contact", {"n_contacts": n}, scenario.fmus)  # (FMI 2.0: it reads its record file)
        record = folder / RECORD[kind]
        x, r = irregularity_samples(scenario, profile_behind_m(x0), irregularity)
        record.write_bytes(record_bytes(kind, x, r))
        return path, {**contact_track_parameters(scenario), "irregularity_file": str(record)}

    return make


def fmu_parameters(scenario, side: str) -> dict:
    """{name: FMI type} of the parameters of the scenario's vehicle or track FMU (built if needed)."""
    from fmpy import read_model_description

    fmu = (resolve_fmu(scenario.vehicle, scenario.vehicle_build, scenario.fmus, scenario.fmi) if side == "vehicle"
           else resolve_fmu(scenario.track, track_options(scenario), scenario.fmus, scenario.fmi))
    try:
        md = read_model_description(str(fmu), validate=False)
    except Exception as exc:  # fmpy raises bare Exceptions for broken files
        raise InterfaceError(f"{fmu} is not a readable FMU: {exc}") from None
    return {name: v.type for name, v in interface_variables(md).items() if v.causality == "parameter"}


def check_parameters(side: str, given: dict, known: dict) -> None:
    """Refuse ``given`` parameters that the FMU does not have (``known``: name -> FMI type, from
    :func:`fmu_parameters`) or of the wrong type, naming ``side.parameters.name``."""
    for name, value in given.items():
        if name not in known:
            close = difflib.get_close_matches(name, known, n=3)
            hint = f"; did you mean {', '.join(close)}?" if close else f"; see the {side} FMU's parameters"
            raise ScenarioError(f"{side}.parameters.{name} is not a parameter of the {side} FMU{hint}")
        wrong = wrong_type(known[name], value)
        if wrong:
            raise ScenarioError(f"{side}.parameters.{name} = {value!r} is not allowed: {wrong}")


def track_options(scenario: Scenario) -> dict:
    """Build options of the built-in track: enough contacts for the vehicle's wheelsets (and the
    train's compliance reach, docs/model.md "Sparse compliance")."""
    if scenario.vehicle == "train":
        reach = {k: v for k, v in scenario.vehicle_build.items() if k == "compliance_reach"}
        return {"n_contacts": 4 * scenario.vehicle_build.get("n_cars", SHIPPED["train"].options["n_cars"]), **reach}
    if scenario.vehicle == "moving-loads":
        return {"n_contacts": scenario.vehicle_build.get("n_loads", SHIPPED["moving-loads"].options["n_loads"])}
    return {}


def profile_behind_m(wheelset_x0) -> float:
    """How far behind x = 0 the rail profile must start: 30 m behind the rearmost wheelset at
    t = 0 (at least the 50 m that holds one car), so that a train of any length runs from the
    default start."""
    return max(50.0, 30.0 - float(min(np.asarray(wheelset_x0, dtype=float).tolist())))


def wheelset_span(scenario: Scenario, vehicle_fmu: Path) -> float:
    """:func:`profile_behind_m` for a vehicle FMU, read from its initialised outputs."""
    from .fmus.instance import FmuInstance
    from .interface import wheelset_names

    vehicle = FmuInstance(vehicle_fmu, "vehicle")
    try:
        n = int(vehicle.get_value("n_wheelsets"))
        vehicle.initialize(speed=scenario.vehicle_speed, x_start=scenario.x_start_m, **scenario.vehicle_parameters)
        vehicle.exit_initialization()
        return profile_behind_m(vehicle.real_getter(wheelset_names("wheelset", n, "x"))())
    finally:
        vehicle.free()


def peak_rss_mb() -> float:
    """The process's peak resident memory as the OS reports it (VmHWM, as ``/usr/bin/time``'s
    maximum resident set size), in MB of 2²⁰ bytes."""
    try:
        with open("/proc/self/status") as status:
            for line in status:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def parameter_defaults(variables) -> dict:
    """{name: start value} of the Real parameters among an FMU's (fmpy) or an in-process
    slave's (pythonfmu; read before any is set) variables: their defaults, which
    :mod:`plausibility` compares with."""
    out = {}
    for name, var in variables.items():
        causality = getattr(var.causality, "name", var.causality)
        kind = getattr(var, "type", type(var).__name__)
        start = var.start if var.start is not None else getattr(var, "getter", lambda: None)()
        if causality == "parameter" and kind == "Real" and start is not None:
            out[name] = float(start)
    return out


def _monolithic_cores(scenario: Scenario):
    """The vehicle and track cores of the built-in slaves, initialised in process, and their
    parameters' defaults (:func:`parameter_defaults`, vehicle and track)."""
    from fmu_track.vtim_track_slave import VtimTrack
    from fmu_vehicle.vtim_car_slave import VtimCar
    from fmu_vehicle.vtim_moving_loads_slave import VtimMovingLoads
    from fmu_vehicle.vtim_train_slave import VtimTrain

    classes = {"car": VtimCar, "train": VtimTrain, "moving-loads": VtimMovingLoads}
    if scenario.vehicle not in classes or scenario.track != "track":
        raise ScenarioError("coupling = 'monolithic' needs the built-in vehicle and track models")
    vehicle, by_name = make_in_process_slave(classes[scenario.vehicle], {}, scenario.vehicle_build)
    defaults = parameter_defaults(by_name)
    _set_parameters(by_name, "vehicle", {**scenario.vehicle_parameters, "speed": scenario.vehicle_speed,
                                         "x_start": scenario.x_start_m})
    vehicle.exit_initialization_mode()
    model = vehicle._model
    n = model.n_wheelsets
    track, names = make_in_process_slave(VtimTrack, {}, {"n_contacts": n, **{
        k: v for k, v in track_options(scenario).items() if k == "compliance_reach"}})
    defaults = (defaults, parameter_defaults(names))
    _set_parameters(names, "track", scenario.track_parameters)
    x = model.wheelset_x(0.0)
    for i in range(n):
        names[f"contact[{i + 1}].x"].setter(x[i])
        names[f"contact[{i + 1}].force"].setter(model.static_loads[i])
    track.exit_initialization_mode()
    return (model, track.model), defaults


def _check_folder(folder: Path) -> None:
    """Refuse a result folder that exists or cannot be made (a file on its path)."""
    if folder.exists() or folder.is_symlink():
        raise ScenarioError(f"result folder {folder} exists already; choose another --out")
    for parent in folder.parents:
        if parent.exists():
            if not parent.is_dir():
                raise ScenarioError(f"--out {folder} is not allowed: {parent} is a file, not a folder")
            if not os.access(parent, os.W_OK | os.X_OK):
                raise ScenarioError(f"--out {folder} is not allowed: folder {parent} is not writable")
            return


def _set_parameters(variables: dict, section: str, parameters: dict) -> None:
    """Set an in-process slave's parameters by name, refusing (as :meth:`FmuInstance.set_value`
    does for an FMU) unknown names, non-parameters and values of the wrong type."""
    settable = sorted(name for name, var in variables.items() if var.causality.name == "parameter")
    for name, value in parameters.items():
        var = variables.get(name)
        if var is None or var.causality.name != "parameter":
            what = "no such parameter" if var is None else f"{name} is a {var.causality.name}, not a parameter"
            raise ScenarioError(not_settable(section, name, value, what, settable))
        wrong = wrong_type(type(var).__name__, value)
        if wrong:
            raise ScenarioError(f"{section}.parameters.{name} = {value!r} is not allowed: {wrong}")
        var.setter(value)


def run(scenario: Scenario, folder: Path, *, progress: bool = True, irregularity=None,
        checkpoint_s: float | None = checkpoint.DEFAULT_INTERVAL_S, resume: dict | None = None) -> dict:
    """Run ``scenario`` and write results.h5, summary.json and plots into ``folder``.

    ``folder`` must not exist; it is created only once the FMUs have started and everything
    decidable before the first step was checked (:func:`scenario.check_before_run`), so bad
    input leaves nothing behind. A checkpoint is written every ``checkpoint_s`` of wall time
    (:mod:`orchestrator.results.checkpoint`); ``resume``, a loaded checkpoint, continues the run in
    ``folder`` from it. SIGINT/SIGTERM (after :func:`install_signal_handlers`) stop the run after
    the step under way: the results are flushed to it, marked incomplete, a checkpoint is
    written, and :class:`Interrupted` is raised.
    """
    folder = Path(folder)
    if resume is None:
        _check_folder(folder)
    else:
        lock.hold(folder, "--resume")
    hertz = scenario.hertz()
    pair = None
    fmus = {}
    if scenario.coupling == "monolithic":
        cores, defaults = _monolithic_cores(scenario)
        units = tuple({name: unit for name, (unit, _) in variable_table(package).items()}
                      for package in ("fmu_vehicle", "fmu_track"))  # (the built-in cores: the FMUs' units)
        x0 = cores[0].wheelset_x(0.0)
        would = []
    else:
        vehicle_fmu = resolve_fmu(scenario.vehicle, scenario.vehicle_build, scenario.fmus, scenario.fmi)
        track_fmu = resolve_fmu(scenario.track, track_options(scenario), scenario.fmus, scenario.fmi)
        with tempfile.TemporaryDirectory(prefix="vtim-rail-") as rail:  # (the contact twin's record, read at its start)
            pair = open_pair(vehicle_fmu, track_fmu, speed=scenario.vehicle_speed, x_start=scenario.x_start_m,
                             scheme=scenario.coupling, vehicle_parameters=scenario.vehicle_parameters,
                             track_parameters=scenario.track_parameters,
                             contact_twin=(contact_twin(scenario, Path(rail), irregularity)
                                           if scenario.track == "track" else None))
        fmus = {"vehicle": content_digest(vehicle_fmu), "track": content_digest(pair.track.path)}
        if scenario.coupling == AUTO and pair.scheme == ContactFmu.name:
            warnings.warn(f"coupling = 'auto': vehicle FMU {vehicle_fmu.name} has neither compliance outputs nor "
                          "state support, so it runs against the track FMU with the contact inside, by signal "
                          f"exchange ({ContactFmu.name}; its error: docs/scenario.md, \"Coupling schemes\")")
        scenario = replace(scenario, coupling=pair.scheme)  # "auto" resolved: summary.json names the scheme
        x0 = pair.accessors["veh_step"]()["x"]
        defaults = (parameter_defaults(pair.vehicle.variables), parameter_defaults(pair.track.variables))
        units = tuple({name: var.unit for name, var in inst.variables.items() if getattr(var, "unit", None)}
                      for inst in (pair.vehicle, pair.track))
        would = [cls.name for cls in PREFERRED if not cls.lacks(pair.vehicle, pair.track)]
    created = False
    identity = checkpoint.run_identity(describe(scenario), fmus, scenario.steps)
    try:
        checked = check_before_run(scenario, behind_m=profile_behind_m(x0), rear_x=float(min(x0.tolist())))
        irregularity = irregularity or checked
        if resume is None:
            # (the scenario's own rail: an irregularity handed in is the caller's, and may be stateful)
            plausibility.before_run(scenario, checked, defaults=defaults, units=units, would=would)
        if pair is None:
            coupler = Coupler("monolithic", hertz, irregularity, scenario.dt_s, cores=cores,
                              irregularity_speed=scenario.irregularity_speed)
        else:
            coupler = Coupler(scenario.coupling, hertz, irregularity, scenario.dt_s, pair=pair,
                              extrapolate=scenario.extrapolate, irregularity_speed=scenario.irregularity_speed)
        if resume is None:
            try:
                folder.mkdir(parents=True)
            except FileExistsError:  # another run took this folder since the check
                raise ScenarioError(f"result folder {folder} exists already; choose another --out") from None
            except OSError as exc:
                raise HostEnvironmentError(f"--out {folder} cannot be created: {exc.strerror or exc}") from None
            created = True
            writer = ResultWriter(folder / "results.h5", coupler.n,
                                  {"scenario": describe(scenario), checkpoint.IDENTITY_ATTR: identity,
                                   **excitation_attrs(irregularity), "statistics_from_m": scenario.statistics_start_m},
                                  statistics_from_s=scenario.statistics_from_s)
            first = 0
        else:
            checkpoint.check_resumable(folder, resume, identity, lambda k: recorded_rows(scenario, k))
            checkpoint.restore_coupler(coupler, resume["coupler"])
            writer = ResultWriter(folder / "results.h5", coupler.n, {}, statistics_from_s=scenario.statistics_from_s,
                                  resume=resume["writer"])
            first = resume["next_step"]
        saver = checkpoint.Checkpointer(folder, describe(scenario), checkpoint_s if coupler.checkpointable else None,
                                        identity)
    except BaseException:
        if pair:
            pair.free()
        if created:
            discard(folder)
        raise
    steps = scenario.steps
    bar = tqdm(total=steps, initial=first, disable=not progress, unit="step", mininterval=0.5,
               bar_format="{l_bar}{bar}| {n_fmt}/{total_fmt} steps [{elapsed}<{remaining}{postfix}]")
    started = time.perf_counter()
    done = shown = coupler.steps_done = first
    every = scenario.output_every
    watch = plausibility.Watch(coupler.static_loads, scenario.speed_m_s)
    _Signals.stepping = True
    try:
        while done < steps:  # in stretches of STRETCH steps
            count = min(steps - done, STRETCH)
            ends = np.arange(done + 1, done + count + 1)  # the steps' end indices k + 1
            coupler.advance(done, count, (ends % every == 0) | (ends == steps), writer.add)
            done += count
            watch.check(writer.stats)
            if _Signals.requested:
                break
            if saver.due():
                saver.save(done, coupler, writer)
            if done - shown >= 2000:
                bar.update(done - shown)
                shown = done
                bar.set_postfix_str(f"{done * scenario.dt_s * scenario.speed_m_s:.0f} m at "
                                    f"{scenario.speed_m_s * 3.6:.0f} km/h")
        wall = time.perf_counter() - started
        bar.update(done - shown)  # (where it stopped: the last step, or the one a signal stopped after)
        bar.set_postfix_str(f"{done * scenario.dt_s * scenario.speed_m_s:.0f} m at {scenario.speed_m_s * 3.6:.0f} km/h")
    except BaseException as exc:
        _Signals.stepping = False
        bar.update(coupler.steps_done - shown)  # (the bar stops where the run did)
        bar.close()
        where = f"stopped at step {coupler.steps_done + 1} of {steps}"
        failure = run_failure(exc)
        writer.close_failed(f"{where}: {failure or ' '.join(str(exc).split())}")
        if pair:
            pair.free()
        if failure is None:
            raise
        raise RunError(f"{where} (t = {coupler.steps_done * scenario.dt_s:.6g} s): {failure}; "
                       f"{folder / 'results.h5'} keeps the {writer.rows} rows written before, marked incomplete") from exc
    _Signals.stepping = False
    _Signals.after_steps = done == steps
    bar.close()
    if done < steps:  # SIGINT or SIGTERM: keep what was done, and a checkpoint to go on from
        name = signal.Signals(_Signals.requested).name
        if coupler.checkpointable:
            saver.save(done, coupler, writer)
        writer.close(False, note=f"incomplete: interrupted by {name} after step {done} of {steps}")
        if pair:
            pair.free()
        then = (f"go on with: vtim run --resume {folder}" if coupler.checkpointable else
                "no checkpoint to go on from (an FMU cannot serialise its state)")
        raise Interrupted(_Signals.requested,
                          f"interrupted ({name}) after step {done} of {steps}: {folder / 'results.h5'} holds "
                          f"every step up to it, marked incomplete; {then}")
    try:
        writer.close(True)
    except OSError as exc:
        writer.close_failed(f"the last rows could not be written: {describe_os_error(exc)}")
        raise RunError(f"after step {steps} of {steps}: {folder / 'results.h5'} could not be completed: "
                       f"{describe_os_error(exc)}; it is marked incomplete") from exc
    finally:
        if pair:
            pair.free()
    watch.check(writer.stats)  # (the last rows reached the statistics at the close)
    saver.remove()
    try:
        if scenario.plots:
            plot(folder)
        result = summary(scenario, steps, wall, writer.stats, coupler.static_loads, peak_rss_mb())  # (after the plots)
        result["contact_iterations_per_step"] = coupler.total_iterations / steps
        if resume is not None:
            result["resumed_at_step"] = first
        write_atomically(folder / "summary.json", json.dumps(result, indent=2))
    except OSError as exc:
        raise RunError(f"after the last step: {describe_os_error(exc)}; {folder / 'results.h5'} is complete, "
                       "summary.json or the plots are missing") from exc
    return result


def run_failure(exc: BaseException) -> str | None:
    """The one line of a fault during the steps that is to be raised as a RunError (an OSError
    such as a full disk, an FMU call that failed), or None for what is raised as it is (a
    RunError, which says where already; a signal; a defect of vtim)."""
    from .errors import FmuError

    if isinstance(exc, OSError):
        return describe_os_error(exc)
    if isinstance(exc, FmuError):
        return " ".join(str(exc).split())
    return None


def write_atomically(path: Path, text: str) -> None:
    """Write ``path`` through a temporary file beside it and a rename: never half a file."""
    partial = path.with_name(f".{path.name}.partial")
    try:
        partial.write_text(text)
        os.replace(partial, path)
    finally:
        partial.unlink(missing_ok=True)


def recorded_rows(scenario: Scenario, steps_done: int) -> int:
    """Rows results.h5 holds after ``steps_done`` steps: every ``output.every``-th and the last."""
    every = scenario.output_every
    return steps_done // every + (steps_done == scenario.steps and steps_done % every != 0)


def resume(folder: Path, *, progress: bool = True, checkpoint_s: float | None = checkpoint.DEFAULT_INTERVAL_S) -> dict:
    """Go on with the interrupted or killed run in ``folder`` from its last checkpoint."""
    state = checkpoint.load(folder)
    try:
        scenario = Scenario(**state["scenario"])
    except (TypeError, ValueError, KeyError) as exc:
        raise HostEnvironmentError(f"--resume {folder}: {checkpoint.FILE} holds no valid scenario ({exc}); "
                                   "it is refused") from None
    return run(scenario, folder, progress=progress, checkpoint_s=checkpoint_s, resume=state)


def discard(folder: Path) -> None:
    """Remove a result folder left by a run that failed on bad input."""
    shutil.rmtree(folder, ignore_errors=True)
