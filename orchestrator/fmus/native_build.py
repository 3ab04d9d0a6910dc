"""Build the native FMUs: FMI 2.0 or 3.0 co-simulation FMUs in C, with no Python at run time.

Each native FMU is an FMI layer (``orchestrator/fmus/native/fmi2.c``, or ``fmi3.c`` for
FMI 3.0, over the same ``model.h``) compiled with one model
(``fmu_vehicle/native/<model>/model.c`` and its ``config.h``) by the C compiler that builds
the Python extensions (``sysconfig``'s ``CC``), against the FMI headers fmpy ships
(``fmpy/c-code``). The FMU holds ``modelDescription.xml`` and
``binaries/<platform>/<modelIdentifier>.so``, nothing else: no Python file, no libpython. Where
mingw-w64 is installed it also holds the Windows x86-64 DLL from the same sources (:data:`CROSS`).
The FMI 3.0 description is generated from the twin's variables as fmi3.c groups them into
arrays (:func:`variable3_table`), with the units and descriptions of the pythonfmu twin (:mod:`.build`).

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
from .build import BASE_UNITS, SHIPPED, _check_options, cache_dir, cached, ensure_built, source_digest

FRAMEWORK = Path(__file__).resolve().parent / "native"
"""The FMI layers: ``fmi2.c`` and ``fmi3.c`` over their shared core ``fmi_common.h`` and the model interface ``model.h``."""
FLAGS = ["-O3", "-fno-math-errno", "-ffp-contract=off", "-fPIC", "-shared", "-std=c99", "-fvisibility=default"]
"""setup.py's flags for the kernels (the same arithmetic), and those of a shared library."""
PLATFORMS = {"linux": ({2: "linux64", 3: "x86_64-linux"}, ".so")}
"""sys.platform -> (binaries folder by FMI version, library suffix); another platform is one entry here."""
CROSS = {"x86_64-w64-mingw32-gcc": ({2: "win64", 3: "x86_64-windows"}, ".dll", ["-static-libgcc"])}
"""Cross-compilers (mingw-w64) -> (binaries folder by FMI version, library suffix, extra flags): each
one found on PATH adds its platform's binary to every native FMU, from the same sources and flags."""
LAYERS = {2: "fmi2.c", 3: "fmi3.c"}
"""The FMI layer of each FMI version, over the same model.h."""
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
    "track-contact": NativeModel("fmu_track", "native/track_contact", {"n_contacts": "N_CONTACTS",
                                                                        "compliance_reach": "COMPLIANCE_REACH"}),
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


def cross_compilers() -> dict[str, tuple[dict[int, str], str, list[str]]]:
    """The cross-compilers of :data:`CROSS` found on PATH."""
    return {cc: target for cc, target in CROSS.items() if shutil.which(cc)}


