"""System files for other FMI masters (``vtim export osp|ssp|fmu``; INTERFACE.md, "System files").

A scenario becomes the vehicle FMU + the track-with-contact FMU (the Hertz contact, the rail
irregularity and the static offset inside; fmu_track/vtim_track_contact_slave.py), connected
name to name, with the scenario's parameters as start values and its Δt as the fixed step:

* ``OspSystemStructure.xml`` (libcosim / Open Simulation Platform) next to the FMUs;
* an SSP 1.0 archive: ``SystemStructure.ssd`` (validates against the SSP 1.0 schema; the step
  size is in the OSP ``FixedStepAlgorithm`` annotation, the only place libcosim reads it from)
  with the FMUs under ``resources/``;
* one FMU, a container made by fmu-manipulation-toolbox (:func:`export_fmu`): the two FMUs
  inside, linked as in the system files, the start values as the container's, stepped one after
  the other at the scenario's Δt, the vehicle first; its outputs are the two FMUs' outputs by
  their own names.

The track with contact carries the scenario's rail record and contact law
(:mod:`orchestrator.contact_track`, which ``vtim run`` uses too): the irregularity sampled every
1 cm (or a tenth of a step's travel) as ``resources/irregularity.npz`` (native:
``irregularity.bin``), ``[contact]`` as its contact-law parameters. So whatever a scenario can
describe runs there unchanged.

The start values are written twice, so that every engine applies them: in the system file
(OSP ``InitialValues``; SSP: one parameter set, named ``scenario``, in each component's
bindings) and as the exported FMUs' own start values in their ``modelDescription.xml``
(:func:`with_start_values`) and ``resources/start_values.json`` (which vtim's FMUs apply at
instantiation, fmu_track/start_values.py), for an engine that
ignores SSP parameter bindings. Parameters are checked as ``vtim run`` checks them
(:func:`check_parameters`) and the bundled rail is bounded
(:data:`~orchestrator.contact_track.MAX_SAMPLES`) before anything is written.
"""
from __future__ import annotations

import dataclasses
import json
import os
import shutil
import tempfile
import zipfile
from dataclasses import dataclass, replace
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np
from fmpy import read_model_description

from .contact_track import RECORD, contact_track_parameters, irregularity_samples, record_bytes
from .errors import InterfaceError, ScenarioError
from .fmus.native_build import NATIVE
from .interface import contact_track_signals
from .scenario import Scenario

TRACK_FMU = "track-contact.fmu"
START_VALUES = "start_values.json"  # the exported FMUs' start values, exactly (fmu_track/start_values.py)


@dataclass(frozen=True)
class System:
    """What a system file says: two FMUs, their start values, the connections, the step."""

    fmus: dict[str, Path]  # simulator name -> FMU file
    start_values: dict[str, dict[str, float | bool | str]]
    connections: list[tuple[str, str, str, str]]  # (from simulator, output, to simulator, input)
    kinds: dict[tuple[str, str], str]  # (simulator, variable) -> "input" | "output"
    dt: float
    stop_time: float


def _causalities(path: Path) -> dict[str, str]:
    """Causality of every variable of an FMU, by name."""
    try:
        md = read_model_description(str(path), validate=False)
    except Exception as exc:  # fmpy raises bare Exceptions (and zip errors) for broken files
        raise InterfaceError(f"{path} is not a readable FMU: {' '.join(str(exc).split())}") from None
    return {v.name: v.causality for v in md.modelVariables}


def _types(path: Path) -> dict[str, str]:
    """FMI type of every parameter of an FMU, by name."""
    md = read_model_description(str(path), validate=False)
    return {v.name: v.type for v in md.modelVariables if v.causality == "parameter"}


