"""FMU slave ``VtimMovingLoads``: ``n_loads`` constant loads at fixed spacing (no dynamics).

``n_loads`` is a build option. Parameters: ``load[i]`` (N, default the paper car's static
wheelset load P0 = (M_c/4 + M_t/2 + M_w)·g), ``spacing[i]`` (m, distance from load i to load
i+1, i = 1..n_loads−1; default the paper car's wheelbase pattern 2.5, 15, 2.5 m and a 5 m gap
to the next car, repeated), ``c_soft`` (m/N, the artificial compliance of
fmu_vehicle.model.MovingLoads), ``speed``, ``x_start``. Variables and step semantics:
fmu_vehicle.slave_base.
"""
from dataclasses import asdict

from fmu_vehicle.model import MovingLoads
from fmu_vehicle.parameters import CarParams, Motion, MovingLoadParams, default_load_spacings
from fmu_vehicle.slave_base import VehicleSlave


class VtimMovingLoads(VehicleSlave):
    description = ("vtim: constant moving point loads at fixed spacing (no vehicle dynamics); only the "
                   "diagonal wheelset[i].compliance[i] is exposed, the other entries are zero")

    def __init__(self, n_loads: int = 4, **kwargs):
        super().__init__(**kwargs)
        if isinstance(n_loads, bool) or not isinstance(n_loads, int) or n_loads < 1:
            raise ValueError(f"n_loads = {n_loads!r} is not allowed; a whole number >= 1 is required")
        self._n_loads = n_loads
        self._register_all()

    def _integers(self):
        return {"n_loads": self._n_loads, "compliance_reach": 0}  # (the compliance is diagonal)

    def _defaults(self):
        n = self._n_loads
        values = {f"load[{i + 1}]": CarParams().static_wheelset_load for i in range(n)}
        values.update({f"spacing[{i + 1}]": s for i, s in enumerate(default_load_spacings(n))})
        values["c_soft"] = MovingLoadParams().c_soft
        return {**values, **asdict(Motion())}

    def _make_model(self, values):
        n = self._n_loads
        params = MovingLoadParams(
            loads=tuple(values[f"load[{i + 1}]"] for i in range(n)),
            spacings=tuple(values[f"spacing[{i + 1}]"] for i in range(n - 1)),
            c_soft=values["c_soft"],
        )
        return MovingLoads(params, Motion(values["speed"], values["x_start"]))
