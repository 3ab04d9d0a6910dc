"""The co-simulation master against the monolithic reference, the static start, and bad input."""
import json
import re
import subprocess
import sys
from dataclasses import replace

import h5py
import numpy as np
import pytest

from orchestrator.run import run
from orchestrator.scenario import Scenario

PERFECT = {"type": "none"}


def forces(folder):
    with h5py.File(folder / "results.h5", "r") as f:
        assert f.attrs["complete"]
        return f["force"][:], f["t"][:]


def _perfect_rail(tmp_path, coupling, speed):
    scenario = Scenario(duration_s=1.0, speed_m_s=speed, irregularity=PERFECT,
                        coupling=coupling, plots=False, dt_s=1e-4 if speed else 1e-3)
    summary = run(scenario, tmp_path / "run", progress=False)
    force, t = forces(tmp_path / "run")
    return force / np.array(summary["static_wheelset_load_N"]) - 1, t


@pytest.mark.parametrize("coupling", ["feedthrough", "monolithic"])
def test_perfect_rail_standing_vehicle_stays_at_rest(tmp_path, coupling):
    """The static start is an equilibrium: a standing car on a perfect rail keeps its loads."""
    deviation, t = _perfect_rail(tmp_path, coupling, 0.0)
    assert t[-1] == pytest.approx(1.0, rel=1e-3)
    assert np.max(np.abs(deviation)) < 1e-9


