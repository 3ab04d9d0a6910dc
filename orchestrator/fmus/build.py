"""Build the shipped FMUs from their packages with pythonfmu, and keep a build cache.

Each shipped FMU is a slave script inside its own package (``fmu_track`` or ``fmu_vehicle``);
the FMU bundles that package only, never the other one (both FMUs run in the master's
interpreter and share ``sys.modules``, so every slave script has a unique module name).

pythonfmu leaves two gaps that ``fmpy validate`` rejects, which :func:`build_fmu` closes by
post-processing ``modelDescription.xml``: calculated parameters (``n_contacts``,
``n_wheelsets``) must be listed in ``ModelStructure/InitialUnknowns``.
"""
from __future__ import annotations

import hashlib
import json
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


SHIPPED: dict[str, ShippedFmu] = {
    "track": ShippedFmu("fmu_track", "vtim_track_slave.py", {"n_contacts": 4, "compliance_reach": 3}),
    # the track with the Hertz contact inside (vtim build track --contact hertz)
    "track-contact": ShippedFmu("fmu_track", "vtim_track_contact_slave.py", {"n_contacts": 4}),
    "car": ShippedFmu("fmu_vehicle", "vtim_car_slave.py", {}),
    "train": ShippedFmu("fmu_vehicle", "vtim_train_slave.py", {"n_cars": 3, "compliance_reach": 3}),
    "moving-loads": ShippedFmu("fmu_vehicle", "vtim_moving_loads_slave.py", {"n_loads": 4}),
}


def _check_options(name: str, options: dict[str, int]) -> dict[str, int]:
    if name not in SHIPPED:
        raise BuildError(f"unknown FMU {name!r}; the shipped FMUs are {', '.join(SHIPPED)}")
    allowed = SHIPPED[name].options
    merged = dict(allowed)
    for key, value in options.items():
        if key not in allowed:
            raise BuildError(f"FMU {name!r} has no build option {key!r}; allowed: {', '.join(allowed) or 'none'}")
        if not isinstance(value, int) or isinstance(value, bool) or value < 1:
            raise BuildError(f"build option {key}={value!r} of FMU {name!r} must be a whole number >= 1")
        merged[key] = value
    return merged


def _patch_model_description(xml_text: bytes) -> bytes:
    """List calculated parameters under ModelStructure/InitialUnknowns (FMI 2.0 §2.2.8)."""
    root = ET.fromstring(xml_text)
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
            for item in src.infolist():
                if "__pycache__" in item.filename:
                    continue
                data = src.read(item.filename)
                if item.filename == "modelDescription.xml":
                    data = description = _patch_model_description(data)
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
    for path in sorted(p for p in shipped.package_dir.rglob("*") if p.suffix in (".py", ".c", ".h")):  # .c, .h: compiled kernels
        digest.update(path.relative_to(shipped.package_dir).as_posix().encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


def cache_dir() -> Path:
    """Where built FMUs are kept: ``$VTIM_CACHE`` or ``~/.cache/vtim/fmus``."""
    base = os.environ.get("VTIM_CACHE")
    return Path(base) if base else Path.home() / ".cache" / "vtim" / "fmus"


def _complete(fmu: Path) -> bool:
    """An FMU file with its model description and a binary (not a leftover of a killed build)."""
    try:
        with zipfile.ZipFile(fmu) as z:
            names = z.namelist()
    except (OSError, zipfile.BadZipFile):
        return False
    return "modelDescription.xml" in names and any(n.startswith("binaries/") for n in names)


def ensure_built(name: str, **options: int) -> Path:
    """Return a built FMU for ``name``, rebuilding only when its package source changed."""
    options = _check_options(name, options)
    folder = cache_dir() / f"{name}-{source_digest(name, options)}"
    fmu = folder / f"{name}.fmu"
    if not _complete(fmu):
        build_fmu(name, folder, **options)
    return fmu
