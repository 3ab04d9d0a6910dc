"""Bad input to ``vtim run``: exit 2, one line naming the key as written, the value and what
is allowed; no traceback; nothing written (no result folder, nothing in the temp folder).

Every case runs through the real command line (``orchestrator.cli.main``, which leaves with
``os._exit``) in a child forked from one Python process that has imported vtim once, so the
≥ 60 cases cost one interpreter start-up, not sixty.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

CSV = "# vtim irregularity profile\n# x_unit = m\n# r_unit = mm\n" + "".join(f"{x},0.0\n" for x in range(-60, 101))

# (name, scenario text (None: no file), extra command-line arguments, what the one line must say)
CASES = [
    # the cases of issue 15
    ("vehicle-speed", "[vehicle]\nparameters = { speed = 10.0 }", [], "vehicle.parameters.speed = 10.0 is not allowed"),
    ("vehicle-x-start", "[vehicle]\nparameters = { x_start = 5.0 }", [], "vehicle.parameters.x_start"),
    ("parameters-5", "[vehicle]\nparameters = 5", [], "vehicle.parameters = 5 is not allowed: must be a table"),
    ("build-5", "[vehicle]\nbuild = 5", [], "vehicle.build = 5 is not allowed"),
    ("model-5", "[vehicle]\nmodel = 5", [], "vehicle.model = 5 is not allowed: must be a non-empty string"),
    ("fmu-5", "[track]\nfmu = 5", [], "track.fmu = 5 is not allowed"),
    ("track-parameters-5", "[track]\nparameters = 5", [], "track.parameters = 5"),
    ("wheel-radius-big", '[contact]\nwheel_radius_m = "big"', [], 'contact.wheel_radius_m = "big" is not allowed: must be a number > 0'),
    ("speed-true", "[run]\nspeed_kmh = true", [], "run.speed_kmh = true is not allowed: must be a number >= 0"),
    ("distance-true", "[run]\ndistance_m = true", [], "run.distance_m = true is not allowed"),
    ("x-start-true", "[run]\nx_start_m = true", [], "run.x_start_m = true is not allowed: must be a number"),
    ("dt-true", "[run]\ndt_s = true", [], "run.dt_s = true"),
    ("every-true", "[output]\nevery = true", [], "output.every = true is not allowed: must be a whole number >= 1"),
    ("plots-no", '[output]\nplots = "no"', [], 'output.plots = "no" is not allowed: must be true or false'),
    ("cyclic-no", '[track]\nparameters = { cyclic = "no" }', [], 'track.parameters.cyclic = "no" is not allowed'),
    ("extrapolate-yes", '[run]\nextrapolate = "yes"', [], 'run.extrapolate = "yes" is not allowed: must be true or false'),
    ("two-speeds", "[run]\nspeed_kmh = 300\nspeed_m_s = 80", [], "run.speed_kmh and run.speed_m_s are both set"),
    ("build-for-fmu-file", '[vehicle]\nmodel = "my.fmu"\nbuild = { n_cars = 2 }', [],
     "vehicle.build = {'n_cars': 2} is not allowed with vehicle.model"),
    ("harmonic-short", '[irregularity]\ntype = "harmonic"\namplitude_m = 1e-4\nwavelength_m = 0.05', [],
     "irregularity.wavelength_m = 0.05 m is not allowed at speed 97.22 m/s"),
    ("dip-short", '[irregularity]\ntype = "dip"\ndepth_m = 1e-3\nlength_m = 0.02\nposition_m = 10', [],
     "irregularity.length_m = 0.02 m is not allowed"),
    ("record-too-short", '[run]\ndistance_m = 500\n[irregularity]\ntype = "file"\npath = "rail.csv"', [],
     "but the run needs the rail from"),
    ("speed-1e6", "[run]\nspeed_kmh = 1e6", [], "a step must travel less"),
    ("dt-1e-12", "[run]\ndt_s = 1e-12", [], "steps (dt_s = 1e-12 s over 1000 m), more than the limit"),
    ("speed-negative", "[run]\nspeed_kmh = -100", [], "run.speed_kmh = -100 is not allowed: must be a number >= 0"),
    ("n-contacts", "[track]\nparameters = { n_contacts = 8 }", [], "track.parameters.n_contacts = 8 is not allowed"),
    ("n-contacts-monolithic", '[run]\ncoupling = "monolithic"\n[track]\nparameters = { n_contacts = 8 }', [],
     "n_contacts is a calculatedParameter, not a parameter"),
    ("scenario-is-a-folder", "FOLDER", [], "is a folder, not a TOML file"),
    ("scenario-unreadable", "UNDER-A-FILE", [], "cannot be read"),
    ("scenario-missing", "MISSING", [], "does not exist"),
    ("not-utf8", b"[run]\ndistance_m = 10 # \xff\xfe", [], "is not UTF-8 text"),
    ("out-under-a-file", "[run]\ndistance_m = 10", ["--out", "afile/run"], "afile is a file, not a folder"),
    # more of the same kinds
    ("not-toml", "[run\ndistance_m = 1", [], "is not valid TOML"),
    ("unknown-section", "[runs]\ndistance_m = 1", [], "unknown section [runs]"),
    ("unknown-key", "[run]\ndistanse_m = 1", [], "unknown key run.distanse_m"),
    ("section-not-table", "run = 5", [], "run = 5 is not allowed: [run] must be a table"),
    ("distance-negative", "[run]\ndistance_m = -5", [], "run.distance_m = -5 is not allowed: must be a number > 0"),
    ("distance-nan", "[run]\ndistance_m = nan", [], "run.distance_m = nan"),
    ("distance-inf", "[run]\ndistance_m = inf", [], "run.distance_m = inf"),
    ("distance-string", '[run]\ndistance_m = "1 km"', [], 'run.distance_m = "1 km"'),
    ("dt-zero", "[run]\ndt_s = 0", [], "run.dt_s = 0 is not allowed"),
    ("duration-zero", "[run]\nduration_s = 0", [], "run.duration_s = 0"),
    ("distance-and-duration", "[run]\ndistance_m = 10\nduration_s = 1", [], "run.distance_m and run.duration_s are both set"),
    ("speed-zero", "[run]\nspeed_kmh = 0", [], "needs run.duration_s"),
    ("speed-string", '[run]\nspeed_m_s = "fast"', [], 'run.speed_m_s = "fast"'),
    ("coupling-bogus", '[run]\ncoupling = "magic"', [], 'run.coupling = "magic" is not allowed: choose one of'),
    ("coupling-5", "[run]\ncoupling = 5", [], "run.coupling = 5"),
    ("mode-bogus", '[run]\nmode = "parked"', [], 'run.mode = "parked" is not allowed'),
    ("mode-true", "[run]\nmode = true", [], "run.mode = true"),
    ("max-steps-zero", "[run]\nmax_steps = 0", [], "run.max_steps = 0 is not allowed"),
    ("max-steps-small", "[run]\nmax_steps = 10", [], "more than run.max_steps = 10"),
    ("every-zero", "[output]\nevery = 0", [], "output.every = 0"),
    ("every-fraction", "[output]\nevery = 1.5", [], "output.every = 1.5"),
    ("statistics-negative", "[output]\nstatistics_from_m = -1", [], "output.statistics_from_m = -1"),
    ("statistics-beyond", "[output]\nstatistics_from_m = 5000", [], "must be shorter than the"),
    ("law-bogus", '[contact]\nlaw = "magic"', [], "contact:"),
    ("head-radius-zero", "[contact]\nrail_head_radius_m = 0", [], "contact.rail_head_radius_m = 0"),
    ("wheel-radius-negative", "[contact]\nwheel_radius_m = -0.4", [], "contact.wheel_radius_m = -0.4"),
    ("irregularity-type", '[irregularity]\ntype = "bumpy"', [], 'irregularity.type = "bumpy" is not allowed'),
    ("irregularity-unknown-key", '[irregularity]\ntype = "harmonic"\nwavelength = 5', [], "unknown key irregularity.wavelength"),
    ("harmonic-missing", '[irregularity]\ntype = "harmonic"\namplitude_m = 1e-4', [], "needs the key 'wavelength_m'"),
    ("harmonic-amplitude-string", '[irregularity]\ntype = "harmonic"\namplitude_m = "x"\nwavelength_m = 5', [],
     'irregularity.amplitude_m = "x"'),
    ("harmonic-wavelength-true", '[irregularity]\ntype = "harmonic"\namplitude_m = 1e-4\nwavelength_m = true', [],
     "irregularity.wavelength_m = true"),
    ("dip-length-zero", '[irregularity]\ntype = "dip"\ndepth_m = 1e-3\nlength_m = 0\nposition_m = 1', [],
     "irregularity.length_m = 0"),
    ("psd-unknown", '[irregularity]\ntype = "psd"\npsd = "martian"', [], "unknown PSD 'martian'"),
    ("psd-empty", '[irregularity]\ntype = "psd"\npsd = []', [], "irregularity.psd = [] is not allowed"),
    ("seed-negative", '[irregularity]\ntype = "psd"\nseed = -1', [], "irregularity.seed = -1"),
    ("seed-true", '[irregularity]\ntype = "psd"\nseed = true', [], "irregularity.seed = true"),
    ("seed-fraction", '[irregularity]\ntype = "psd"\nseed = 1.5', [], "irregularity.seed = 1.5"),
    ("band-bad", '[irregularity]\ntype = "psd"\nband_m = [1]', [], "irregularity.band_m = [1] is not allowed"),
    ("bands-overlap", '[irregularity]\ntype = "psd"\npsd = ["china-ballastless", "german-low"]', [], "bands overlap"),
    ("dx-zero", '[irregularity]\ntype = "psd"\ndx_m = 0', [], "irregularity.dx_m = 0"),
    ("file-missing", '[irregularity]\ntype = "file"\npath = "nowhere.csv"', [], "nowhere.csv"),
    ("file-path-5", '[irregularity]\ntype = "file"\npath = 5', [], "irregularity.path = 5"),
    ("model-missing", '[vehicle]\nmodel = "nowhere.fmu"', [], "is neither a built-in FMU"),
    ("build-unknown", "[vehicle]\nbuild = { n_wheels = 3 }", [], "has no build option 'n_wheels'"),
    ("build-zero", '[vehicle]\nmodel = "train"\nbuild = { n_cars = 0 }', [], "must be a whole number from 1 to 16"),
    ("build-true", '[vehicle]\nmodel = "train"\nbuild = { n_cars = true }', [], "must be a whole number from 1 to 16"),
    ("parameter-table", "[vehicle]\nparameters = { carbody_mass = { value = 1 } }", [],
     "vehicle.parameters.carbody_mass = {'value': 1} is not allowed"),
    ("parameter-unknown", "[track]\nparameters = { rail_colour = 1.0 }", [], "track.parameters.rail_colour"),
    ("parameter-bool-as-number", "[track]\nparameters = { rail_E = true }", [],
     "track.parameters.rail_E = True is not allowed: must be a number"),
    ("cli-distance-negative", "[run]\ndistance_m = 10", ["--distance", "-5"], "run.distance_m = -5.0"),
    ("cli-distance-with-duration", "[run]\nduration_s = 1", ["--distance", "5"], "the scenario sets run.duration_s"),
    ("cli-coupling", "[run]\ndistance_m = 10", ["--coupling", "magic"], 'run.coupling = "magic"'),
    ("cli-resume-missing", None, ["--resume", "no-such-run"], "--resume no-such-run: no such run folder"),
    ("cli-resume-with-out", None, ["--resume", "x", "--out", "y"], "drop --out"),
    ("cli-checkpoint-negative", "[run]\ndistance_m = 10", ["--checkpoint-every", "-1"], "--checkpoint-every -1"),
]

DRIVER = textwrap.dedent("""
    import json, os, sys
    import orchestrator.cli, orchestrator.run, orchestrator.scenario  # imported once, shared by the children
    cases = json.loads(sys.stdin.read())
    results = []
    for name, argv in cases:
        err = os.path.join("errs", name)
        pid = os.fork()
        if pid == 0:
            fd = os.open(err, os.O_WRONLY | os.O_CREAT | os.O_TRUNC)
            os.dup2(fd, 2)
            os.dup2(os.open(os.devnull, os.O_WRONLY), 1)
            try:
                orchestrator.cli.main(argv)
            finally:
                os._exit(99)
        _, status = os.waitpid(pid, 0)
        results.append([name, os.waitstatus_to_exitcode(status), open(err).read()])
    print(json.dumps(results))
