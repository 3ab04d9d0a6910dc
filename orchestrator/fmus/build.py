"""Build the shipped FMUs from their packages with pythonfmu, and keep a build cache.

Each shipped FMU is a slave script inside its own package (``fmu_track`` or ``fmu_vehicle``);
the FMU bundles that package only, never the other one (both FMUs run in the master's
interpreter and share ``sys.modules``, so every slave script has a unique module name).

pythonfmu leaves gaps that :func:`build_fmu` closes by post-processing ``modelDescription.xml``:
calculated parameters (``n_contacts``, ``n_wheelsets``) must be listed in
``ModelStructure/InitialUnknowns`` (or ``fmpy validate`` rejects the FMU), and pythonfmu's
``Real`` has no ``unit``: every variable gets its unit and description from its package's
``variables.table()`` (the parameters' from their dataclass fields), and the units used are
declared in ``UnitDefinitions`` with their SI base units.
"""
from __future__ import annotations

import functools
import hashlib
import importlib
import json
import re
import os
import shutil
import tempfile
import xml.etree.ElementTree as ET
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

from ..errors import BuildError


@dataclass(frozen=True)
class ShippedFmu:
    """A shipped FMU: its package, its slave script, and the build options it accepts."""

    package: str
    script: str
    options: dict[str, int] = field(default_factory=dict)

    @property
    def package_dir(self) -> Path:
        module = __import__(self.package)
        return Path(module.__file__).resolve().parent


NATIVE_DIR = "native"  # in each FMU package: the C of its native FMUs (native_build.py), which a pythonfmu FMU leaves out
SHIPPED: dict[str, ShippedFmu] = {
    "track": ShippedFmu("fmu_track", "vtim_track_slave.py", {"n_contacts": 4, "compliance_reach": 3}),
    # the track with the Hertz contact inside (vtim build track --contact hertz)
    "track-contact": ShippedFmu("fmu_track", "vtim_track_contact_slave.py", {"n_contacts": 4, "compliance_reach": 3}),
    "car": ShippedFmu("fmu_vehicle", "vtim_car_slave.py", {}),
    "train": ShippedFmu("fmu_vehicle", "vtim_train_slave.py", {"n_cars": 3, "compliance_reach": 3}),
    "moving-loads": ShippedFmu("fmu_vehicle", "vtim_moving_loads_slave.py", {"n_loads": 4}),
}


