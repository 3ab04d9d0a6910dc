"""FMU slave ``VtimCar``: the paper's 10-DOF car (fmu_vehicle.model.Car) as an FMI 2.0 CS FMU.

Parameters: the CarParams fields (Table 2, SI units), ``speed`` (m/s, >= 0) and ``x_start``
(m, position of wheelset 1 at t = 0). Variables and step semantics: fmu_vehicle.slave_base.
"""
from dataclasses import asdict

from fmu_vehicle.model import Car
from fmu_vehicle.parameters import CarParams, Motion
from fmu_vehicle.slave_base import VehicleSlave


class VtimCar(VehicleSlave):
    description = "vtim: 10-DOF railway car (Xu, Chen & Zhai 2017, Table 2) for direct-feedthrough coupling"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self._register_all()

    def _defaults(self):
        return {**asdict(CarParams()), **asdict(Motion())}

    def _make_model(self, values):
        car = {k: values[k] for k in asdict(CarParams())}
        return Car(CarParams(**car), Motion(values["speed"], values["x_start"]))
