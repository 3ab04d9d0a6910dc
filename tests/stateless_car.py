"""A test vehicle FMU with neither compliance outputs nor state support: the built-in car with
its ``wheelset[i].compliance[k]`` outputs, its ``direct_feedthrough`` switch and its state
support left out (a pythonfmu build of a subclass). The same model coupled by feedthrough is
the built-in car, so it measures the ``contact-fmu`` scheme's coupling error
(tests/test_contact_fmu_scheme.py, benchmarks/contact_fmu.py)."""
from __future__ import annotations

from pathlib import Path

SOURCE = '''
from fmu_vehicle.vtim_car_slave import VtimCar


class StatelessCar(VtimCar):
    """The built-in car without its compliance outputs, its direct_feedthrough switch and state
    support (the FMU is built with canGetAndSetFMUstate false)."""

    def register_variable(self, var, nested=True):
        if ".compliance[" not in var.name and var.name != "direct_feedthrough":
            super().register_variable(var, nested=nested)
'''


def build_stateless_car(folder: Path) -> Path:
    """Build the FMU into ``folder`` (its slave module has a name of its own: FMUs share
    ``sys.modules`` in the master's process) and return its path."""
    import fmu_vehicle
    from pythonfmu.builder import FmuBuilder

    script = Path(folder) / "test_stateless_car.py"
    script.write_text(SOURCE)
    return Path(FmuBuilder.build_FMU(script, dest=folder, project_files={Path(fmu_vehicle.__file__).parent},
                                     canGetAndSetFMUstate=False, canSerializeFMUstate=False))
