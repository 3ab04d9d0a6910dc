"""Units and descriptions in one place (issue 26): each shipped FMU's modelDescription.xml, as
the build writes it, has a description for every variable and on every Real the unit of the
parameter metadata (fmu_track/parameters.py, fmu_vehicle/parameters.py) or of the package's
variables.table(), declared in UnitDefinitions with SI base units that agree with it."""
from __future__ import annotations

import xml.etree.ElementTree as ET

import pytest

from orchestrator.fmus.build import BASE_UNITS, SHIPPED, _patch_model_description, variable_table

SLAVES = {"track": ("fmu_track.vtim_track_slave", "VtimTrack", {}),
          "track-contact": ("fmu_track.vtim_track_contact_slave", "VtimTrackContact", {}),
          "car": ("fmu_vehicle.vtim_car_slave", "VtimCar", {}),
          "train": ("fmu_vehicle.vtim_train_slave", "VtimTrain", {"n_cars": 2}),
          "moving-loads": ("fmu_vehicle.vtim_moving_loads_slave", "VtimMovingLoads", {"n_loads": 3})}


def _description(name: str) -> ET.Element:
    """The patched model description of shipped FMU ``name``, from its slave (as the build)."""
    import importlib

    module, cls, options = SLAVES[name]
    slave = getattr(importlib.import_module(module), cls)(instance_name="units", **options)
    raw = ET.tostring(slave.to_xml())
    return ET.fromstring(_patch_model_description(raw, variable_table(SHIPPED[name].package)))


def test_every_shipped_fmu_is_covered():
    assert set(SLAVES) == set(SHIPPED)


@pytest.mark.parametrize("name", sorted(SLAVES))
def test_every_variable_has_a_description_and_every_real_a_declared_unit(name):
    root = _description(name)
    declared = {u.get("name"): u for u in root.find("UnitDefinitions")}
    assert declared, "no UnitDefinitions"
    for var in root.find("ModelVariables"):
        assert var.get("description"), var.get("name")
        real = var.find("Real")
        if real is not None and not var.get("name").startswith(("direct_feedthrough", "log")):
            unit = real.get("unit")
            assert unit in declared, (var.get("name"), unit)
    order = [child.tag for child in root]
    assert order.index("UnitDefinitions") < order.index("ModelVariables")


def _si(unit: str) -> dict[str, float]:
    """Base-unit exponents of a unit written as products and quotients of N, m, s, kg, rad."""
    base = {"N": {"kg": 1, "m": 1, "s": -2}, "m": {"m": 1}, "s": {"s": 1}, "kg": {"kg": 1}, "rad": {"rad": 1}}
    out: dict[str, float] = {}
    numerator, _, denominator = unit.partition("/")
    for part, sign in ((numerator, 1), (denominator, -1)):
        for factor in filter(None, part.split(".")):
            symbol = factor.rstrip("0123456789")
            power = int(factor[len(symbol):] or 1)
            for key, exp in base.get(symbol, {}).items():
                out[key] = out.get(key, 0) + sign * power * exp
    return {k: v for k, v in out.items() if v}


def test_the_declared_base_units_are_those_the_unit_names_spell():
    """BASE_UNITS against an independent reading of each name (N.s/m2 = kg·m⁻¹·s⁻¹, ...)."""
    for unit, exponents in BASE_UNITS.items():
        assert _si(unit) == exponents, unit


@pytest.mark.parametrize("name, table", [("track", "fmu_track"), ("car", "fmu_vehicle")])
def test_the_fmu_units_are_the_parameter_metadata(name, table):
    import importlib

    meta = importlib.import_module(f"{table}.parameters").parameter_table(*(() if name == "track" else ("car",)))
    root = _description(name)
    units = {v.get("name"): v.find("Real").get("unit") for v in root.find("ModelVariables") if v.find("Real") is not None}
    for parameter, entry in meta.items():
        if entry["unit"] and parameter in units:
            assert units[parameter] == entry["unit"], parameter
    assert units["pad_stiffness" if name == "track" else "k_p"] == "N/m"
