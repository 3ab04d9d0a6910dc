"""Start values of an exported FMU, applied when an instance is made.

``vtim export`` writes a scenario's parameters into the exported FMUs as their start values
(``modelDescription.xml``) and, exactly (JSON numbers round-trip; the XML's as pythonfmu
prints them need not), as ``resources/start_values.json``, so that an FMI engine that sets no
parameters (one that ignores an SSP file's parameter bindings) still runs the scenario.
:func:`apply_start_values` sets each of them through its parameter's setter, before the
importer sets anything (FMI 2.0 §2.2.7: the start value is the value after instantiation).
An FMU that was not exported has no such file and keeps its defaults.

Each FMU package keeps its own copy (fmu_vehicle/start_values.py): an FMU bundles its own
package only.
"""
import json
from pathlib import Path

FILE = "start_values.json"


def apply_start_values(slave) -> None:
    """Set ``slave``'s parameters to the values in ``resources/start_values.json``, if any
    (nothing at build time, when there is no resources folder)."""
    path = Path(slave.resources) / FILE if getattr(slave, "resources", None) else None
    if path is None or not path.is_file():
        return
    by_name = {var.name: var for var in slave.vars.values()}
    for name, value in json.loads(path.read_text()).items():
        var = by_name.get(name)
        if var is not None and var.setter is not None:
            var.setter(value)