def test_perfect_rail_at_350_kmh_loads_average_to_static_and_vary_only_with_the_track(tmp_path):
    """What holds at speed (MODEL.md §5; the former "within 0.1 % of P₀" criterion was wrong
    for discrete fasteners, whose 150 Hz excitation is the `sleeper-passing` case): once the
    start-up has died out (0.5 s), the wheel–rail forces average to the static loads within
    0.05 %, and what varies is periodic with the track (one slab pitch of 6.5 m, ten fastener
    bays): sleeper passing, not drift or numerical noise. Co-simulated equals monolithic."""
    speed, pitch, per_pitch = 350 / 3.6, 6.5, 670
    dt = pitch / speed / per_pitch  # a whole number of steps per slab pitch
    histories = {}
    for coupling in ("feedthrough", "monolithic"):
        scenario = Scenario(duration_s=1.0, speed_m_s=speed, irregularity=PERFECT, coupling=coupling,
                            plots=False, dt_s=dt)
        summary = run(scenario, tmp_path / coupling, progress=False)
        force, t = forces(tmp_path / coupling)
        histories[coupling] = force / np.array(summary["static_wheelset_load_N"]) - 1
    deviation = histories["feedthrough"]
    assert np.max(np.abs(deviation - histories["monolithic"])) < 1e-8
    steady = np.flatnonzero(t >= 0.5)
    steady = steady[: (steady.size // per_pitch) * per_pitch]  # whole pitches
    assert np.max(np.abs(deviation[steady].mean(axis=0))) < 5e-4
    earlier = steady[per_pitch:] - per_pitch
    assert np.max(np.abs(deviation[steady[per_pitch:]] - deviation[earlier])) < 1e-3
    assert np.max(np.abs(deviation[steady])) > 5e-3  # the sleeper passing itself is there


def _compare_schemes(tmp_path, distance, dt):
    base = Scenario(distance_m=distance, dt_s=dt, plots=False)
    results = {}
    for coupling in ("monolithic", "feedthrough", "rollback"):
        run(replace(base, coupling=coupling), tmp_path / coupling, progress=False)
        results[coupling] = forces(tmp_path / coupling)[0]
    peak = np.max(np.abs(results["monolithic"]))
    # rollback stops iterating at a residual of 1e-8 of the force (achieved 1.2e-8 of the peak)
    assert np.max(np.abs(results["rollback"] - results["monolithic"])) < 1e-7 * peak
    # direct feedthrough is the monolithic solution up to the Newton tolerance (1e-9)
    assert np.max(np.abs(results["feedthrough"] - results["monolithic"])) < 1e-8 * peak
    return results


def test_implicit_schemes_agree_with_monolithic_reference(tmp_path):
    """Default scenario (Chinese spectrum) over 30 m; the 300 m case is marked slow."""
    _compare_schemes(tmp_path, 30.0, 1e-4)


@pytest.mark.slow
def test_implicit_schemes_agree_with_monolithic_reference_over_300_m(tmp_path):
    _compare_schemes(tmp_path, 300.0, 1e-4)


@pytest.mark.parametrize("vehicle, n", [("train", 12), ("moving-loads", 4)])
def test_same_scenario_runs_with_another_vehicle(tmp_path, vehicle, n):
    scenario = Scenario(vehicle=vehicle, distance_m=3.0, plots=False, x_start_m=60.0)
    summary = run(scenario, tmp_path / vehicle, progress=False)
    force, _ = forces(tmp_path / vehicle)
    assert force.shape[1] == n
    assert summary["steps"] == scenario.steps
    if vehicle == "moving-loads":  # the loads are constant whatever the rail does
        assert np.max(np.abs(force / np.array(summary["static_wheelset_load_N"]) - 1)) < 1e-3


def test_one_car_train_through_the_fmus_is_the_car(tmp_path):
    """The train FMU built with one car, on the default track and irregularity, gives the car
    FMU's wheel-rail forces to round-off: its matrices, wheelset positions and loads are the car's."""
    runs = {}
    for name, build in (("car", {}), ("train", {"n_cars": 1})):
        scenario = Scenario(vehicle=name, vehicle_build=build, distance_m=3.0, plots=False, x_start_m=60.0)
        run(scenario, tmp_path / name, progress=False)
        runs[name] = forces(tmp_path / name)[0]
    assert runs["train"].shape == runs["car"].shape == (runs["car"].shape[0], 4)
    np.testing.assert_allclose(runs["train"], runs["car"], rtol=1e-10)
    assert np.ptp(runs["car"]) > 1e3  # the irregularity moves the forces


@pytest.mark.parametrize("statistics_from_m, every", [(0.0, 1), (12.0, 3)])
def test_summary_statistics_are_those_of_the_recorded_histories_after_the_preliminary_stage(
        tmp_path, statistics_from_m, every):
    scenario = Scenario(distance_m=30.0, coupling="monolithic", plots=bool(statistics_from_m), output_every=every,
                        statistics_from_m=statistics_from_m)
    summary = run(scenario, tmp_path / "run", progress=False)
    if statistics_from_m:  # the plots shade the preliminary stage and take the PSD after it
        from orchestrator.results.plots import SERIES

        assert {p.name for p in (tmp_path / "run").glob("*.png")} == {f"{name}.png" for name in SERIES}
    with h5py.File(tmp_path / "run" / "results.h5", "r") as f:
        t, force, az, rail = f["t"][:], f["force"][:], f["carbody_az"][:], f["rail_z"][:]
    assert t.size == -(-scenario.steps // every)  # every n-th step and the last
    kept = t * scenario.speed_m_s >= statistics_from_m - 1e-9
    assert kept.sum() < t.size if statistics_from_m else kept.all()
    p0 = min(summary["static_wheelset_load_N"])
    expected = {"wheel_rail_force_max_N": force[kept].max(), "wheel_rail_force_min_N": force[kept].min(),
                "carbody_acceleration_rms_m_s2": np.sqrt(np.mean(az[kept] ** 2)),
                "carbody_acceleration_max_m_s2": np.abs(az[kept]).max(),
                "rail_displacement_max_m": rail[kept].max(),
                "wheel_load_reduction_max": (p0 - force[kept].min()) / p0}
    for key, value in expected.items():
        assert summary[key] == pytest.approx(value, rel=1e-12), key
    assert summary["statistics_from_m"] == statistics_from_m
    if statistics_from_m:  # the start-up stage left out changes the figures
        assert summary["carbody_acceleration_rms_m_s2"] != pytest.approx(np.sqrt(np.mean(az ** 2)), rel=1e-3)


BAD = {
    "distance": "[run]\ndistance_m = -5\n",
    "dt": "[run]\ndt_s = 0\n",
    "speed": "[run]\nspeed_kmh = -10\n",
    "toml": "[run\ndistance_m = 5\n",
    "unknown": "[run]\ndistanse_m = 5\n",
    "missing_fmu": "[vehicle]\nmodel = 'nowhere.fmu'\n",
    "statistics_from_beyond_the_run": "[run]\ndistance_m = 20\n[output]\nstatistics_from_m = 20\n",
    "statistics_from_negative": "[output]\nstatistics_from_m = -1\n",
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_input_exits_2_with_one_line_and_no_folder(tmp_path, case):
    scenario = tmp_path / f"{case}.toml"
    scenario.write_text(BAD[case])
    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, "-m", "orchestrator.cli", "run", str(scenario), "--out", str(out),
                           "--no-progress"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("vtim: error:")
    assert not out.exists()


def test_fmu_without_the_interface_is_refused(tmp_path, build):
    """A track FMU given as the vehicle lacks n_wheelsets: exit 2 naming what is missing."""
    track = build("track")
    scenario = tmp_path / "s.toml"
    scenario.write_text(f"[vehicle]\nmodel = '{track}'\n[run]\ndistance_m = 1\n")
    proc = subprocess.run([sys.executable, "-m", "orchestrator.cli", "run", str(scenario), "--out",
                           str(tmp_path / "o"), "--no-progress"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert "n_wheelsets" in proc.stderr
    assert not (tmp_path / "o").exists()


def test_vtim_run_exits_0_ten_times_in_a_row(tmp_path):
    """pythonfmu FMUs can abort the interpreter at exit (status 134); the CLI leaves with
    os._exit after flushing, so the exit status is deterministic."""
    scenario = tmp_path / "short.toml"
    scenario.write_text("[run]\ndistance_m = 0.3\n[irregularity]\ntype = 'none'\n[output]\nplots = false\n")
    for i in range(10):
        proc = subprocess.run([sys.executable, "-m", "orchestrator.cli", "run", str(scenario),
                               "--out", str(tmp_path / f"run{i}"), "--no-progress"],
                              capture_output=True, text=True, timeout=300)
        assert proc.returncode == 0, (i, proc.returncode, proc.stderr[-500:])
        assert json.loads((tmp_path / f"run{i}" / "summary.json").read_text())["steps"] > 0


def test_track_with_too_few_contacts_is_refused(build):
    from orchestrator.coupling.driver import open_pair
    from orchestrator.errors import InterfaceError

    with pytest.raises(InterfaceError, match="accepts 4 contacts but the vehicle has 12 wheelsets"):
        open_pair(build("train"), build("track"), speed=97.0, x_start=80.0, feedthrough=True,
                  vehicle_parameters={}, track_parameters={})


class FailingIrregularity:
    """A perfect rail that ends ``length`` m ahead of the foremost wheel of the first call,
    like a record that ends early."""

    def __init__(self, length):
        self.length, self.end = length, None

    def at(self, x):
        if self.end is None:
            self.end = float(np.max(x)) + self.length
        if np.max(x) > self.end:
            raise ValueError(f"irregularity record ends at x = {self.end} m")
        return np.zeros_like(x)


def test_interrupted_run_leaves_a_readable_file_marked_incomplete(tmp_path):
    from orchestrator.errors import CouplingError

    scenario = Scenario(distance_m=5.0, coupling="monolithic", plots=False, output_every=10)
    with pytest.raises(CouplingError, match=r"step \d+ .*record ends"):
        run(scenario, tmp_path / "run", progress=False, irregularity=FailingIrregularity(3.0))
    with h5py.File(tmp_path / "run" / "results.h5", "r") as f:
        assert not f.attrs["complete"]
        assert "record ends" in f.attrs["note"]
        stopped, failed = re.match(r"stopped at step (\d+) of \d+: step (\d+) ", f.attrs["note"]).groups()
        assert stopped == failed  # the note names the step that failed
        assert f["force"].shape[0] == (int(failed) - 1) // 10 > 0  # every recorded step before it is kept
    assert not (tmp_path / "run" / "summary.json").exists()


def test_fmu_cache_rebuilds_only_when_the_source_changes(build):
    from orchestrator.fmus.build import ensure_built, source_digest

    first = build("car")
    stamp = first.stat().st_mtime_ns
    assert ensure_built("car") == first and first.stat().st_mtime_ns == stamp  # no rebuild
    assert source_digest("track", {"n_contacts": 4}) != source_digest("track", {"n_contacts": 8})


def test_measured_record_with_unresolvable_wavelengths_is_cut_with_a_warning(tmp_path):
    """A record sampled every 1 cm at 350 km/h, Δt = 0.1 ms: waves shorter than 10 steps of
    travel (0.097 m) are filtered out, and a warning says so; never silently aliased."""
    from orchestrator import excitation as irr
    from orchestrator.scenario import from_dict, make_irregularity

    x = np.arange(0, 400, 0.01)
    short = irr.IrregularityProfile(x, 1e-4 * np.sin(2 * np.pi * x / 0.05) + 1e-3 * np.sin(2 * np.pi * x / 20.0))
    path = tmp_path / "record.txt"
    irr.write_profile(short, path)
    with pytest.warns(irr.BandCutWarning):  # when the scenario is read, and when the run makes its rail
        scenario = from_dict({"run": {"distance_m": 100.0}, "irregularity": {"type": "file", "path": str(path)}})
    with pytest.warns(irr.BandCutWarning):
        profile = make_irregularity(scenario)
    r = profile.at(np.arange(50, 350, 0.01))
    long_wave = 1e-3 * np.sin(2 * np.pi * np.arange(50, 350, 0.01) / 20.0)
    assert np.max(np.abs(r - long_wave)) < 0.05 * 1e-4  # the 0.05 m wave is gone, the 20 m one kept


def test_undamped_coupled_system_conserves_energy_to_second_order():
    """Car and track without damping, standing on a perfect rail, wheelset 1 started moving:
    the total energy (car, track, Hertz contact, static loads' potential) is a constant of the
    motion; the scheme's drift comes from the contact's trapezoidal work and is O(Δt²)
    (verification case `energy`, which also plots it)."""
    from orchestrator.verification import experiments as vc

    steps = [1e-4, 5e-5, 2.5e-5]
    drift = []
    for dt in steps:
        h = vc.undamped_energy_history(dt, 0.03, 0.03)
        assert 0.8 < h["force"].min() and h["force"].max() > 1.1  # in contact, and well away from P₀
        drift.append(np.sqrt(np.mean(h["drift"] ** 2)))
    order = np.polyfit(np.log(steps), np.log(drift), 1)[0]
    assert 1.8 < order < 2.2
    assert drift[-1] < 1e-5


def test_co_simulation_records_exactly_what_the_monolithic_reference_records(tmp_path):
    """The feedthrough master and the monolithic scheme step the same cores with the same
    arithmetic, so every recorded quantity agrees bit for bit (issue 16): over 3 m from
    x = 18.5 m, where the rearmost wheelset crosses from one generated block of the rail into
    the next (both ways of reading the irregularity)."""
    runs = {}
    for coupling in ("feedthrough", "monolithic"):
        run(Scenario(distance_m=3.0, x_start_m=18.5, coupling=coupling, plots=False), tmp_path / coupling,
            progress=False)
        with h5py.File(tmp_path / coupling / "results.h5") as f:
            runs[coupling] = {name: f[name][:] for name in f}
    assert runs["feedthrough"].keys() == runs["monolithic"].keys()
    for name, values in runs["feedthrough"].items():
        np.testing.assert_array_equal(values, runs["monolithic"][name], err_msg=name)
    assert np.ptp(runs["feedthrough"]["force"]) > 1e3  # the irregularity moves the forces


@pytest.mark.parametrize("kernels", ["compiled", "numpy"])
@pytest.mark.parametrize("coupling", ["monolithic", "feedthrough", "rollback", "gauss-seidel", "auto"])
def test_summary_diagnostics_are_those_of_the_histories_on_every_coupling_and_kernel_path(tmp_path, coupling,
                                                                                          kernels):
    """summary.json against results.h5 on every coupling path (the compiled monolithic loop and
    the Python step, the FMUs by feedthrough, rollback and explicitly) and both kernel paths:
    iterations per step (their mean over the history), extremes, RMS, the wheel-load reduction,
    per-wheelset and per-wheel values (half: two wheels per wheelset), after the preliminary stage.
    ``auto`` picks feedthrough for the built-in car and track (both have compliance outputs)."""
    path = tmp_path / "s.toml"
    # a dip that wheelsets 1 and 2 cross within the preliminary stage (4.5 m; wheelsets 3 and 4 are
    # 17.5 m and 20 m behind and never reach it): the largest responses lie before the statistics
    path.write_text(f'[run]\ndistance_m = 6.0\ncoupling = "{coupling}"\n[output]\nstatistics_from_m = 4.5\n'
                    'plots = false\n[irregularity]\ntype = "dip"\ndepth_m = 3e-4\nlength_m = 0.5\nposition_m = 0.3\n')
    done = subprocess.run([sys.executable, "-m", "orchestrator.cli", "run", str(path), "--out", str(tmp_path / "run"),
                           "--no-progress"], capture_output=True, text=True, timeout=600,
                          env={**__import__("os").environ, "VTIM_KERNELS": kernels})
    assert done.returncode == 0, done.stderr[-2000:]
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    with h5py.File(tmp_path / "run" / "results.h5", "r") as f:
        t, force, az, rail, iterations = (f[n][:] for n in ("t", "force", "carbody_az", "rail_z", "iterations"))
    assert summary["coupling"] == ("feedthrough" if coupling == "auto" else coupling)
    assert summary["steps"] == t.size                                          # every step recorded
    kept = t * summary["speed_m_s"] >= 4.5 - 1e-9
    assert 0 < kept.sum() < t.size
    if coupling != "gauss-seidel":  # (explicit: the force's oscillation grows, MODEL.md §5; its extremes come later)
        assert rail[~kept].max() > rail[kept].max() and force[~kept].max() > force[kept].max()  # the dip
    p0 = np.array(summary["static_wheelset_load_N"])
    assert summary["static_wheel_load_N"] == pytest.approx(p0 / 2, rel=1e-15)
    expected = {"wheel_rail_force_max_N": force[kept].max(), "wheel_rail_force_min_N": force[kept].min(),
                "wheel_rail_force_per_wheel_max_N": force[kept].max() / 2,
                "wheel_rail_force_per_wheel_min_N": force[kept].min() / 2,
                "carbody_acceleration_rms_m_s2": np.sqrt(np.mean(az[kept] ** 2)),
                "carbody_acceleration_max_m_s2": np.abs(az[kept]).max(),
                "rail_displacement_max_m": rail[kept].max(),
                "wheel_load_reduction_max": (p0.min() - force[kept].min()) / p0.min(),
                "contact_iterations_per_step": iterations.mean()}
    for key, value in expected.items():
        assert summary[key] == pytest.approx(value, rel=1e-12), key
    assert force.shape[1] == p0.size == 4 and np.ptp(force[kept], axis=0).min() > 0   # each wheelset moved
    if coupling != "gauss-seidel":
        assert iterations.min() >= 1
