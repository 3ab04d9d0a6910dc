"""FMU slave ``VtimTrain``: ``n_cars`` identical, uncoupled cars (fmu_vehicle.model.Train).

``n_cars`` is a build option (pythonfmu bakes it into the ``__init__`` default); parameters
are the CarParams fields, ``car_length`` (m), ``speed`` and ``x_start``. Variables and step
semantics: fmu_vehicle.slave_base.

No ``from __future__ import annotations`` in the slave scripts: to bake a build option,
pythonfmu rewrites ``__init__``'s signature and prepends an import line to the script, after
which a ``__future__`` import would be a SyntaxError.
"""
from dataclasses import asdict

from fmu_vehicle.model import Train
from fmu_vehicle.parameters import CarParams, Motion, TrainParams
from fmu_vehicle.slave_base import VehicleSlave


class VtimTrain(VehicleSlave):
    description = "vtim: train of identical 10-DOF cars without inter-car coupling"

    def __init__(self, n_cars: int = 3, **kwargs):
        super().__init__(**kwargs)
        self._n_cars = TrainParams(n_cars=n_cars).n_cars
        self._register_all()

    def _integers(self):
        return {"n_cars": self._n_cars}

    def _defaults(self):
        return {**asdict(CarParams()), "car_length": TrainParams().car_length, **asdict(Motion())}

    def _make_model(self, values):
        car = CarParams(**{k: values[k] for k in asdict(CarParams())})
        train = TrainParams(car=car, n_cars=self._n_cars, car_length=values["car_length"])
        return Train(train, Motion(values["speed"], values["x_start"]))