def check_parameters(scenario: Scenario, vehicle_fmu: Path, track_fmu: Path) -> None:
    """The scenario's parameters as ``vtim run`` checks them, before anything is written: names
    and types against the FMUs' model descriptions, values against the models' own checks (the
    track's parameter sets; a built-in vehicle's model), so that a system file never carries
    what ``vtim run`` refuses (``element_length = 0``, ``rail_E = -1``, ``no_such_param``)."""
    from fmu_track.parameters import MeshParams, TrackParams, WindowParams

    from .fmus.build import SHIPPED
    from .run import check_parameters as check_names

    check_names("vehicle", scenario.vehicle_parameters, _types(vehicle_fmu))
    check_names("track", scenario.track_parameters, _types(track_fmu))
    for cls in (TrackParams, MeshParams, WindowParams):
        own = {f.name: scenario.track_parameters[f.name] for f in dataclasses.fields(cls)
               if f.name in scenario.track_parameters}
        try:
            cls(**own)
        except (ValueError, TypeError) as exc:
            raise ScenarioError(f"track.parameters: {' '.join(str(exc).split())}") from None
    if scenario.vehicle in SHIPPED:
        from .run import _monolithic_cores

        try:  # both models built in process from the parameters, as the FMUs build them at initialisation
            _monolithic_cores(dataclasses.replace(scenario, coupling="monolithic"))
        except ScenarioError:
            raise
        except ValueError as exc:
            raise ScenarioError(f"the scenario's parameters are refused by the models: {' '.join(str(exc).split())}") from None


def with_start_values(description: bytes, start_values: dict) -> bytes:
    """``modelDescription.xml`` with ``start_values`` (name -> value) as its parameters' start
    values, so that an engine that sets no parameter runs the scenario (fmu_track/start_values.py
    and fmu_vehicle/start_values.py apply the same values in vtim's FMUs from
    resources/start_values.json)."""
    import xml.etree.ElementTree as ET

    root = ET.fromstring(description)
    found = set()
    for element in root.iter("ScalarVariable"):
        name = element.get("name")
        if name in start_values and element.get("causality") == "parameter":
            kind = next(iter(element))
            value = start_values[name]
            kind.set("start", ("true" if value else "false") if isinstance(value, bool) else
                     repr(float(value)) if kind.tag == "Real" else str(value))
            found.add(name)
    missing = sorted(set(start_values) - found)
    if missing:
        raise ScenarioError(f"the FMU has no parameter {missing[0]!r} to start from")
    ET.indent(root)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)


def _exported_copy(fmu: Path, target: Path, start_values: dict, resources: dict[str, bytes]) -> None:
    """Copy ``fmu`` to ``target`` with ``start_values`` in its model description and
    ``resources`` (name -> bytes) added under resources/."""
    added = {f"resources/{name}": data for name, data in resources.items()}
    with zipfile.ZipFile(fmu) as src, zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED) as out:
        for item in src.infolist():
            if item.filename in added:
                continue
            data = src.read(item.filename)
            out.writestr(item, with_start_values(data, start_values) if item.filename == "modelDescription.xml" else data)
        for name, data in added.items():
            out.writestr(name, data)


