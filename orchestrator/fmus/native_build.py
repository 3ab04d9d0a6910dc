"""Build the native FMUs: FMI 2.0 co-simulation FMUs in C, with no Python at run time.

Each native FMU is the FMI layer ``orchestrator/fmus/native/fmi2.c`` compiled with one model
(``fmu_vehicle/native/<model>/model.c`` and its ``config.h``) by the C compiler that builds
the Python extensions (``sysconfig``'s ``CC``), against the FMI headers fmpy ships
(``fmpy/c-code``). The FMU holds ``modelDescription.xml`` and
``binaries/<platform>/<modelIdentifier>.so``, nothing else: no Python file, no libpython.

Its ``modelDescription.xml`` is the pythonfmu twin's (:func:`orchestrator.fmus.build.ensure_built`)
with the native identity: the same names, causalities, variabilities, start values, units and
descriptions. The build checks the compiled variable table (``vtim_variable`` of the binary)
against the twin's variables, name by name, with their value references, types, causalities
and start values, and refuses the build if they differ: the two kinds cannot drift.

Built FMUs are cached like the pythonfmu ones, in ``<cache>/<name>-native-<hash>`` where the
hash covers the C sources, the build options, the compiler and the twin.
"""
from __future__ import annotations

import ctypes
import hashlib
import os
import shlex
import shutil
import subprocess
import sys
import sysconfig
import tempfile
import uuid
import xml.etree.ElementTree as ET
import zipfile
from dataclasses import dataclass
from pathlib import Path

from ..errors import BuildError
from .build import SHIPPED, _check_options, cache_dir, cached, ensure_built, source_digest

FRAMEWORK = Path(__file__).resolve().parent / "native"
"""The FMI layer: ``fmi2.c`` over the model interface ``model.h``."""
FLAGS = ["-O3", "-fno-math-errno", "-ffp-contract=off", "-fPIC", "-shared", "-std=c99", "-fvisibility=default"]
"""setup.py's flags for the kernels (the same arithmetic), and those of a shared library."""
PLATFORMS = {"linux": ("linux64", ".so")}
"""sys.platform -> (FMI 2.0 binaries folder, library suffix); another platform is one entry here."""
_TYPES = ("Real", "Integer", "Boolean", "String")
_CAUSALITIES = ("parameter", "calculatedParameter", "input", "output")


@dataclass(frozen=True)
class NativeModel:
    """A native model: its package folder, its folder under that, and what its build options are
    called in C (``config.h``'s macros)."""

    package: str
    folder: str
    macros: dict[str, str]

    def sources(self) -> list[Path]:
        """Every C file the FMU is built from, framework first."""
        package = _package_dir(self.package)
        own = sorted((package / self.folder).parent.glob("*.[ch]")) + sorted((package / self.folder).glob("*.[ch]"))
        shared = sorted(package.glob("*.h"))  # affine.h, track_core.h: the steps the Python extensions run
        return sorted(FRAMEWORK.glob("*.[ch]")) + shared + own


def _package_dir(package: str) -> Path:
    return Path(__import__(package).__file__).resolve().parent


NATIVE: dict[str, NativeModel] = {
    "track": NativeModel("fmu_track", "native/track", {"n_contacts": "N_CONTACTS", "compliance_reach": "COMPLIANCE_REACH"}),
    "track-contact": NativeModel("fmu_track", "native/track_contact", {"n_contacts": "N_CONTACTS"}),
    "car": NativeModel("fmu_vehicle", "native/car", {}),
    "train": NativeModel("fmu_vehicle", "native/train", {"n_cars": "N_CARS", "compliance_reach": "COMPLIANCE_REACH"}),
    "moving-loads": NativeModel("fmu_vehicle", "native/moving_loads", {"n_loads": "N_LOADS"}),
}
"""The shipped FMUs with a native build. The track's and the track with contact's are part B's C
models (fmu_track/native/track_model.h, track_contact.h) behind the FMI layer."""


def model_identifier(name: str) -> str:
    return f"vtim_{name.replace('-', '_')}_native"