""")


def _prepare(folder: Path) -> list:
    (folder / "rail.csv").write_text(CSV)
    (folder / "afile").write_text("not a folder")
    (folder / "errs").mkdir()
    (folder / "FOLDER.toml").mkdir()
    cases = []
    for name, text, extra, _ in CASES:
        argv = ["run", "--no-progress"]
        if text == "FOLDER":
            argv.append("FOLDER.toml")
        elif text == "UNDER-A-FILE":
            argv.append("afile/scenario.toml")
        elif text == "MISSING":
            argv.append("missing.toml")
        elif text is not None:
            path = folder / f"{name}.toml"
            path.write_bytes(text if isinstance(text, bytes) else text.encode())
            argv.append(path.name)
        if "--out" not in extra and "--resume" not in extra:
            argv += ["--out", f"out-{name}"]
        cases.append([name, argv + extra])
    return cases


def test_at_least_sixty_malformed_scenarios_each_exit_2_with_one_line_and_nothing_written(tmp_path, build):
    assert len(CASES) >= 60
    build("car"), build("track"), build("train", n_cars=2)  # in the cache, so the FMU cases reach the FMUs
    temp = tmp_path / "tmp"
    temp.mkdir()
    cases = _prepare(tmp_path)
    env = {**os.environ, "TMPDIR": str(temp), "OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}
    before = set(os.listdir(tmp_path))
    out = subprocess.run([sys.executable, "-c", DRIVER], input=json.dumps(cases), capture_output=True, text=True,
                         cwd=tmp_path, env=env, timeout=600)
    assert out.returncode == 0, out.stderr[-2000:]
    results = {name: (status, err) for name, status, err in json.loads(out.stdout)}
    failures = []
    for name, _, _, expected in CASES:
        status, err = results[name]
        lines = err.strip().splitlines()
        ok = (status == 2 and len(lines) == 1 and lines[0].startswith("vtim: error: ") and expected in lines[0]
              and "Traceback" not in err)
        if not ok:
            failures.append(f"{name}: exit {status}, stderr {err!r}, expected {expected!r}")
    assert not failures, "\n".join(failures)
    assert set(os.listdir(tmp_path)) == before  # no result folder, nothing else
    assert os.listdir(temp) == []  # nothing left in the temp folder (the unzipped FMUs removed)


def test_relative_paths_are_taken_from_the_scenario_folder(tmp_path):
    from orchestrator.scenario import from_toml

    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "rail.csv").write_text(CSV)
    path = tmp_path / "sub" / "s.toml"
    path.write_text('[run]\ndistance_m = 50\n[irregularity]\ntype = "file"\npath = "rail.csv"\n'
                    '[vehicle]\nmodel = "mine.fmu"')
    scenario = from_toml(path)
    assert Path(scenario.irregularity["path"]) == tmp_path / "sub" / "rail.csv"
    assert Path(scenario.vehicle) == tmp_path / "sub" / "mine.fmu"


def test_steps_beyond_the_limit_run_when_asked_for_explicitly():
    from orchestrator.errors import ScenarioError
    from orchestrator.scenario import MAX_STEPS, from_dict

    far = {"run": {"dt_s": 1e-8, "distance_m": 3000.0}}  # 3.09e9 steps
    with pytest.raises(ScenarioError, match="more than the limit of 200,000,000 steps"):
        from_dict(far)
    assert from_dict({"run": {**far["run"], "max_steps": 4_000_000_000}}).steps > MAX_STEPS


def test_band_cut_warning_is_one_line(tmp_path):
    """The band cut of a spectrum at a coarse Δt is a warning, printed as one ``vtim: warning:`` line."""
    path = tmp_path / "s.toml"
    path.write_text("[run]\ndistance_m = 1\ndt_s = 3e-3\n")  # 10 steps of 0.29 m: cuts 2-2.9 m
    code = ("import sys; from orchestrator import cli; from orchestrator import scenario;"
            "import warnings; warnings.showwarning = cli._warning; scenario.from_toml(sys.argv[1])")
    out = subprocess.run([sys.executable, "-c", code, str(path)], capture_output=True, text=True, timeout=120)
    lines = out.stderr.strip().splitlines()
    assert out.returncode == 0 and len(lines) == 1 and lines[0].startswith("vtim: warning: cut wavelengths"), out.stderr