MAX_CONTACTS = 64
"""Contact points (wheelsets) an FMU may be built with: 16 cars of 4 wheelsets. The FMUs carry
n² compliance variables, so 10,000 contacts would be 10⁸ variables (gigabytes)."""
LIMITS = {"n_contacts": (1, MAX_CONTACTS), "n_cars": (1, MAX_CONTACTS // 4), "n_loads": (1, MAX_CONTACTS),
          "compliance_reach": (0, MAX_CONTACTS - 1)}
"""Each build option's allowed range, (least, most); compliance_reach 0 keeps the diagonal only."""


def _check_options(name: str, options: dict[str, int]) -> dict[str, int]:
    if name not in SHIPPED:
        raise BuildError(f"unknown FMU {name!r}; the shipped FMUs are {', '.join(SHIPPED)}")
    allowed = SHIPPED[name].options
    merged = dict(allowed)
    for key, value in options.items():
        if key not in allowed:
            raise BuildError(f"FMU {name!r} has no build option {key!r}; allowed: {', '.join(allowed) or 'none'}")
        least, most = LIMITS[key]
        if not isinstance(value, int) or isinstance(value, bool) or not least <= value <= most:
            raise BuildError(f"build option {key} = {value!r} of FMU {name!r} is not allowed: must be a whole number "
                             f"from {least} to {most} (at most {MAX_CONTACTS} wheelsets: each FMU has n² "
                             "compliance variables)")
        merged[key] = value
    return merged


BASE_UNITS = {  # unit -> exponents of the SI base units (FMI 2.0 §2.2.2, BaseUnit)
    "1": {}, "m": {"m": 1}, "kg": {"kg": 1}, "s": {"s": 1}, "rad": {"rad": 1}, "m4": {"m": 4},
    "N": {"kg": 1, "m": 1, "s": -2}, "N/m": {"kg": 1, "s": -2}, "N.s/m": {"kg": 1, "s": -1},
    "N/m2": {"kg": 1, "m": -1, "s": -2}, "N.s/m2": {"kg": 1, "m": -1, "s": -1}, "N.m/rad": {"kg": 1, "m": 2, "s": -2, "rad": -1},
    "kg/m": {"kg": 1, "m": -1}, "kg.m2": {"kg": 1, "m": 2}, "m/s": {"m": 1, "s": -1}, "m/s2": {"m": 1, "s": -2},
    "m/N": {"kg": -1, "s": 2},
}

PYTHONFMU_VARIABLES = {  # pythonfmu's own logging switches
    "logAll": "pythonfmu: log every message", "logStatusWarning": "pythonfmu: log warnings",
    "logStatusDiscard": "pythonfmu: log discards", "logStatusError": "pythonfmu: log errors",
    "logStatusFatal": "pythonfmu: log fatal errors",
}

_INDEX = re.compile(r"\[\d+\]")


def index_pattern(name: str) -> str:
    """A variable name with its indices as ``[i]``, then ``[k]``: ``contact[2].compliance[3]`` →
    ``contact[i].compliance[k]`` (the keys of the packages' ``variables.table()``)."""
    marks = iter(("[i]", "[k]"))
    return _INDEX.sub(lambda m: next(marks, "[k]"), name)


def variable_table(package: str) -> dict[str, tuple[str, str]]:
    """{name or pattern: (unit, description)} of an FMU package's variables."""
    table = importlib.import_module(f"{package}.variables").table()
    return {**{name: ("", text) for name, text in PYTHONFMU_VARIABLES.items()}, **table}


def _describe_variables(root: ET.Element, table: dict[str, tuple[str, str]]) -> None:
    """Each variable's description and (Reals) unit from ``table``; the units declared."""
    used = set()
    for var in root.find("ModelVariables"):
        name = var.get("name")
        entry = table.get(name) or table.get(index_pattern(name))
        if entry is None:
            raise BuildError(f"FMU variable {name!r} has no unit and description in the package's variables.table()")
        unit, text = entry
        var.set("description", text)
        real = var.find("Real")
        if unit and real is not None:
            if unit not in BASE_UNITS:
                raise BuildError(f"unit {unit!r} of FMU variable {name!r} is not in BASE_UNITS")
            real.set("unit", unit)
            used.add(unit)
    if used:
        definitions = ET.Element("UnitDefinitions")
        for unit in sorted(used):
            ET.SubElement(ET.SubElement(definitions, "Unit", name=unit), "BaseUnit",
                          {k: str(v) for k, v in BASE_UNITS[unit].items()})
        after = [i for i, child in enumerate(root) if child.tag in ("ModelExchange", "CoSimulation")]
        root.insert(max(after) + 1 if after else 0, definitions)


def _patch_model_description(xml_text: bytes, table: dict[str, tuple[str, str]] | None = None) -> bytes:
    """List calculated parameters under ModelStructure/InitialUnknowns (FMI 2.0 §2.2.8); give
    every variable its unit and description from ``table`` (:func:`variable_table`)."""
    root = ET.fromstring(xml_text)
    if table is not None:
        _describe_variables(root, table)
    variables = root.find("ModelVariables")
    calculated = [
        str(index + 1)
        for index, var in enumerate(variables)
        if var.get("causality") == "calculatedParameter"
    ]
    structure = root.find("ModelStructure")
    if calculated and structure.find("InitialUnknowns") is None:
        initial = ET.SubElement(structure, "InitialUnknowns")
        for index in calculated:
            ET.SubElement(initial, "Unknown", index=index)
    ET.indent(root)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)


def _add_wrapper_binaries(fmu: zipfile.ZipFile, model_description) -> None:
    """Add pythonfmu's FMI wrapper libraries, as binaries/<platform>/<modelIdentifier>.<ext>.

    In a process that has already run a pythonfmu FMU, ``import pythonfmu`` may find the copy
    inside that FMU's resources, which has no libraries, and the builder then writes an FMU
    without binaries; the installed distribution's libraries are taken instead."""
    from importlib.metadata import distribution

    identifier = model_description.find("CoSimulation").get("modelIdentifier")
    source = Path(distribution("pythonfmu").locate_file("pythonfmu/resources/binaries"))
    libraries = [f for f in source.rglob("*") if f.suffix in (".so", ".dll", ".dylib")]
    if not libraries:
        raise BuildError(f"pythonfmu's FMI wrapper libraries are missing from {source}")
    for f in libraries:
        fmu.write(f, f"binaries/{f.parent.relative_to(source).as_posix()}/{identifier}{f.suffix}")


