"""One coupled run from a scenario to a result folder (``vtim run``)."""
from __future__ import annotations

import json
import os
import resource
import shutil
import signal
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
from tqdm import tqdm

from .coupling.driver import Coupler, make_in_process_slave, open_pair
from .errors import ScenarioError
from .fmus.build import SHIPPED, ensure_built
from .fmus.instance import not_settable, wrong_type
from .interrupts import Interrupted, Signals as _Signals
from .results import checkpoint
from .results.plots import plot
from .results.summary import excitation_attrs, summary
from .results.writer import ResultWriter
from .scenario import Scenario, check_before_run, describe

STRETCH = 500
"""Steps made in one :meth:`Coupler.advance`: a signal or a due checkpoint waits at most that
long (≈ 15–50 ms)."""


def resolve_fmu(name: str, options: dict) -> Path:
    """A built-in FMU name (built or taken from the cache) or a path to an FMU file."""
    if name in SHIPPED:
        return ensure_built(name, **options)
    path = Path(name)
    if not path.exists():
        raise ScenarioError(f"FMU {name!r} is neither a built-in FMU ({', '.join(SHIPPED)}) nor an existing file")
    return path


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
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _monolithic_cores(scenario: Scenario):
    """The vehicle and track cores of the built-in slaves, initialised in process."""
    from fmu_track.vtim_track_slave import VtimTrack
    from fmu_vehicle.vtim_car_slave import VtimCar
    from fmu_vehicle.vtim_moving_loads_slave import VtimMovingLoads
    from fmu_vehicle.vtim_train_slave import VtimTrain

    classes = {"car": VtimCar, "train": VtimTrain, "moving-loads": VtimMovingLoads}
    if scenario.vehicle not in classes or scenario.track != "track":
        raise ScenarioError("coupling = 'monolithic' needs the built-in vehicle and track models")
    vehicle, by_name = make_in_process_slave(classes[scenario.vehicle], {}, scenario.vehicle_build)
    _set_parameters(by_name, "vehicle", {**scenario.vehicle_parameters, "speed": scenario.vehicle_speed,
                                         "x_start": scenario.x_start_m})
    vehicle.exit_initialization_mode()
    model = vehicle._model
    n = model.n_wheelsets
    track, names = make_in_process_slave(VtimTrack, {}, {"n_contacts": n, **{
        k: v for k, v in track_options(scenario).items() if k == "compliance_reach"}})
    _set_parameters(names, "track", scenario.track_parameters)
    x = model.wheelset_x(0.0)
    for i in range(n):
        names[f"contact[{i + 1}].x"].setter(x[i])
        names[f"contact[{i + 1}].force"].setter(model.static_loads[i])
    track.exit_initialization_mode()
    return model, track.model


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
    hertz = scenario.hertz()
    pair = None
    if scenario.coupling == "monolithic":
        cores = _monolithic_cores(scenario)
        x0 = cores[0].wheelset_x(0.0)
    else:
        vehicle_fmu = resolve_fmu(scenario.vehicle, scenario.vehicle_build)
        track_fmu = resolve_fmu(scenario.track, track_options(scenario))
        pair = open_pair(vehicle_fmu, track_fmu, speed=scenario.vehicle_speed, x_start=scenario.x_start_m,
                         scheme=scenario.coupling, vehicle_parameters=scenario.vehicle_parameters,
                         track_parameters=scenario.track_parameters)
        scenario = replace(scenario, coupling=pair.scheme)  # "auto" resolved: summary.json names the scheme
        x0 = pair.accessors["veh_step"]()["x"]
    created = False
    try:
        checked = check_before_run(scenario, behind_m=profile_behind_m(x0), rear_x=float(min(x0.tolist())))
        irregularity = irregularity or checked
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
                raise ScenarioError(f"--out {folder} cannot be created: {exc.strerror or exc}") from None
            created = True
            writer = ResultWriter(folder / "results.h5", coupler.n,
                                  {"scenario": describe(scenario), **excitation_attrs(irregularity)},
                                  statistics_from_s=scenario.statistics_from_s)
            first = 0
        else:
            checkpoint.restore_coupler(coupler, resume["coupler"])
            writer = ResultWriter(folder / "results.h5", coupler.n, {}, statistics_from_s=scenario.statistics_from_s,
                                  resume=resume["writer"])
            first = resume["next_step"]
        saver = checkpoint.Checkpointer(folder, describe(scenario), checkpoint_s)
    except BaseException:
        if pair:
            pair.free()
        if created:
            discard(folder)
        raise
    steps = scenario.steps
    bar = tqdm(total=steps, initial=first, disable=not progress, unit="step", mininterval=0.5,
               bar_format="{l_bar}{bar}| {n_fmt}/{total_fmt} steps [{elapsed}<{remaining}] {postfix}")
    started = time.perf_counter()
    done = shown = coupler.steps_done = first
    every = scenario.output_every
    _Signals.stepping = True
    try:
        while done < steps:  # in stretches of STRETCH steps
            count = min(steps - done, STRETCH)
            ends = np.arange(done + 1, done + count + 1)  # the steps' end indices k + 1
            coupler.advance(done, count, (ends % every == 0) | (ends == steps), writer.add)
            done += count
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
        bar.update(steps - shown)
    except BaseException as exc:
        _Signals.stepping = False
        bar.close()
        writer.close(False, note=f"stopped at step {coupler.steps_done + 1} of {steps}: {' '.join(str(exc).split())}")
        if pair:
            pair.free()
        raise
    _Signals.stepping = False
    _Signals.after_steps = done == steps
    bar.close()
    if done < steps:  # SIGINT or SIGTERM: keep what was done, and a checkpoint to go on from
        name = signal.Signals(_Signals.requested).name
        saver.save(done, coupler, writer)
        writer.close(False, note=f"incomplete: interrupted by {name} after step {done} of {steps}")
        if pair:
            pair.free()
        raise Interrupted(_Signals.requested,
                          f"interrupted ({name}) after step {done} of {steps}: {folder / 'results.h5'} holds "
                          f"every step up to it, marked incomplete; go on with: vtim run --resume {folder}")
    writer.close(True)
    saver.remove()
    if pair:
        pair.free()
    result = summary(scenario, steps, wall, writer.stats, coupler.static_loads, peak_rss_mb())
    result["contact_iterations_per_step"] = coupler.total_iterations / steps
    if resume is not None:
        result["resumed_at_step"] = first
    (folder / "summary.json").write_text(json.dumps(result, indent=2))
    if scenario.plots:
        plot(folder)
    return result


def resume(folder: Path, *, progress: bool = True, checkpoint_s: float | None = checkpoint.DEFAULT_INTERVAL_S) -> dict:
    """Go on with the interrupted or killed run in ``folder`` from its last checkpoint."""
    state = checkpoint.load(folder)
    return run(Scenario(**state["scenario"]), folder, progress=progress, checkpoint_s=checkpoint_s, resume=state)


def discard(folder: Path) -> None:
    """Remove a result folder left by a run that failed on bad input."""
    shutil.rmtree(folder, ignore_errors=True)