def compiler() -> list[str]:
    """The C compiler command that builds the extensions (``CC``: ``$CC`` or sysconfig's)."""
    command = shlex.split(os.environ.get("CC") or sysconfig.get_config_var("CC") or "cc")
    if not command or shutil.which(command[0]) is None:
        raise BuildError(f"no C compiler: {' '.join(command) or 'CC'} is not found; install gcc (or set CC) "
                         "to build native FMUs")
    return command


def fmi_headers() -> Path:
    """fmpy's FMI 2.0 headers (``fmpy/c-code``), which are not copied into this repository."""
    from importlib.metadata import distribution

    folder = Path(distribution("fmpy").locate_file("fmpy/c-code"))
    if not (folder / "fmi2Functions.h").exists():
        raise BuildError(f"fmpy's FMI headers are missing: {folder / 'fmi2Functions.h'} does not exist")
    return folder


def _check_name(name: str) -> NativeModel:
    if name not in NATIVE:
        if name in SHIPPED:
            raise BuildError(f"FMU {name!r} has no native build yet; the native FMUs are {', '.join(NATIVE)}")
        raise BuildError(f"unknown FMU {name!r}; the native FMUs are {', '.join(NATIVE)}")
    return NATIVE[name]


def native_digest(name: str, options: dict[str, int]) -> str:
    """Hash of everything a native FMU is built from: the C sources, the options, the compiler
    and the pythonfmu twin (whose description it carries)."""
    digest = hashlib.sha256(repr((name, sorted(options.items()), compiler(), FLAGS,
                                  source_digest(name, options))).encode())
    for path in _check_name(name).sources():
        digest.update(path.name.encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


def _compile(name: str, options: dict[str, int], guid: str, target: Path) -> None:
    model = NATIVE[name]
    package = _package_dir(model.package)
    defines = [f'-DMODEL_GUID="{guid}"', f'-DMODEL_IDENTIFIER="{model_identifier(name)}"']
    defines += [f"-D{model.macros[key]}={value}" for key, value in options.items()]
    command = [*compiler(), *FLAGS, *defines, f"-I{fmi_headers()}", f"-I{FRAMEWORK}", f"-I{package}",
               f"-I{package / model.folder}", str(FRAMEWORK / "fmi2.c"), str(package / model.folder / "model.c"),
               "-o", str(target), "-lm"]
    done = subprocess.run(command, capture_output=True, text=True)
    if done.returncode != 0:
        raise BuildError(f"compiling native FMU {name!r} failed ({' '.join(command[:1])} exit {done.returncode}):\n"
                         f"{done.stderr.strip()}")


def variable_table(library: Path) -> list[tuple[str, str, str, float]]:
    """(name, type, causality, start) of every variable of a native binary, by value reference."""
    lib = ctypes.CDLL(str(library))
    name, kind, causality, start = ctypes.c_char_p(), ctypes.c_int(), ctypes.c_int(), ctypes.c_double()
    table = []
    for vr in range(lib.vtim_variable_count()):
        lib.vtim_variable(vr, ctypes.byref(name), ctypes.byref(kind), ctypes.byref(causality), ctypes.byref(start))
        table.append((name.value.decode(), _TYPES[kind.value], _CAUSALITIES[causality.value], start.value))
    return table


def _twin_variables(root: ET.Element) -> list[tuple[str, str, str, float | None, int]]:
    out = []
    for var in root.find("ModelVariables"):
        typed = next(iter(var))
        start = typed.get("start")
        value = (None if start is None or typed.tag == "String" else 1.0 if start == "true"
                 else 0.0 if start == "false" else float(start))
        out.append((var.get("name"), typed.tag, var.get("causality"), value, int(var.get("valueReference"))))
    return out


def _same_start(native: float, twin: float) -> bool:
    """Equal to the 16 significant digits pythonfmu writes start values with."""
    return float(f"{native:.16g}") == twin or abs(native - twin) <= 1e-15 * abs(twin)


def check_against_twin(native: list, twin_root: ET.Element, name: str) -> None:
    """Refuse a native variable table that differs from the twin's (names, value references,
    types, causalities, start values), naming the first difference."""
    twin = _twin_variables(twin_root)
    if len(native) != len(twin):
        raise BuildError(f"native FMU {name!r} has {len(native)} variables, its pythonfmu twin {len(twin)}")
    for vr, ((n_name, n_type, n_caus, n_start), (t_name, t_type, t_caus, t_start, t_vr)) in enumerate(zip(native, twin)):
        problem = (f"name {n_name!r} vs {t_name!r}" if n_name != t_name else
                   f"value reference {vr} vs {t_vr}" if vr != t_vr else
                   f"type {n_type} vs {t_type}" if n_type != t_type else
                   f"causality {n_caus} vs {t_caus}" if n_caus != t_caus else
                   f"start {n_start!r} vs {t_start!r}" if t_start is not None and not _same_start(n_start, t_start) else "")
        if problem:
            raise BuildError(f"native FMU {name!r} drifted from its pythonfmu twin at value reference {vr}: {problem}")


def _model_description(twin_root: ET.Element, name: str, guid: str, native: list) -> bytes:
    """The twin's description with the native FMU's identity, capabilities and start values
    (those of the C table, to all 17 digits)."""
    root = twin_root
    for var, (_, kind, _, start) in zip(root.find("ModelVariables"), native):
        typed = next(iter(var))
        if typed.get("start") is not None and kind == "Real":
            typed.set("start", repr(start))
    root.set("guid", guid)
    root.set("generationTool", "vtim native (orchestrator/fmus/native/fmi2.c)")
    root.set("description", f"{root.get('description', '')} [native C FMU, no Python at run time]")
    cs = root.find("CoSimulation")
    cs.attrib.clear()
    cs.attrib.update({"modelIdentifier": model_identifier(name), "needsExecutionTool": "false",
                      "canHandleVariableCommunicationStepSize": "true", "canInterpolateInputs": "false",
                      "maxOutputDerivativeOrder": "0", "canRunAsynchronuously": "false",
                      "canBeInstantiatedOnlyOncePerProcess": "false", "canNotUseMemoryManagementFunctions": "false",
                      "canGetAndSetFMUstate": "true", "canSerializeFMUstate": "true",
                      "providesDirectionalDerivative": "false"})
    ET.indent(root)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)