def build_fmu(name: str, dest_dir: str | Path, **options: int) -> Path:
    """Build shipped FMU ``name`` into ``dest_dir`` and return the FMU's path.

    ``options`` are the FMU's build options (e.g. ``n_contacts=32`` for the track), baked
    into the slave's constructor defaults because pythonfmu fixes the variables at build.
    The FMU is written to a temporary file first and moved into place, so a failed build
    leaves nothing half-written behind.
    """
    from pythonfmu.builder import FmuBuilder

    options = _check_options(name, options)
    shipped = SHIPPED[name]
    dest_dir = Path(dest_dir)
    dest_dir.mkdir(parents=True, exist_ok=True)
    target = dest_dir / f"{name}.fmu"
    with tempfile.TemporaryDirectory(prefix="vtim_build_") as tmp:
        # One module name per set of build options: builds with other options may run in the
        # same process, and Python would otherwise hand them the first one's class.
        suffix = "".join(f"_{k}{v}" for k, v in sorted(options.items()))
        script = Path(tmp) / f"{Path(shipped.script).stem}{suffix}.py"
        shutil.copyfile(shipped.package_dir / shipped.script, script)
        raw = FmuBuilder.build_FMU(
            script,
            dest=Path(tmp) / "raw.fmu",
            project_files={shipped.package_dir},
            newargs=options or None,
            canGetAndSetFMUstate=True,
            canSerializeFMUstate=True,
        )
        patched = Path(tmp) / "patched.fmu"
        with zipfile.ZipFile(raw) as src, zipfile.ZipFile(patched, "w", zipfile.ZIP_DEFLATED) as out:
            native = f"resources/{shipped.package}/{NATIVE_DIR}/"  # the native twins' C: not this FMU's
            for item in src.infolist():
                if "__pycache__" in item.filename or item.filename.startswith(native):
                    continue
                data = src.read(item.filename)
                if item.filename == "modelDescription.xml":
                    data = description = _patch_model_description(data, variable_table(shipped.package))
                out.writestr(item, data)
            if not any(n.startswith("binaries/") for n in src.namelist()):
                _add_wrapper_binaries(out, ET.fromstring(description))
        staging = dest_dir / f".{name}.fmu.partial-{os.getpid()}"
        try:
            shutil.copyfile(patched, staging)
            os.replace(staging, target)  # atomic: readers never see a half-written FMU
        finally:  # interrupted or failed: no partial file left in the cache either
            staging.unlink(missing_ok=True)
    return target


def source_digest(name: str, options: dict[str, int]) -> str:
    """Hash of everything an FMU is built from: its package's sources and build options."""
    shipped = SHIPPED[name]
    digest = hashlib.sha256(json.dumps([name, sorted(options.items())]).encode())
    digest.update(Path(__file__).read_bytes())  # (this module post-processes the model description)
    for path in sorted(p for p in shipped.package_dir.rglob("*") if p.suffix in (".py", ".c", ".h")  # .c, .h: compiled kernels
                       and p.relative_to(shipped.package_dir).parts[0] != NATIVE_DIR):
        digest.update(path.relative_to(shipped.package_dir).as_posix().encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


def cache_dir() -> Path:
    """Where built FMUs are kept: ``$VTIM_CACHE`` or ``~/.cache/vtim/fmus``."""
    base = os.environ.get("VTIM_CACHE")
    if base:
        return Path(base)
    try:
        return Path.home() / ".cache" / "vtim" / "fmus"
    except RuntimeError:  # no HOME and no user entry
        from ..errors import HostEnvironmentError

        raise HostEnvironmentError("no home folder for the FMU cache; set VTIM_CACHE to a writable folder") from None


def content_digest(path: Path) -> str:
    """SHA-256 of a file's bytes (hex); computed once per process for a file of one size and
    modification time (a run verifies its cached FMUs and records them in its identity)."""
    stat = os.stat(path)
    return _digest(str(Path(path).resolve()), stat.st_size, stat.st_mtime_ns)


@functools.lru_cache(maxsize=64)
def _digest(path: str, size: int, mtime_ns: int) -> str:
    with open(path, "rb") as f:
        return hashlib.file_digest(f, "sha256").hexdigest()


def _recorded(fmu: Path) -> Path:
    """The file beside a cached FMU that records its content hash when it was built."""
    return fmu.with_name(fmu.name + ".sha256")


def _verified(fmu: Path) -> bool:
    """A cached FMU whose content hash is the one recorded when it was built: not a leftover of
    a killed build, not truncated or altered since (a truncated binary would crash the loader)."""
    try:
        return _recorded(fmu).read_text().strip() == content_digest(fmu)
    except OSError:
        return False


def cached(fmu: Path, build) -> Path:
    """``fmu`` from the cache, verified against the content hash recorded when it was built; made
    by ``build(folder)`` (again) when it is absent, truncated or altered."""
    if not _verified(fmu):
        try:
            build(fmu.parent)
            staging = _recorded(fmu).with_name(f".{fmu.name}.sha256.partial-{os.getpid()}")
            staging.write_text(content_digest(fmu) + "\n")
            os.replace(staging, _recorded(fmu))
        except OSError as exc:
            from ..errors import HostEnvironmentError, describe_os_error

            raise HostEnvironmentError(f"the FMU cache {cache_dir()} cannot be used ({describe_os_error(exc)}); "
                                       "set VTIM_CACHE to a writable folder") from None
    return fmu


def ensure_built(name: str, **options: int) -> Path:
    """Return a built FMU for ``name`` from the cache (:func:`cached`), built again when its
    package source changed or the cached file differs."""
    options = _check_options(name, options)
    fmu = cache_dir() / f"{name}-{source_digest(name, options)}" / f"{name}.fmu"
    return cached(fmu, lambda folder: build_fmu(name, folder, **options))
