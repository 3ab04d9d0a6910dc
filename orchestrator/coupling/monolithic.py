"""The compiled monolithic loop (issue 16): stretches of the ``monolithic`` scheme's steps in one
call of orchestrator/coupling/_monolithic.c, which runs the track's and the vehicle's own compiled
kernels in the order :meth:`orchestrator.coupling.schemes.Monolithic.step` calls them, so the records
are those of the Python step (and so of co-simulation) bit for bit.

It serves the built-in linear vehicles (car, train) on the compiled track with the compiled
contact Newton; :func:`compiled_loop` gives None for anything else (the moving loads, the numpy
kernels), and the scheme then steps in Python. The wheelset positions and the irregularity
under them are made in Python for the whole stretch (any irregularity, vectorised); the loop
leaves to the Python step any step it would not make as that step does (a window shift, an
error to report).
"""
from __future__ import annotations

import ctypes

import numpy as np

from fmu_track.kernels import _address
from fmu_track.model import FULL_STEP_EVERY

try:
    from . import _monolithic
except ImportError:  # built without a C compiler: the scheme steps in Python
    _monolithic = None

_ptr, _index, _double = ctypes.c_void_p, ctypes.c_ssize_t, ctypes.c_double


class _Loop(ctypes.Structure):
    """``loop_t`` of _monolithic.c."""

    _fields_ = [("n", _index), ("ny", _index), ("nd", _index), ("n_out", _index),
                ("A", _ptr), ("b", _ptr), ("S", _ptr), ("Cv", _ptr), ("Dv", _ptr),
                ("Q", _ptr), ("cst", _ptr), ("x_rate", _ptr), ("gain", _ptr), ("Yv", _ptr),
                ("t_vehicle", _double), ("dt_vehicle", _double), ("t_track", _double), ("dt_track", _double),
                ("hertz", _double), ("tol", _double), ("max_iter", _index),
                ("force", _ptr), ("force_before", _ptr), ("offset", _ptr),
                ("shift_limit", _double), ("length", _double),
                ("in_equilibrium", _index), ("equilibrium_every", _index), ("use_equilibrium", _index),
                ("iterations", _index), ("layers", _index), ("capacity", _index), ("rows", _index),
                ("record_step", _ptr), ("record_iterations", _ptr), ("record_force", _ptr), ("record_rail", _ptr),
                ("record_vehicle", _ptr), ("record_wheel_z", _ptr), ("work", _ptr),
                ("A_ranges", _ptr), ("S_ranges", _ptr), ("Cv_ranges", _ptr), ("Dv_ranges", _ptr), ("Q_ranges", _ptr),
                ("gain_ranges", _ptr), ("reach", _index)]


class CompiledLoop:
    """The loop's structure over a coupler's cores (vehicle, track) and forces; a call records
    at most ``CAPACITY`` steps."""

    CAPACITY = 512

    def __init__(self, coupler):
        vehicle, track = coupler.cores
        self.coupler, self.vehicle, self.track = coupler, vehicle, track
        ops = vehicle._operators(coupler.dt)
        stepper = track.stepper(coupler.dt)
        n, ny, n_out = vehicle.n_wheelsets, vehicle.Y.size, vehicle._Q.shape[0]
        rows = self.CAPACITY
        self.record_step, self.record_iterations = np.zeros(rows, dtype=np.intp), np.zeros(rows, dtype=np.intp)
        self.record_force, self.record_rail = np.zeros((rows, n)), np.zeros((rows, 5, n))
        self.record_vehicle, self.record_wheel_z = np.zeros((rows, n_out)), np.zeros((rows, n))
        self.rail_names = ("z", "vz", "az", "slab_z", "csl_z")[: 5 if track._layered else 3]
        self._offset = np.ascontiguousarray(coupler.offset, dtype=float)
        self._work = np.zeros(ny + n_out + 2 * n * (2 * n + 6))
        self._keep = ops  # the operators' arrays stay alive while the structure points at them
        self._arrays: tuple = ()  # the vehicle state and the forces the structure points at, updated in place
        self.struct = _Loop(
            n, ny, vehicle.n_dof, n_out, *map(_address, (ops["A"], ops["b"], vehicle.S, ops["compliance"], ops["D"],
                                                        vehicle._Q, ops["const"], vehicle._x_rate, ops["gain"])),
            None, 0.0, ops["dt"], 0.0, stepper.dt, coupler.hertz.coefficient, coupler.tol, coupler.max_iter,
            None, None, _address(self._offset),
            track.shift_limit, track.fem.length,
            0, FULL_STEP_EVERY, 0, 0, int(track._layered), rows, 0,
            *map(_address, (self.record_step, self.record_iterations, self.record_force, self.record_rail,
                            self.record_vehicle, self.record_wheel_z, self._work)),
            *map(_address, (ops["ranges"]["A"], vehicle._ranges["S"], ops["ranges"]["compliance"], ops["ranges"]["D"],
                            vehicle._ranges["Q"], ops["ranges"]["gain"])),
            max(track.reach, vehicle.reach))

    def steps(self, X: np.ndarray, R: np.ndarray, record: np.ndarray) -> int:
        """Steps to positions X with irregularity R (count × n), those where ``record`` (count
        bytes) recorded into the ``record_*`` rows (``struct.rows`` of them): the cores' and the
        coupler's state taken in, and given back; the steps made."""
        c, vehicle, track, s = self.coupler, self.vehicle, self.track, self.struct
        arrays = (vehicle.Y, c.force, c.force_before)
        if len(self._arrays) != 3 or any(a is not b for a, b in zip(arrays, self._arrays)):  # (a Python step or a restore replaced them)
            vehicle.Y = np.ascontiguousarray(vehicle.Y, dtype=float)
            c.force, c.force_before = np.array(c.force, dtype=float), np.array(c.force_before, dtype=float)
            s.Yv, s.force, s.force_before = map(_address, (vehicle.Y, c.force, c.force_before))
            self._arrays = (vehicle.Y, c.force, c.force_before)
        s.t_vehicle, s.t_track = vehicle.t, track.t
        s.in_equilibrium, s.use_equilibrium = track._steps_in_equilibrium, track._load_response is not None
        s.iterations = 0
        made = _monolithic.steps(s, track._track.struct, X, R, record)
        if made:
            vehicle.t, track.t = s.t_vehicle, s.t_track
            track._steps_in_equilibrium = s.in_equilibrium
            track._load_response = track._track.load_response if s.use_equilibrium else None
            track._geo, track._increment = None, (None, None, None)
            c.total_iterations += s.iterations
        return made


def compiled_loop(coupler) -> CompiledLoop | None:
    """The compiled loop for a monolithic coupler's cores, or None where it cannot run them."""
    from fmu_vehicle.model import LinearVehicle

    vehicle, track = coupler.cores
    if (_monolithic is None or coupler.kernels != "compiled" or not isinstance(vehicle, LinearVehicle)
            or vehicle._affine is None or vehicle.n_wheelsets != track._m or vehicle.n_wheelsets > 64):
        return None
    track.stepper(coupler.dt)  # (what the first step would build: the compiled track among it)
    if track._track is None:
        return None
    return CompiledLoop(coupler)