def build_system(scenario: Scenario, folder: Path, master_order: str = "parallel") -> System:
    """Write the two FMUs of ``scenario`` into ``folder`` and describe the system; ``master_order``
    (the track FMU's parameter): how the engine that runs it steps the two FMUs."""
    from .run import resolve_fmu, track_options, wheelset_span

    if scenario.coupling == "monolithic":
        raise ScenarioError("coupling = 'monolithic' cannot be exported: a system file couples FMUs")
    if scenario.track != "track":
        raise ScenarioError(f"track = {scenario.track!r} cannot be exported: the system files use the built-in "
                            "track with the contact inside (vtim build track --contact hertz)")
    vehicle_src = resolve_fmu(scenario.vehicle, scenario.vehicle_build, scenario.fmus)
    vehicle = _causalities(vehicle_src)
    n = sum(1 for i in range(1, 10_000) if f"wheelset[{i}].force" in vehicle and vehicle[f"wheelset[{i}].force"] == "input")
    if n == 0:
        raise ScenarioError(f"vehicle FMU {vehicle_src} has no input wheelset[1].force (INTERFACE.md)")
    # the track's compliance inputs |i - k| <= reach (the train's build option, else the default):
    # only those it has are connected (contact_track_signals)
    track_build = {**track_options(scenario), "n_contacts": n}
    track_src = resolve_fmu("track-contact", track_build, scenario.fmus)
    track = _causalities(track_src)
    check_parameters(scenario, vehicle_src, track_src)
    vehicle_file, track_file = folder / f"vehicle-{vehicle_src.name}", folder / TRACK_FMU
    x, r = irregularity_samples(scenario, behind_m=wheelset_span(scenario, vehicle_src))

    connections = [("vehicle", name, "track", name) for name in contact_track_signals(
        n, lambda name: vehicle.get(name) == "output", lambda name: track.get(name) == "input")]
    connections += [("track", f"wheelset[{i}].force", "vehicle", f"wheelset[{i}].force") for i in range(1, n + 1)]
    kinds = {(a, va): "output" for a, va, _, _ in connections} | {(b, vb): "input" for _, _, b, vb in connections}
    vehicle_start = {"speed": scenario.vehicle_speed, "x_start": scenario.x_start_m, **scenario.vehicle_parameters}
    if "direct_feedthrough" in vehicle:
        vehicle_start["direct_feedthrough"] = True  # outputs for the forces set last (docs/model.md)
    native_vehicle = scenario.fmus == "native" and scenario.vehicle in NATIVE
    native_track = scenario.fmus == "native" and "track-contact" in NATIVE
    track_start = {**contact_track_parameters(scenario), "master_order": master_order}  # (the native twin's too)
    # A native FMU's defaults are its binary's own, so its model description keeps them and the
    # system file's start values set the scenario's (docs/native-fmus.md); a pythonfmu FMU also
    # carries them, in its description and in resources/start_values.json.
    _exported_copy(vehicle_src, vehicle_file, {} if native_vehicle else vehicle_start,
                   {} if native_vehicle else {START_VALUES: json.dumps(vehicle_start).encode()})
    _exported_copy(track_src, track_file, {} if native_track else track_start,
                   {RECORD["native"]: record_bytes("native", x, r)} if native_track else
                   {RECORD["python"]: record_bytes("python", x, r), START_VALUES: json.dumps(track_start).encode()})
    return System({"vehicle": vehicle_file, "track": track_file}, {"vehicle": vehicle_start, "track": track_start},
                  connections, kinds, scenario.dt_s, scenario.steps * scenario.dt_s)


def _typed(value) -> tuple[str, str]:
    """(OSP/SSV type element, value text) of a start value."""
    if isinstance(value, bool):
        return "Boolean", "true" if value else "false"
    if isinstance(value, int):
        return "Real", repr(float(value))
    if isinstance(value, float):
        return "Real", repr(value)
    return "String", str(value)


def osp_xml(system: System) -> str:
    """OspSystemStructure.xml of ``system`` (FMUs next to it)."""
    lines = ['<?xml version="1.0" encoding="UTF-8"?>',
             '<OspSystemStructure xmlns="http://opensimulationplatform.com/MSMI/OSPSystemStructure" version="0.1">',
             "  <StartTime>0.0</StartTime>", f"  <BaseStepSize>{system.dt!r}</BaseStepSize>",
             "  <Algorithm>fixedStep</Algorithm>", "  <Simulators>"]
    for name, path in system.fmus.items():
        lines.append(f"    <Simulator name={quoteattr(name)} source={quoteattr(path.name)}>")
        lines.append("      <InitialValues>")
        for variable, value in system.start_values[name].items():
            kind, text = _typed(value)
            lines.append(f"        <InitialValue variable={quoteattr(variable)}><{kind} value={quoteattr(text)}/></InitialValue>")
        lines += ["      </InitialValues>", "    </Simulator>"]
    lines += ["  </Simulators>", "  <Connections>"]
    for a, va, b, vb in system.connections:
        lines += ["    <VariableConnection>", f"      <Variable simulator={quoteattr(a)} name={quoteattr(va)}/>",
                  f"      <Variable simulator={quoteattr(b)} name={quoteattr(vb)}/>", "    </VariableConnection>"]
    lines += ["  </Connections>", "</OspSystemStructure>", ""]
    return "\n".join(lines)


PARAMETER_SET = "scenario"  # the one name of every component's parameter set: an engine that applies one
# named set (Ecos) applies them all; the same values are the FMUs' own start values (with_start_values)
SSD_NAMESPACES = ('xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription" '
                  'xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon" '
                  'xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues" '
                  'xmlns:osp="http://opensimulationplatform.com/SSP/OSPAnnotations"')


