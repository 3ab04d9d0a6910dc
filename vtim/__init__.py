"""vtim: vehicle–slab track interaction as an FMI 2.0 co-simulation. The Python API
(docs/api.md): :func:`simulate` runs a scenario and returns a :class:`Result` of numpy arrays;
:func:`read` reads a result folder. The rest of the code lives in ``orchestrator`` and the FMU
packages ``fmu_track``, ``fmu_vehicle`` (docs/architecture.md)."""
from orchestrator.api import Result, read, scenario_of, simulate

__all__ = ["Result", "read", "scenario_of", "simulate"]
