"""The native FMUs' Windows x86-64 binaries (binaries/win64, built by mingw-w64 beside the Linux
one, docs/native-fmus.md), checked without a Windows machine: the C importer
tests/native/harness.c, cross-compiled for Windows, runs the DLL under wine; its outputs are the
Linux binary's (run by the same harness compiled for Linux) within 1e-12 relative over 1,000
steps. Skipped where mingw-w64 (x86_64-w64-mingw32-gcc) or wine is absent:
``apt-get install gcc-mingw-w64-x86-64 wine64``.
"""
from __future__ import annotations

import os
import re
import shutil
import subprocess
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

import numpy as np
import pytest

from orchestrator.errors import BuildError
from orchestrator.fmus import native_build
from orchestrator.fmus.build import cache_dir

MINGW = "x86_64-w64-mingw32-gcc"
WINE = shutil.which("wine") or shutil.which("wine64")
try:
    native_build.compiler()
except BuildError:
    pytest.skip("no C compiler: native FMUs cannot be built", allow_module_level=True)
if shutil.which(MINGW) is None or WINE is None:
    pytest.skip("mingw-w64 or wine is absent (apt-get install gcc-mingw-w64-x86-64 wine64)", allow_module_level=True)

ROOT = Path(__file__).resolve().parent.parent
STEPS = 1000  # of the default scenario: 1,000 × 0.1 ms at 350 km/h
DT = 1e-4
SPEED = 350 / 3.6  # m/s
OFFSETS = np.array([0.0, 2.5, 17.5, 20.0])  # m: the car's wheelsets behind the first (CarParams)