def ssd_xml(system: System) -> str:
    """SystemStructure.ssd (SSP 1.0) of ``system`` (FMUs under resources/); libcosim matches the
    prefixes ssd:, ssc:, ssv:, osp: literally, so they are written as such."""
    lines = ['<?xml version="1.0" encoding="UTF-8"?>',
             f'<ssd:SystemStructureDescription {SSD_NAMESPACES} name="vtim" version="1.0">',
             '  <ssd:System name="vtim">', "    <ssd:Elements>"]
    for name, path in system.fmus.items():
        lines.append(f'      <ssd:Component name={quoteattr(name)} type="application/x-fmu-sharedlibrary" '
                     f'source={quoteattr("resources/" + path.name)}>')
        lines.append("        <ssd:Connectors>")
        for (simulator, variable), kind in sorted(system.kinds.items()):
            if simulator == name:
                lines.append(f"          <ssd:Connector name={quoteattr(variable)} kind={quoteattr(kind)}><ssc:Real/></ssd:Connector>")
        lines += ["        </ssd:Connectors>", "        <ssd:ParameterBindings>", "          <ssd:ParameterBinding>",
                  "            <ssd:ParameterValues>",
                  f'              <ssv:ParameterSet version="1.0" name={quoteattr(PARAMETER_SET)}>',
                  "                <ssv:Parameters>"]
        for variable, value in system.start_values[name].items():
            kind, text = _typed(value)
            lines.append(f"                  <ssv:Parameter name={quoteattr(variable)}><ssv:{kind} value={quoteattr(text)}/></ssv:Parameter>")
        lines += ["                </ssv:Parameters>", "              </ssv:ParameterSet>", "            </ssd:ParameterValues>",
                  "          </ssd:ParameterBinding>", "        </ssd:ParameterBindings>", "      </ssd:Component>"]
    lines += ["    </ssd:Elements>", "    <ssd:Connections>"]
    for a, va, b, vb in system.connections:
        lines.append(f"      <ssd:Connection startElement={quoteattr(a)} startConnector={quoteattr(va)} "
                     f"endElement={quoteattr(b)} endConnector={quoteattr(vb)}/>")
    lines += ["    </ssd:Connections>", "  </ssd:System>",
              f'  <ssd:DefaultExperiment startTime="0.0" stopTime="{system.stop_time!r}">',
              "    <ssd:Annotations>", '      <ssc:Annotation type="com.opensimulationplatform">',
              f'        <osp:Algorithm><osp:FixedStepAlgorithm baseStepSize="{system.dt!r}"/></osp:Algorithm>',
              "      </ssc:Annotation>", "    </ssd:Annotations>", "  </ssd:DefaultExperiment>",
              "</ssd:SystemStructureDescription>", ""]
    return "\n".join(lines)


FMI3_REFUSED = {
    "osp": "libcosim, the OSP engine, loads FMI 1.0 and 2.0 FMUs only (libcosimpy 0.0.6 stops with "
           "\"Unsupported FMI version\"; FMI 3.0 support is open: open-simulation-platform/libcosim#741)",
    "ssp": "an SSP 1.0 system has no FMI 3.0 types and no array connectors (both came with SSP 2.0), and the "
           "FMI 3.0 FMUs hold their per-wheelset quantities as arrays",
    "fmu": "the container vtim writes is FMI 2.0 (fmu-manipulation-toolbox 2.0 can make FMI 3.0 containers, but "
           "vtim does not link FMI 3.0 array variables in one yet)",
}
"""Why ``vtim export <format> --fmi 3`` is refused, by format (docs/native-fmus.md, "System files
and FMI 3.0")."""


def check_fmi(scenario: Scenario, fmt: str) -> None:
    """Refuse a scenario whose built-in FMUs are FMI 3.0 (``run.fmi = 3``) for format ``fmt``,
    before anything is built or written: :data:`FMI3_REFUSED` says why."""
    if scenario.fmi != 2:
        raise ScenarioError(f"export {fmt} of FMI {scenario.fmi}.0 FMUs is not possible: {FMI3_REFUSED[fmt]}; "
                            f"export them as FMI 2.0 (without --fmi 3)")


