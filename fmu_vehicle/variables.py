"""The unit and description of every variable of the vehicle FMUs (modelDescription.xml).

Parameters: from the field metadata of :mod:`fmu_vehicle.parameters` (one place for units,
bases and defaults). Interface variables: :data:`INTERFACE`, by name, or with ``[i]`` for the
wheelset (or car, bogie) index and ``[k]`` for the second index. Signs: z positive downward.
"""
from __future__ import annotations

from .parameters import PER_CAR, parameter_table

INTERFACE = {
    "n_wheelsets": ("", "number of wheelsets"),
    "n_cars": ("", "number of cars (build option n_cars)"),
    "n_loads": ("", "number of loads (build option n_loads)"),
    "compliance_reach": ("", "wheelset[i].compliance[k] exists for |i - k| <= compliance_reach; an absent entry is "
                             "zero (build option of the train; 0 for moving loads: the diagonal)"),
    "direct_feedthrough": ("", "true: outputs after doStep depend on forces set after it"),
    "wheelset[i].force": ("N", "contact force on wheelset i, per wheelset (two wheels), pushing it up (input)"),
    "wheelset[i].x": ("m", "track position of wheelset i"),
    "wheelset[i].z": ("m", "displacement of wheelset i from static equilibrium, positive downward"),
    "wheelset[i].vz": ("m/s", "velocity of wheelset i, positive downward"),
    "wheelset[i].az": ("m/s2", "acceleration of wheelset i, positive downward"),
    "wheelset[i].static_load": ("N", "static load of wheelset i, per wheelset (two wheels)"),
    "wheelset[i].compliance[k]": ("m/N", "change of wheelset[i].z per N of wheelset[k].force over the pending step"),
    "carbody.z": ("m", "car-body displacement (of car 1), positive downward"),
    "carbody.az": ("m/s2", "car-body vertical acceleration (of car 1), positive downward"),
    "carbody.pitch": ("rad", "car-body pitch angle (of car 1)"),
    "carbody[i].z": ("m", "displacement of car body i, positive downward"),
    "carbody[i].az": ("m/s2", "vertical acceleration of car body i, positive downward"),
    "carbody[i].pitch": ("rad", "pitch angle of car body i"),
    "bogie[i].z": ("m", "displacement of bogie i, positive downward"),
    "bogie[i].az": ("m/s2", "vertical acceleration of bogie i, positive downward"),
}

def table() -> dict[str, tuple[str, str]]:
    """{name or pattern: (unit, description)} of every vehicle FMU variable ("" unit: none)."""
    entries = {**parameter_table("train"), **parameter_table("moving-loads")}
    params = {name: (e["unit"], e["description"] + (f", {e['basis']}" if e["basis"] else ""))
              for name, e in entries.items()}
    per_car = {f"car[i].{name}": (params[name][0], f"car i's own {name} ({params[name][1]}); -1: the train's {name}")
               for name in PER_CAR}
    return {**INTERFACE, **params, **per_car}
