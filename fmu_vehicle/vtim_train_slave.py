"""FMU slave ``VtimTrain``: ``n_cars`` cars, each with its own parameters, with or without
vertical couplers (fmu_vehicle.model.Train).

Build options (pythonfmu bakes them into the ``__init__`` defaults): ``n_cars`` and
``compliance_reach`` (the compliance outputs ``wheelset[i].compliance[k]`` exist for
|i − k| ≤ compliance_reach, default 3: the four wheelsets of one car; an absent entry is zero,
docs/model.md "Sparse compliance"). Parameters: the CarParams fields (every car's value),
``car[c].<field>`` for the fields of ``PER_CAR`` (car c's own value; -1, the start value,
means the train's), ``car_length`` (m), ``coupler_k`` (N/m), ``coupler_c`` (N·s/m),
``speed`` and ``x_start``. Variables and step semantics: fmu_vehicle.slave_base.

No ``from __future__ import annotations`` in the slave scripts: to bake a build option,
pythonfmu rewrites ``__init__``'s signature and prepends an import line to the script, after
which a ``__future__`` import would be a SyntaxError.
"""
from dataclasses import asdict, replace

from fmu_vehicle.model import Train
from fmu_vehicle.parameters import PER_CAR, CarParams, Motion, TrainParams
from fmu_vehicle.slave_base import VehicleSlave

TRAIN_VALUE = -1.0
"""A per-car parameter's start value: the car takes the train's value of that field."""


class VtimTrain(VehicleSlave):
    description = ("vtim: train of 10-DOF cars, each with its own masses, inertias and suspension, optional "
                   "vertical couplers; wheelset[i].compliance[k] only for |i - k| <= compliance_reach, "
                   "absent entries are zero")

    def __init__(self, n_cars: int = 3, compliance_reach: int = 3, **kwargs):
        super().__init__(**kwargs)
        self._n_cars = TrainParams(n_cars=n_cars).n_cars
        self._reach = int(compliance_reach)
        self._register_all()

    def _integers(self):
        return {"n_cars": self._n_cars, "compliance_reach": min(self._reach, 4 * self._n_cars - 1)}

    def _defaults(self):
        per_car = {f"car[{c + 1}].{name}": TRAIN_VALUE for c in range(self._n_cars) for name in PER_CAR}
        train = TrainParams()
        return {**asdict(CarParams()), **per_car, "car_length": train.car_length, "coupler_k": train.coupler_k,
                "coupler_c": train.coupler_c, **asdict(Motion())}

    def _make_model(self, values):
        car = CarParams(**{k: values[k] for k in asdict(CarParams())})
        cars = []
        for c in range(self._n_cars):
            own = {name: values[f"car[{c + 1}].{name}"] for name in PER_CAR}
            try:
                cars.append(replace(car, **{name: value for name, value in own.items() if value != TRAIN_VALUE}))
            except ValueError as exc:  # (CarParams names the field: say which car's)
                raise ValueError(f"car[{c + 1}].{exc}") from None
        train = TrainParams(car=car, n_cars=self._n_cars, car_length=values["car_length"], cars=tuple(cars),
                            coupler_k=values["coupler_k"], coupler_c=values["coupler_c"])
        return Train(train, Motion(values["speed"], values["x_start"]), reach=self._reach)
