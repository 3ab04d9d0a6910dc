"""The command line's --set (typed as in TOML, checked like the file), --version, and the
refusal of a build option the named FMUs lack (issue 26). No run is made."""
from __future__ import annotations

import subprocess
import sys
from importlib.metadata import version

import pytest

from orchestrator.cli import _scenario
from orchestrator.errors import ScenarioError
from orchestrator.scenario import from_toml, parse_setting


def test_a_setting_is_typed_as_in_toml():
    assert parse_setting("run.speed_kmh=300") == (["run", "speed_kmh"], 300)
    assert parse_setting("track.parameters.pad_stiffness=6e7") == (["track", "parameters", "pad_stiffness"], 6e7)
    assert parse_setting("output.plots=false") == (["output", "plots"], False)
    assert parse_setting("irregularity.band_m=[1, 30]") == (["irregularity", "band_m"], [1, 30])
    assert parse_setting('run.coupling="jacobi"') == parse_setting("run.coupling=jacobi") == (["run", "coupling"], "jacobi")


def test_settings_reach_the_scenario():
    s = _scenario(None, ["run.speed_kmh=300", "track.parameters.pad_stiffness=6e7", "output.plots=false",
                         "run.coupling=jacobi"])
    assert s.speed_m_s == pytest.approx(300 / 3.6)
    assert s.track_parameters == {"pad_stiffness": 6e7} and type(s.track_parameters["pad_stiffness"]) is float
    assert s.plots is False and s.coupling == "jacobi"


def test_a_setting_replaces_the_files_other_spelling(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text("[run]\nspeed_m_s = 50.0\ndistance_m = 100.0\n")
    s = from_toml(path, ["run.speed_kmh=300", "run.duration_s=0.5"])
    assert s.speed_m_s == pytest.approx(300 / 3.6) and s.duration_s == 0.5
    assert from_toml(path).speed_m_s == 50.0  # the file itself is unchanged


@pytest.mark.parametrize("setting, key", [("run.sped_kmh=300", "run.sped_kmh"),
                                          ("rn.speed_kmh=300", "[rn]"),
                                          ("irregularity.depth=0.01", "irregularity.depth")])
def test_an_unknown_key_is_refused_as_in_a_file(tmp_path, setting, key):
    path = tmp_path / "s.toml"
    section, _, rest = setting.partition(".")
    name, _, value = rest.partition("=")
    kind = 'type = "dip"\n' if section == "irregularity" else ""
    path.write_text(f"[{section}]\n{kind}{name} = {value}\n")
    with pytest.raises(ScenarioError) as from_file:
        from_toml(path)
    with pytest.raises(ScenarioError) as from_set:
        _scenario(None, [setting] + (["irregularity.type=dip"] if section == "irregularity" else []))
    assert key in str(from_set.value)
    assert str(from_set.value).split(": ", 1)[1] == str(from_file.value).split(": ", 1)[1]


@pytest.mark.parametrize("setting, message", [
    ("run.speed_kmh=true", r"run\.speed_kmh = true is not allowed: must be a number >= 0"),
    ("run.dt_s=-1e-4", r"run\.dt_s = -0\.0001 is not allowed"),
    ("track.parameters.pad_stiffness=[1]", r"track\.parameters\.pad_stiffness = \[1\] is not allowed"),
    ("speed=300", r"--set speed=300 is not allowed: write section\.key=value"),
    ("run.speed_kmh", r"write section\.key=value"),
    ("run.speed_kmh.x=1", r"run\.speed_kmh is not a table"),
])
def test_a_bad_setting_names_the_key_and_what_is_allowed(setting, message):
    with pytest.raises(ScenarioError, match=message):
        _scenario(None, ["run.speed_kmh=300", setting] if setting.startswith("run.speed_kmh.") else [setting])


def _vtim(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "orchestrator.cli", *args], capture_output=True, text=True,
                          cwd=cwd, timeout=120)


def test_version_and_a_refused_build_option(tmp_path):
    done = _vtim("--version")
    assert done.returncode == 0 and done.stdout.strip() == f"vtim {version('vtim')}"
    refused = _vtim("build", "car", "--n-contacts", "32", "--dest", str(tmp_path / "fmus"))
    assert refused.returncode == 2
    assert refused.stderr.splitlines() == ["vtim: error: --n-contacts 32 is not allowed for car: it is a build "
                                           "option of track only"]
    assert not (tmp_path / "fmus").exists() and refused.stdout == ""


@pytest.mark.parametrize("kind", [[], ["--native"]], ids=["pythonfmu", "native"])
def test_build_compliance_reach_keeps_the_band_of_track_and_train(kind, tmp_path):
    """``vtim build track train --compliance-reach 1``: contact[j].compliance[k] and
    wheelset[i].compliance[k] exist for |j − k| ≤ 1 only (4 contacts: 10 of 16; 12 wheelsets:
    34 of 144), and compliance_reach says 1; so do the track with contact's inputs
    (``--contact hertz``); the car refuses the option."""
    import re
    import zipfile

    done = _vtim("build", *kind, "track", "train", "--compliance-reach", "1", "--dest", str(tmp_path / "fmus"))
    assert done.returncode == 0, done.stderr
    done = _vtim("build", *kind, "track", "--contact", "hertz", "--compliance-reach", "1", "--dest",
                 str(tmp_path / "fmus"))
    assert done.returncode == 0, done.stderr
    for name, prefix, n in (("track", "contact", 4), ("train", "wheelset", 12), ("track-contact", "wheelset", 4)):
        xml = zipfile.ZipFile(tmp_path / "fmus" / f"{name}.fmu").read("modelDescription.xml").decode()
        pairs = {(int(j), int(k)) for j, k in re.findall(rf'name="{prefix}\[(\d+)\]\.compliance\[(\d+)\]"', xml)}
        assert pairs == {(j, k) for j in range(1, n + 1) for k in range(1, n + 1) if abs(j - k) <= 1}, name
        assert 'name="compliance_reach"' in xml
    refused = _vtim("build", *kind, "car", "--compliance-reach", "1", "--dest", str(tmp_path / "car"))
    assert refused.returncode == 2 and not (tmp_path / "car").exists()
    assert refused.stderr.splitlines() == ["vtim: error: --compliance-reach 1 is not allowed for car: it is a build "
                                           "option of track and train only"]