def _harness(target: Path, cc: list[str], source: str = "harness.c") -> Path:
    done = subprocess.run([*cc, "-O2", "-std=c99", f"-I{native_build.fmi_headers()}",
                           str(ROOT / "tests/native" / source), "-o", str(target),
                           *(["-static-libgcc"] if cc == [MINGW] else ["-ldl"]), "-lm"], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    return target


def _wine_env() -> dict[str, str]:
    """wine with its own prefix in the build cache (made on first use, ~10 s), quiet."""
    prefix = cache_dir() / "wine-prefix"
    prefix.mkdir(parents=True, exist_ok=True)
    return {"PATH": os.environ.get("PATH", ""), "HOME": os.environ.get("HOME", "/tmp"), "WINEPREFIX": str(prefix),
            "WINEDEBUG": "-all", "WINEDLLOVERRIDES": "mscoree,mshtml="}


FOLDERS = {2: ("linux64", "win64", "guid", "harness.c"), 3: ("x86_64-linux", "x86_64-windows", "instantiationToken",
                                                              "harness3.c")}
"""FMI version -> (Linux and Windows binaries folders, the token's attribute, the C importer)."""


def _run_both(name: str, script: list[str], tmp_path: Path, fmi: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """The importer on the FMU's Linux .so and, under wine, on its Windows .dll: their outputs.
    ``{name}`` in ``script`` is the value reference of variable ``name``."""
    linux_folder, windows_folder, token, source = FOLDERS[fmi]
    fmu = native_build.ensure_built_native(name, fmi=fmi)
    folder = tmp_path / name
    zipfile.ZipFile(fmu).extractall(folder)
    root = ET.fromstring((folder / "modelDescription.xml").read_bytes())
    identifier, guid = root.find("CoSimulation").get("modelIdentifier"), root.get(token)
    vr = {v.get("name"): v.get("valueReference") for v in root.find("ModelVariables")}
    named = (re.sub(r"\{([^{}]+)\}", lambda m: vr[m.group(1)], line) for line in script)
    (tmp_path / "script.txt").write_text("\n".join(named) + "\n")
    linux = _harness(tmp_path / "harness", native_build.compiler(), source)
    windows = _harness(tmp_path / "harness.exe", [MINGW], source)
    outputs = {}
    for label, command, env in (
            ("linux", [str(linux), str(folder / "binaries" / linux_folder / f"{identifier}.so")], {}),
            ("windows", [WINE, str(windows), str(folder / "binaries" / windows_folder / f"{identifier}.dll")],
             _wine_env())):
        out = tmp_path / f"{label}.txt"
        done = subprocess.run([*command, guid, str(tmp_path / "script.txt"), str(out)], capture_output=True, text=True,
                              timeout=300, env=env)
        assert done.returncode == 0, f"{label}: {done.stderr[-2000:]}"
        outputs[label] = np.loadtxt(out)
    return outputs["linux"], outputs["windows"]


def _close(a: np.ndarray, b: np.ndarray, rel: float) -> bool:
    """Each column (output) within ``rel`` of its own largest magnitude over the run."""
    return a.shape == b.shape and bool(np.all(np.abs(a - b) <= rel * np.max(np.abs(b), axis=0)))


def test_native_fmus_hold_windows_binaries():
    """Where mingw-w64 is installed every native FMU holds binaries/win64/<id>.dll (FMI 2.0) and
    binaries/x86_64-windows/<id>.dll (FMI 3.0), PE files (they start with "MZ")."""
    for name in native_build.NATIVE:
        for fmi, folder in ((2, "win64"), (3, "x86_64-windows")):
            with zipfile.ZipFile(native_build.ensure_built_native(name, fmi=fmi)) as fmu:
                dll = fmu.read(f"binaries/{folder}/{native_build.model_identifier(name)}.dll")
            assert dll[:2] == b"MZ"


def test_windows_car_under_wine_gives_the_linux_outputs_over_1000_steps(tmp_path):
    """The native car at 350 km/h with the forces of a wheel over an irregular rail (static
    load × (1 + 0.2 sin)): wheelset displacements, velocities and the car-body acceleration of
    the Windows DLL under wine equal the Linux binary's within 1e-12 relative at every step."""
    from fmu_vehicle.parameters import CarParams

    load = CarParams().static_wheelset_load
    w = [f"wheelset[{i}]" for i in range(1, 5)]
    outputs = [f"{a}.z" for a in w] + [f"{a}.vz" for a in w] + ["carbody.az", "carbody.pitch"]
    script = [f"real {{speed}} {SPEED!r}", f"run {DT!r} {STEPS} 4 {len(outputs)}",
              " ".join(f"{{{a}.force}}" for a in w), " ".join(f"{{{n}}}" for n in outputs)]
    script += [" ".join(repr(float(load * (1.0 + 0.2 * np.sin(0.05 * k + i)))) for i in range(4)) for k in range(STEPS)]
    linux, windows = _run_both("car", script, tmp_path)
    assert linux.shape == (STEPS, len(outputs))
    assert _close(windows, linux, 1e-12)
    assert np.ptp(linux[:, 8]) > 0  # (the car body moved: the comparison means something)


def test_windows_track_under_wine_gives_the_linux_outputs_over_1000_steps(tmp_path):
    """The native track under four wheels at 350 km/h with varying forces: rail displacements,
    velocities and a compliance entry of the Windows DLL equal the Linux binary's within 1e-12."""
    c = [f"contact[{j}]" for j in range(1, 5)]
    outputs = [f"{a}.z" for a in c] + [f"{a}.vz" for a in c] + ["contact[1].compliance[1]"]
    script = [f"real {{{a}.x}} {float(-x)!r}" for a, x in zip(c, OFFSETS)] + [f"real {{{a}.force}} 110000.0" for a in c]
    script += [f"run {DT!r} {STEPS} 8 {len(outputs)}", " ".join(f"{{{a}.x}}" for a in c) + " "
               + " ".join(f"{{{a}.force}}" for a in c), " ".join(f"{{{n}}}" for n in outputs)]
    script += [" ".join([repr(float(-x + SPEED * (k + 1) * DT)) for x in OFFSETS]
                        + [repr(float(1.1e5 * (1 + 0.1 * np.sin(0.3 * k + j)))) for j in range(4)])
               for k in range(STEPS)]
    linux, windows = _run_both("track", script, tmp_path)
    assert linux.shape == (STEPS, len(outputs))
    assert _close(windows, linux, 1e-12)
    assert np.ptp(linux[:, 0]) > 0


def test_fmi3_windows_car_and_track_under_wine_give_the_linux_outputs(tmp_path):
    """The FMI 3.0 DLLs (binaries/x86_64-windows) run by tests/native/harness3.c under wine: the
    car's wheelset displacements and velocities and the track's rail displacements and 4 × 4
    compliance array equal the Linux binary's within 1e-12 relative over 1,000 steps."""
    from fmu_vehicle.parameters import CarParams

    load = CarParams().static_wheelset_load
    script = [f"real {{speed}} 1 {SPEED!r}", f"run {DT!r} {STEPS} 1 3 4 9", "{wheelset.force}",
              "{wheelset.z} {wheelset.vz} {carbody.az}"]
    script += [" ".join(repr(float(load * (1.0 + 0.2 * np.sin(0.05 * k + i)))) for i in range(4)) for k in range(STEPS)]
    linux, windows = _run_both("car", script, tmp_path / "car", fmi=3)
    assert linux.shape == (STEPS, 9) and _close(windows, linux, 1e-12) and np.ptp(linux[:, 8]) > 0

    script = ["real {contact.x} 4 " + " ".join(repr(float(-x)) for x in OFFSETS), "real {contact.force} 4" + " 110000.0" * 4,
              f"run {DT!r} {STEPS} 2 3 8 24", "{contact.x} {contact.force}", "{contact.z} {contact.vz} {contact.compliance}"]
    script += [" ".join([repr(float(-x + SPEED * (k + 1) * DT)) for x in OFFSETS]
                        + [repr(float(1.1e5 * (1 + 0.1 * np.sin(0.3 * k + j)))) for j in range(4)])
               for k in range(STEPS)]
    linux, windows = _run_both("track", script, tmp_path / "track", fmi=3)
    assert linux.shape == (STEPS, 24) and _close(windows, linux, 1e-12) and np.ptp(linux[:, 0]) > 0
