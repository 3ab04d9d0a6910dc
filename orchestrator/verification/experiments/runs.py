"""Coupled runs for the verification: scenarios run (one by one or in parallel processes), read
back, a perfect rail at speed, and the energy of an undamped coupled system."""
from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np

from fmu_track.parameters import TrackParams

from .common import SPEED


def run_scenario(scenario, folder: Path) -> dict:
    """Run a scenario into ``folder`` (in this process; FMU schemes need the caller to leave
    with os._exit, as the vtim command does) and return its recorded histories."""
    import h5py

    from ...run import run

    summary = run(scenario, Path(folder), progress=False)
    with h5py.File(Path(folder) / "results.h5", "r") as f:
        if not f.attrs["complete"]:
            raise RuntimeError(f"run in {folder} is incomplete")
        data = {name: f[name][:] for name in ("t", "x", "force", "rail_z", "carbody_az")}
    data["summary"] = summary
    return data


def scenario_toml(scenario) -> str:
    """The scenario as a TOML file for ``vtim run`` (docs/scenario.md)."""
    import tomli_w

    return tomli_w.dumps(scenario.to_dict())


def run_scenarios_in_parallel(jobs: list, timeout: float | None = None) -> list[dict]:
    """Run several (scenario, folder) pairs at once, each with ``vtim run`` in its own process
    (for long runs on a machine with more than one core), and return their histories as
    :func:`run_scenario` does."""
    import subprocess
    import sys

    import h5py

    procs = []
    for scenario, folder in jobs:
        folder = Path(folder)
        folder.parent.mkdir(parents=True, exist_ok=True)
        toml = folder.parent / f"{folder.name}.toml"
        toml.write_text(scenario_toml(scenario))
        log = open(folder.parent / f"{folder.name}.log", "w")
        procs.append((subprocess.Popen([sys.executable, "-m", "orchestrator.cli", "run", str(toml), "--out", str(folder),
                                        "--no-progress"], stdout=log, stderr=subprocess.STDOUT), folder, log))
    out = []
    for proc, folder, log in procs:
        status = proc.wait(timeout=timeout)
        log.close()
        if status != 0:
            tail = (folder.parent / f"{folder.name}.log").read_text()[-2000:]
            raise RuntimeError(f"vtim run into {folder} exited with {status}: {tail}")
        import json

        with h5py.File(folder / "results.h5", "r") as f:
            data = {name: f[name][:] for name in ("t", "x", "force", "rail_z", "carbody_az")}
        data["summary"] = json.loads((folder / "summary.json").read_text())
        out.append(data)
    return out


def read_run(folder: Path) -> dict:
    """The histories of a run folder, complete or not (an interrupted run keeps what it
    recorded); ``complete`` says which, ``summary`` is None when the run did not finish."""
    import json

    import h5py

    folder = Path(folder)
    with h5py.File(folder / "results.h5", "r") as f:
        data = {name: f[name][:] for name in ("t", "x", "force", "rail_z", "carbody_az")}
        data["complete"] = bool(f.attrs["complete"])
    summary = folder / "summary.json"
    data["summary"] = json.loads(summary.read_text()) if summary.exists() else None
    return data


def coupled_scenario(**changes):
    """The default scenario (paper car and track, 350 km/h, Chinese spectrum, seed 1) without
    plots, with ``changes``."""
    from ...scenario import Scenario

    return replace(Scenario(plots=False), **changes)


def harmonic_amplitudes(samples: np.ndarray, periods: int) -> np.ndarray:
    """Amplitudes of harmonics 1, 2, … (rows) of a signal sampled evenly over a whole number of
    its ``periods`` (first axis: time): DFT bin ``periods``·k is harmonic k, with no leakage."""
    spectrum = np.abs(np.fft.rfft(samples, axis=0)) * 2 / samples.shape[0]
    return spectrum[periods::periods]


