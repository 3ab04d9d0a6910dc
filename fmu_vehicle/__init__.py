"""Vehicle models for vtim: a 10-DOF car, a train of cars and moving loads, as FMUs.

The numerical core (:mod:`.parameters`, :mod:`.newmark`, :mod:`.model`) is plain numpy/scipy;
the ``vtim_*_slave.py`` scripts are thin pythonfmu adapters around it.
"""
from .model import Car, LinearVehicle, MovingLoads, Train, VehicleModel, car_matrices
from .parameters import CarParams, Motion, MovingLoadParams, TrainParams

__all__ = ["Car", "CarParams", "LinearVehicle", "Motion", "MovingLoadParams", "MovingLoads",
           "Train", "TrainParams", "VehicleModel", "car_matrices"]