def export_osp(scenario: Scenario, dest: str | Path, master_order: str = "parallel") -> Path:
    """``dest``/OspSystemStructure.xml with the FMUs next to it; ``dest`` must not exist yet
    (it is written to a temporary folder first, so a failure leaves nothing behind)."""
    check_fmi(scenario, "osp")
    dest = Path(dest)
    if dest.exists():
        raise ScenarioError(f"--dest {dest} exists already; choose another folder")
    staging = Path(tempfile.mkdtemp(prefix=".vtim-export-", dir=dest.parent if dest.parent.exists() else None))
    try:
        system = build_system(scenario, staging, master_order)
        (staging / "OspSystemStructure.xml").write_text(osp_xml(system))
        dest.parent.mkdir(parents=True, exist_ok=True)
        shutil.move(str(staging), dest)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return dest / "OspSystemStructure.xml"


def _new_file(dest: str | Path, suffix: str, whose: str) -> Path:
    """``dest`` as a Path, refused unless it ends in ``suffix``, does not exist yet and its folder does."""
    dest = Path(dest)
    if dest.suffix != suffix:
        raise ScenarioError(f"--dest {dest} is not allowed: {whose} name ends in {suffix}")
    if dest.exists():
        raise ScenarioError(f"--dest {dest} exists already; choose another file")
    if not dest.parent.is_dir():
        raise ScenarioError(f"--dest {dest} is not allowed: folder {dest.parent} does not exist")
    return dest


def export_ssp(scenario: Scenario, dest: str | Path, master_order: str = "parallel") -> Path:
    """The SSP 1.0 archive ``dest`` (.ssp): SystemStructure.ssd and resources/*.fmu."""
    check_fmi(scenario, "ssp")
    dest = _new_file(dest, ".ssp", "an SSP archive's")
    with tempfile.TemporaryDirectory(prefix="vtim-export-") as tmp:
        system = build_system(scenario, Path(tmp), master_order)
        partial = Path(tmp) / "system.ssp"
        with zipfile.ZipFile(partial, "w", zipfile.ZIP_DEFLATED) as archive:
            archive.writestr("SystemStructure.ssd", ssd_xml(system))
            for path in system.fmus.values():
                archive.write(path, f"resources/{path.name}")
        staging = dest.with_name(f".{dest.name}.partial-{os.getpid()}")
        shutil.copyfile(partial, staging)
        os.replace(staging, dest)
    return dest


CONTAINER_OUTPUTS = ("vehicle", "track")  # whose outputs the container exposes: all, by their own names
CONTAINER_ORDER = "vehicle-first"  # the container steps its FMUs one after the other, the vehicle first


def container_fmu(system: System, folder: Path, name: str) -> Path:
    """``folder``/``name`` (.fmu): an FMU container (fmu-manipulation-toolbox's ``FMUContainer``)
    of the system's FMUs (in ``folder``), linked as the system's connections, with its start
    values as the container's (so a native FMU, whose description keeps its own defaults, runs
    the scenario), stepped at the system's Δt one after the other, the vehicle first (its
    ``sequential`` mode; the track's ``master_order`` says so: it then solves the contact with
    the wheels at the step's end, as ``vtim run`` does). Every output of both FMUs is an output
    of the container under its own name (the vehicle's and the track's output names differ:
    INTERFACE.md)."""
    import logging

    from fmu_manipulation_toolbox.container import FMUContainer, FMUContainerError

    logging.getLogger("fmu_manipulation_toolbox").setLevel(logging.ERROR)  # (it logs every port at INFO)
    # Embedded by the simulator names: the container names its link variables <FMU>.<variable>,
    # and "vehicle-car" is no legal structured name
    files = {simulator: f"{simulator}.fmu" for simulator in system.fmus}
    container = FMUContainer(Path(name).stem, folder)
    try:
        for simulator, path in system.fmus.items():
            container.get_fmu(path.name, files[simulator])
        for a, va, b, vb in system.connections:
            container.add_link(files[a], va, files[b], vb)
        for simulator, values in system.start_values.items():
            for variable, value in values.items():
                container.add_start_value(files[simulator], variable, _typed(value)[1])
        for simulator in CONTAINER_OUTPUTS:
            for variable, causality in _causalities(system.fmus[simulator]).items():
                if causality == "output":
                    container.add_output(files[simulator], variable, variable)
        container.make_fmu(name, system.dt, sequential=True)
    except FMUContainerError as exc:
        raise InterfaceError(f"the FMU container cannot be made: {' '.join(str(exc.reason).split())}") from None
    _rewrite_member(folder / name, "modelDescription.xml",
                    lambda data: _container_description(data, system))
    return folder / name