def perfect_rail_at_speed(folder: Path, *, element_length: float, steps_per_pitch: int, duration: float,
                          settle: float) -> dict:
    """The paper car on a perfect rail at 350 km/h from the static start (monolithic), with
    Δt a whole fraction of the time to pass one slab pitch. Returns the deviation F/P₀ − 1
    per wheelset, and over whole pitches after ``settle`` its mean and the amplitude of each
    harmonic of the slab-pitch passing frequency v/pitch (the fastener passing v/spacing is
    harmonic pitch/spacing): a perfect rail on discrete supports is a periodic excitation."""
    track = TrackParams()
    dt = track.slab_pitch / SPEED / steps_per_pitch
    scenario = coupled_scenario(duration_s=duration, dt_s=dt, irregularity={"type": "none"},
                                track_parameters={"element_length": element_length})
    run = run_scenario(scenario, folder)
    deviation = run["force"] / np.asarray(run["summary"]["static_wheelset_load_N"]) - 1
    steady = np.flatnonzero(run["t"] >= settle - 1e-12)
    pitches = steady.size // steps_per_pitch
    if pitches < 1:
        raise ValueError(f"duration {duration} s leaves less than one slab pitch after settle = {settle} s")
    window = deviation[steady[: pitches * steps_per_pitch]]
    amplitude = harmonic_amplitudes(window, pitches)
    return {"t": run["t"], "x": run["x"][:, 0], "deviation": deviation, "dt": dt, "mean": window.mean(axis=0),
            "frequency": np.arange(1, amplitude.shape[0] + 1) * SPEED / track.slab_pitch, "amplitude": amplitude,
            "fastener_harmonic": round(track.slab_pitch / track.fastener_spacing), "pitches": pitches,
            "steady_peak": float(np.max(np.abs(window))), "start_peak": float(np.max(np.abs(deviation[: steady[0]]))),
            "wall_time_s": run["summary"]["wall_time_s"]}


UNDAMPED_TRACK = {"pad_damping": 0.0, "mortar_damping": 0.0, "subgrade_damping": 0.0, "joint_damping": 0.0,
                  "absorbing_damping": 0.0,
                  "rho_infinity": 1.0}  # the paper's Newmark: no numerical damping either


def undamped_energy_history(dt: float, duration: float, wheelset_velocity: float) -> dict:
    """The standing paper car on the paper track, both without damping, on a perfect rail
    (monolithic Newmark + Newton on the Hertz contact), started from static equilibrium with
    wheelset 1 moving down at ``wheelset_velocity``. Returns the total energy at every step,

        E = E_vehicle + E_track + Σ V_Hertz(δ) − Σ P₀ z_wheel,

    (kinetic and strain energy of each, the contact's elastic energy, the static loads'
    potential; z positive down, from static equilibrium for the car), which the continuous
    system conserves (dE/dt = ż_w(P₀ − F) + ż_r F + F(ż_w − ż_r) − P₀ż_w = 0). Newmark's
    average acceleration conserves a linear system's energy exactly; with the contact force
    taken at the step ends (trapezoidal work on a non-linear spring) the drift, (E − E(0)) as a part
    of the initial kinetic energy, is O(Δt²)."""
    from fmu_track.contact import Hertz

    from ...coupling.driver import Coupler
    from ...excitation import none
    from ...run import _monolithic_cores

    scenario = coupled_scenario(speed_m_s=0.0, duration_s=duration, dt_s=dt, x_start_m=30.0,
                                irregularity={"type": "none"}, vehicle_parameters={"c_p": 0.0, "c_s": 0.0},
                                track_parameters=UNDAMPED_TRACK)
    hertz = Hertz(scenario.wheel_radius_m)
    (vehicle, track), _ = _monolithic_cores(scenario)
    coupler = Coupler("monolithic", hertz, none(), dt, cores=(vehicle, track))
    state = vehicle.get_state()
    state["v"] = wheelset_velocity * vehicle.S[0]
    vehicle.set_state(state)
    kinetic = vehicle.energy()  # at static equilibrium: all of it kinetic
    loads = vehicle.static_loads

    def energy() -> float:
        wheel, rail = vehicle.wheelset_z(loads), track.contact_response()["z"]  # committed states
        delta = coupler.gap(wheel, rail, 0.0)
        return vehicle.energy() + track.energy() + float(np.sum(hertz.potential(delta)) - loads @ wheel)

    steps = round(duration / dt)
    E, force = np.empty(steps + 1), np.empty((steps + 1, loads.size))
    E[0], force[0] = energy(), loads
    for k in range(steps):
        coupler.step(k, record=False)
        E[k + 1], force[k + 1] = energy(), coupler.force
    return {"t": dt * np.arange(steps + 1), "E": E, "initial_kinetic": kinetic, "drift": (E - E[0]) / kinetic,
            "force": force / loads}