def native_digest(name: str, options: dict[str, int], fmi: int = 2) -> str:
    """Hash of everything a native FMU is built from: the C sources, the options, the FMI
    version, the compilers and the pythonfmu twin (whose description it carries)."""
    digest = hashlib.sha256(repr((name, sorted(options.items()), compiler(), FLAGS, sorted(cross_compilers()),
                                  source_digest(name, options)) + ((fmi,) if fmi != 2 else ())).encode())
    digest.update(Path(__file__).read_bytes())  # (this module writes the model descriptions)
    for path in _check_name(name).sources():
        digest.update(path.name.encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


def _compile(name: str, options: dict[str, int], guid: str, target: Path, fmi: int = 2,
             cc: list[str] | None = None, extra: tuple[str, ...] = ()) -> None:
    """Compile FMU ``name``'s FMI ``fmi`` layer and model into the library ``target`` with ``cc``
    (default: :func:`compiler`)."""
    model = NATIVE[name]
    package = _package_dir(model.package)
    defines = [f'-DMODEL_GUID="{guid}"', f'-DMODEL_IDENTIFIER="{model_identifier(name)}"']
    defines += [f"-D{model.macros[key]}={value}" for key, value in options.items()]
    flags = [flag for flag in FLAGS if not (cc and flag == "-fPIC")]  # (every Windows DLL is position-independent)
    command = [*(cc or compiler()), *flags, *extra, *defines, f"-I{fmi_headers()}", f"-I{FRAMEWORK}", f"-I{package}",
               f"-I{package / model.folder}", str(FRAMEWORK / LAYERS[fmi]), str(package / model.folder / "model.c"),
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


@dataclass(frozen=True)
class Variable3:
    """An FMI 3.0 variable of a native binary (fmi3.c's grouping of the scalars): a scalar
    (``dims == ()``) or a 1-D or 2-D array, row-major, of the FMI 2.0 variables ``elements``
    (their value references), whose indices start at ``origin``."""

    name: str
    type: str
    causality: str
    dims: tuple[int, ...]
    origin: tuple[int, ...]
    elements: tuple[int, ...]


def variable3_table(library: Path) -> list[Variable3]:
    """The FMI 3.0 variables of a native FMI 3.0 binary, by value reference."""
    lib = ctypes.CDLL(str(library))
    name, kind, causality, count = ctypes.c_char_p(), ctypes.c_int(), ctypes.c_int(), ctypes.c_int()
    dims, origin, elements = (ctypes.c_int * 2)(), (ctypes.c_int * 2)(), ctypes.POINTER(ctypes.c_int)()
    table = []
    for vr in range(lib.vtim_variable3_count()):
        n_dims = lib.vtim_variable3(vr, ctypes.byref(name), ctypes.byref(kind), ctypes.byref(causality), dims, origin,
                                    ctypes.byref(count), ctypes.byref(elements))
        table.append(Variable3(name.value.decode(), _TYPES[kind.value], _CAUSALITIES[causality.value],
                               tuple(dims[:n_dims]), tuple(origin[:n_dims]),
                               tuple(elements[k] for k in range(count.value))))
    return table


_FMI3_TYPES = {"Real": "Float64", "Integer": "Int32", "Boolean": "Boolean", "String": "String"}


def _model_description3(twin_root: ET.Element, name: str, guid: str, native: list, table: list[Variable3]) -> bytes:
    """The FMI 3.0 description (FMI 3.0 §2.4) of the twin's variables grouped as ``table``:
    names, causalities, variabilities, descriptions, units and start values (the C table's, to
    all 17 digits) of the elements; arrays with their ``Dimension``s."""
    scalars = list(twin_root.find("ModelVariables"))
    root = ET.Element("fmiModelDescription", {
        "fmiVersion": "3.0", "modelName": twin_root.get("modelName"), "instantiationToken": guid,
        "description": f"{twin_root.get('description', '')} [native C FMU, FMI 3.0, no Python at run time]",
        "generationTool": "vtim native (orchestrator/fmus/native/fmi3.c)", "variableNamingConvention": "structured"})
    for key in ("author", "version", "copyright", "license"):
        if twin_root.get(key):
            root.set(key, twin_root.get(key))
    ET.SubElement(root, "CoSimulation", {
        "modelIdentifier": model_identifier(name), "needsExecutionTool": "false",
        "canBeInstantiatedOnlyOncePerProcess": "false", "canGetAndSetFMUState": "true",
        "canSerializeFMUState": "true", "providesDirectionalDerivatives": "false",
        "providesAdjointDerivatives": "false", "providesPerElementDependencies": "false",
        "maxOutputDerivativeOrder": "0", "providesIntermediateUpdate": "false",
        "mightReturnEarlyFromDoStep": "false", "canReturnEarlyAfterIntermediateUpdate": "false",
        "canHandleVariableCommunicationStepSize": "true", "hasEventMode": "false"})
    unit_definitions = ET.SubElement(root, "UnitDefinitions")
    for section in ("LogCategories", "DefaultExperiment"):
        if twin_root.find(section) is not None:
            root.append(twin_root.find(section))
    variables = ET.SubElement(root, "ModelVariables")
    outputs, initial_unknowns, units = [], [], {"s"}
    for vr, var in enumerate(table):
        first = scalars[var.elements[0]]
        typed = next(iter(first))
        attrib = {"name": var.name, "valueReference": str(vr), "causality": var.causality}
        variability = first.get("variability") or ("continuous" if var.type == "Real" else "discrete")
        attrib["variability"] = "discrete" if variability == "continuous" and var.type != "Real" else variability
        unit, description = typed.get("unit", ""), first.get("description", "")  # the twin's (build.py)
        if var.dims:
            description += " (array: index " + ", ".join(f"{o} .. {o + d - 1}" for o, d in zip(var.origin, var.dims)) \
                + " of the FMI 2.0 names)"
        if description:
            attrib["description"] = description.strip()
        if unit and var.type == "Real":
            attrib["unit"] = unit
            units.add(unit)
        if first.get("initial"):
            attrib["initial"] = first.get("initial")
        element = ET.SubElement(variables, _FMI3_TYPES[var.type], attrib)
        if typed.get("start") is not None and first.get("initial") != "calculated":
            starts = [native[k][3] for k in var.elements]
            if var.type == "String":
                for k in var.elements:
                    ET.SubElement(element, "Start", {"value": next(iter(scalars[k])).get("start")})
            else:
                element.set("start", " ".join(repr(v) if var.type == "Real" else str(int(v)) if var.type == "Integer"
                                              else "true" if v else "false" for v in starts))
        for d in var.dims:
            ET.SubElement(element, "Dimension", {"start": str(d)})
        if var.causality == "output":
            outputs.append(vr)
        if first.get("initial") in ("calculated", "approx") and var.causality in ("output", "calculatedParameter"):
            initial_unknowns.append(vr)
    ET.SubElement(variables, "Float64", {"name": "time", "valueReference": str(len(table)), "causality": "independent",
                                         "variability": "continuous", "unit": "s",
                                         "description": "simulation time (not settable nor readable)"})
    for unit in sorted(units):
        ET.SubElement(ET.SubElement(unit_definitions, "Unit", {"name": unit}), "BaseUnit",
                      {k: str(v) for k, v in BASE_UNITS[unit].items()})
    structure = ET.SubElement(root, "ModelStructure")
    for vr in outputs:
        ET.SubElement(structure, "Output", {"valueReference": str(vr)})
    for vr in initial_unknowns:
        ET.SubElement(structure, "InitialUnknown", {"valueReference": str(vr)})
    ET.indent(root)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)


def _check_fmi(fmi: int) -> int:
    if fmi not in LAYERS:
        raise BuildError(f"FMI version {fmi!r} is not allowed; native FMUs are built for FMI {' or '.join(map(str, LAYERS))}")
    return fmi


def build_native_fmu(name: str, dest_dir: str | Path, fmi: int = 2, **options: int) -> Path:
    """Build native FMU ``name`` for FMI ``fmi`` (2 or 3) into ``dest_dir``; return its path. It
    holds this platform's binary and one for each cross-compiler found (:data:`CROSS`). Written
    to a temporary file and moved into place: a failed build leaves nothing behind."""
    _check_name(name)
    _check_fmi(fmi)
    options = _check_options(name, options)
    platform = PLATFORMS.get(sys.platform)
    if platform is None:
        raise BuildError(f"native FMUs are built for {', '.join(PLATFORMS)}; this is {sys.platform}")
    folders, suffix = platform
    with zipfile.ZipFile(ensure_built(name, **options)) as twin:
        twin_root = ET.fromstring(twin.read("modelDescription.xml"))
    guid = str(uuid.uuid5(uuid.NAMESPACE_URL, f"vtim-native/{name}/{native_digest(name, options, fmi)}"))
    dest_dir = Path(dest_dir)
    dest_dir.mkdir(parents=True, exist_ok=True)
    target = dest_dir / f"{name}.fmu"
    with tempfile.TemporaryDirectory(prefix="vtim_native_") as tmp:
        library = Path(tmp) / f"{model_identifier(name)}{suffix}"
        _compile(name, options, guid, library, fmi)
        native = variable_table(library) if fmi == 2 else None
        if fmi == 3:  # the scalar table of the same model, from its FMI 2.0 build
            scalar_library = Path(tmp) / "fmi2" / library.name
            scalar_library.parent.mkdir()
            _compile(name, options, guid, scalar_library, 2)
            native = variable_table(scalar_library)
        check_against_twin(native, twin_root, name)
        binaries = {f"binaries/{folders[fmi]}/{library.name}": library}
        for cc, (cross_folders, cross_suffix, extra) in cross_compilers().items():
            cross = Path(tmp) / cross_folders[fmi] / f"{model_identifier(name)}{cross_suffix}"
            cross.parent.mkdir()
            _compile(name, options, guid, cross, fmi, [cc], tuple(extra))
            binaries[f"binaries/{cross_folders[fmi]}/{cross.name}"] = cross
        description = (_model_description(twin_root, name, guid, native) if fmi == 2
                       else _model_description3(twin_root, name, guid, native, variable3_table(library)))
        staging = dest_dir / f".{name}.fmu.partial-{os.getpid()}"
        try:
            with zipfile.ZipFile(staging, "w", zipfile.ZIP_DEFLATED) as fmu:
                fmu.writestr("modelDescription.xml", description)
                for arcname, path in binaries.items():
                    fmu.write(path, arcname)
            os.replace(staging, target)
        finally:
            staging.unlink(missing_ok=True)
    return target


def ensure_built_native(name: str, fmi: int = 2, **options: int) -> Path:
    """A built native FMU for ``name`` and FMI ``fmi``, rebuilt only when its sources changed."""
    _check_name(name)  # (a name without a native build says so, before its options are looked at)
    options = _check_options(name, options)
    tag = "native" if _check_fmi(fmi) == 2 else f"native-fmi{fmi}"
    fmu = cache_dir() / f"{name}-{tag}-{native_digest(name, options, fmi)}" / f"{name}.fmu"
    return cached(fmu, lambda folder: build_native_fmu(name, folder, fmi, **options))