def _container_description(description: bytes, system: System) -> bytes:
    """The container's ``modelDescription.xml`` with the scenario's duration as its default
    experiment's stop time (s), each variable's unit as the embedded FMU has it (the container's
    outputs by their own names, its link variables as ``<simulator>.<name>``; fmu-manipulation-toolbox
    2.0 copies no unit) with their ``UnitDefinitions``, and without the outputs of
    ``initial="exact"`` among its ``InitialUnknowns`` (FMI 2.0 §2.2.8 lists only approx and
    calculated ones there; the toolbox lists every output, which ``fmpy validate`` refuses)."""
    import xml.etree.ElementTree as ET

    root = ET.fromstring(description)
    experiment = root.find("DefaultExperiment")
    experiment.set("startTime", "0.0")
    experiment.set("stopTime", repr(system.stop_time))
    units, definitions = {}, {}
    for simulator, path in system.fmus.items():
        with zipfile.ZipFile(path) as fmu:
            embedded = ET.fromstring(fmu.read("modelDescription.xml"))
        for unit in embedded.iterfind("UnitDefinitions/Unit"):
            definitions.setdefault(unit.get("name"), unit)
        for var in embedded.iterfind("ModelVariables/ScalarVariable"):
            unit = var.find("Real").get("unit") if var.find("Real") is not None else None
            if unit:
                units[f"{simulator}.{var.get('name')}"] = unit
                if var.get("causality") == "output":
                    units[var.get("name")] = unit
    used = set()
    for var in root.iterfind("ModelVariables/ScalarVariable"):
        real, unit = var.find("Real"), units.get(var.get("name"))
        if real is not None and unit in definitions:
            real.set("unit", unit)
            used.add(unit)
    if used and root.find("UnitDefinitions") is None:
        table = ET.Element("UnitDefinitions")
        table.extend(definitions[unit] for unit in sorted(used))
        root.insert(list(root).index(root.find("CoSimulation")) + 1, table)
    variables = list(root.find("ModelVariables"))
    unknowns = root.find("ModelStructure/InitialUnknowns")
    if unknowns is not None:
        for unknown in list(unknowns):
            if variables[int(unknown.get("index")) - 1].get("initial") == "exact":
                unknowns.remove(unknown)
        if not len(unknowns):
            root.find("ModelStructure").remove(unknowns)
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)


def _rewrite_member(archive: Path, member: str, change) -> None:
    """Replace ``member`` of the zip ``archive`` by ``change(its bytes)``."""
    rewritten = archive.with_name(archive.name + ".rewritten")
    with zipfile.ZipFile(archive) as src, zipfile.ZipFile(rewritten, "w", zipfile.ZIP_DEFLATED) as out:
        for item in src.infolist():
            data = src.read(item.filename)
            out.writestr(item, change(data) if item.filename == member else data)
    os.replace(rewritten, archive)


def export_fmu(scenario: Scenario, dest: str | Path) -> Path:
    """The FMU ``dest`` (.fmu): the scenario's vehicle and the track with contact in one FMU
    container (:func:`container_fmu`), for tools that take one FMU. Written in a temporary
    folder and moved into place, so a failure leaves nothing at ``dest``."""
    check_fmi(scenario, "fmu")
    dest = _new_file(dest, ".fmu", "an FMU's")
    with tempfile.TemporaryDirectory(prefix="vtim-export-") as tmp:
        system = build_system(scenario, Path(tmp), CONTAINER_ORDER)
        built = container_fmu(system, Path(tmp), "vtim.fmu")
        staging = dest.with_name(f".{dest.name}.partial-{os.getpid()}")
        try:
            shutil.copyfile(built, staging)
            os.replace(staging, dest)
        finally:
            staging.unlink(missing_ok=True)
    return dest