def build_native_fmu(name: str, dest_dir: str | Path, **options: int) -> Path:
    """Build native FMU ``name`` into ``dest_dir``; return its path. Written to a temporary
    file and moved into place: a failed build leaves nothing behind."""
    _check_name(name)
    options = _check_options(name, options)
    platform = PLATFORMS.get(sys.platform)
    if platform is None:
        raise BuildError(f"native FMUs are built for {', '.join(PLATFORMS)}; this is {sys.platform}")
    folder, suffix = platform
    with zipfile.ZipFile(ensure_built(name, **options)) as twin:
        twin_root = ET.fromstring(twin.read("modelDescription.xml"))
    guid = str(uuid.uuid5(uuid.NAMESPACE_URL, f"vtim-native/{name}/{native_digest(name, options)}"))
    dest_dir = Path(dest_dir)
    dest_dir.mkdir(parents=True, exist_ok=True)
    target = dest_dir / f"{name}.fmu"
    with tempfile.TemporaryDirectory(prefix="vtim_native_") as tmp:
        library = Path(tmp) / f"{model_identifier(name)}{suffix}"
        _compile(name, options, guid, library)
        native = variable_table(library)
        check_against_twin(native, twin_root, name)
        staging = dest_dir / f".{name}.fmu.partial-{os.getpid()}"
        try:
            with zipfile.ZipFile(staging, "w", zipfile.ZIP_DEFLATED) as fmu:
                fmu.writestr("modelDescription.xml", _model_description(twin_root, name, guid, native))
                fmu.write(library, f"binaries/{folder}/{library.name}")
            os.replace(staging, target)
        finally:
            staging.unlink(missing_ok=True)
    return target


def ensure_built_native(name: str, **options: int) -> Path:
    """A built native FMU for ``name``, rebuilt only when its sources changed."""
    _check_name(name)  # (a name without a native build says so, before its options are looked at)
    options = _check_options(name, options)
    fmu = cache_dir() / f"{name}-native-{native_digest(name, options)}" / f"{name}.fmu"
    return cached(fmu, lambda folder: build_native_fmu(name, folder, **options))
