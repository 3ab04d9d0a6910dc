"""Start values from the FMU's own model description, applied when an instance is made.

``vtim export`` writes a scenario's parameters into the exported FMUs' ``modelDescription.xml``
as their start values, so that an FMI engine that sets no parameters (one that ignores an SSP
file's parameter bindings) still runs the scenario. A pythonfmu slave's defaults are Python
values, not the XML's, so :func:`apply_start_values` reads the XML next to the unzipped
``resources/`` folder and sets every parameter whose start value is given there through its
setter, before the importer sets anything (FMI 2.0 §2.2.7: the start value is the value the
FMU has after instantiation).

Each FMU package keeps its own copy (fmu_track/start_values.py): an FMU bundles its own
package only.
"""
import xml.etree.ElementTree as ET
from pathlib import Path

_TYPED = {"Real": float, "Integer": int, "String": str, "Boolean": lambda text: text.strip().lower() in ("true", "1")}


def apply_start_values(slave) -> None:
    """Set ``slave``'s parameters to the start values of its model description (nothing at
    build time, when there is no resources folder)."""
    if not getattr(slave, "resources", None):
        return
    path = Path(slave.resources).parent / "modelDescription.xml"
    if not path.is_file():
        return
    by_name = {var.name: var for var in slave.vars.values()}
    for element in ET.parse(path).getroot().iter("ScalarVariable"):
        var = by_name.get(element.get("name"))
        if element.get("causality") != "parameter" or var is None or var.setter is None:
            continue
        for kind in element:
            if kind.tag in _TYPED and kind.get("start") is not None:
                value = _TYPED[kind.tag](kind.get("start"))
                if value != var.getter():
                    var.setter(value)