def register(subparsers) -> None:
    """``vtim export osp|ssp|fmu [SCENARIO] --dest ...``."""
    export = subparsers.add_parser(
        "export", help="write an OSP or SSP system file, or one FMU container, of a scenario for other FMI tools",
        description="Write the scenario's vehicle FMU and the track FMU with the contact inside, connected name "
                    "to name, with its parameters as start values and its dt as the fixed step: as an OSP "
                    "folder, an SSP archive, or one FMU that contains both (fmu-manipulation-toolbox).")
    export.add_argument("format", choices=("osp", "ssp", "fmu"),
                        help="osp: folder with OspSystemStructure.xml; ssp: .ssp archive; fmu: one FMU container")
    export.add_argument("scenario", nargs="?", help="scenario TOML file (default: the built-in default scenario)")
    export.add_argument("--dest", required=True, help="osp: folder to create; ssp: archive file to write (.ssp); "
                                                      "fmu: FMU file to write (.fmu)")
    export.add_argument("--native", action="store_true", help="the built-in FMUs as native C FMUs, which need no "
                                                              "Python (docs/native-fmus.md; as run.fmus = \"native\")")
    export.add_argument("--fmi", type=int, choices=(2, 3), help="with --native: the FMI version of the built-in "
                        "FMUs (default 2; 3 is refused for every format, and the error says why: docs/native-fmus.md)")
    export.add_argument("--master-order", choices=("parallel", "vehicle-first", "track-first"),
                        help="osp, ssp: how the engine steps the FMUs: parallel (the default: libcosim, Ecos, "
                             "fmucontainer's default) or sequential, vehicle or track first (docs/reliability.md); "
                             "fmu: the container steps them vehicle first")
    export.set_defaults(handler=_export)


def _export(args) -> int:
    from .scenario import from_toml

    scenario = from_toml(args.scenario) if args.scenario else Scenario()
    if args.native:
        scenario = replace(scenario, fmus="native")
    if args.fmi is not None:
        if not args.native and args.fmi != 2:
            raise ScenarioError(f"--fmi {args.fmi} is not allowed without --native: the pythonfmu FMUs are FMI 2.0")
        scenario = replace(scenario, fmi=args.fmi)
    if args.format == "fmu":
        if args.master_order not in (None, CONTAINER_ORDER):
            raise ScenarioError(f"--master-order {args.master_order} is not allowed with fmu: the container steps "
                                f"its FMUs one after the other, {CONTAINER_ORDER}")
        written = export_fmu(scenario, args.dest)
    else:
        written = (export_osp if args.format == "osp" else export_ssp)(scenario, args.dest,
                                                                       args.master_order or "parallel")
    print(written)
    return 0


def libcosim_run(system_file: str | Path, steps: int, simulator: str = "track",
                 variables: tuple[str, ...] = (), observe: bool = True) -> dict:
    """Run an exported system in libcosim (``pip install libcosimpy``) for ``steps`` fixed steps
    with its last-value observer (``observe``; always when ``variables`` are asked for), and return {"t": times (s), name: values} of ``variables`` of
    ``simulator`` after every step, and "wall_time_s" and "cpu_time_s" (all threads) of the stepping. An OSP folder's
    OspSystemStructure.xml or an .ssp archive. Run it in a process of its own that leaves with
    ``os._exit`` (pythonfmu FMUs can abort a normal interpreter exit)."""
    import time

    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver

    log_output_level(CosimLogLevel.WARNING)
    path = str(system_file)
    execution = (CosimExecution.from_ssp_file(path) if path.endswith(".ssp")
                 else CosimExecution.from_osp_config_file(path))
    observer = CosimObserver.create_last_value() if observe or variables else None
    if observer is not None:
        execution.add_observer(observer)
    index = execution.slave_index_from_instance_name(simulator)
    refs = {v.name.decode(): v.reference for v in execution.slave_variables(index)}
    wanted = [refs[name] for name in variables]
    times, values = [], []
    started, cpu = time.perf_counter(), time.process_time()
    for _ in range(steps):
        if not execution.step():
            raise RuntimeError(f"libcosim stopped after {len(times)} steps: {execution.status()}")
        times.append(execution.status().current_time * 1e-9)
        values.append(observer.last_real_values(index, wanted) if wanted else [])  # (no observer: none wanted)
    wall, cpu = time.perf_counter() - started, time.process_time() - cpu
    columns = np.array(values, dtype=float).reshape(len(times), len(wanted))
    return {"t": times, **{name: columns[:, j].tolist() for j, name in enumerate(variables)}, "wall_time_s": wall, "cpu_time_s": cpu}
