"""The compiled feedthrough loop (issue 28): stretches of the ``feedthrough`` scheme's steps over
two native FMI 2.0 FMUs in one call of orchestrator/coupling/_fmi_loop.c, which calls the FMUs'
FMI functions directly, in the order :meth:`~orchestrator.coupling.schemes.Feedthrough.step` calls
them and on the master's own buffers, and solves the contact with contact_core.h's Newton as
:meth:`~orchestrator.coupling.Coupler.contact` does. So the records are those of the Python step
bit for bit.

:func:`compiled_loop` gives the loop where both FMUs are vtim's native FMI 2.0 FMUs (their
model description's ``generationTool``), the extension is built and the contact Newton is the
compiled one; else None, and the scheme steps in Python as before. ``VTIM_FMI_LOOP=0`` switches
the loop off (for comparisons).

The wheelset positions of a stretch, x(t) = x(0) + v t with x(0) read at the start and v the
vehicle's ``speed``, and the irregularity under them are made in Python beforehand (any
irregularity, vectorised). The loop checks each step's positions as read from the vehicle
against them, bit for bit; at the first that differs it stops after the vehicle's read, Python
finishes the step, and the rest of the run steps in Python. Any FMI status above fmi2Warning or a
failed Newton stops the loop at that step; Python then raises the error the Python step raises
(the FMU's logged message in it). After every call the coupler holds the forces, iterations and
step count, so checkpoints taken between stretches are those of the Python steps.
"""
from __future__ import annotations

import ctypes
import os

import numpy as np

from fmu_track.contact import _converged

try:
    from . import _fmi_loop
except ImportError:  # built without a C compiler: the scheme steps in Python
    _fmi_loop = None

SWITCH = "VTIM_FMI_LOOP"
"""The environment variable that switches the loop off where it is ``0``."""
NATIVE_TOOL = "vtim native"
"""How the ``generationTool`` of a native FMU's model description starts."""

_ptr, _index, _double = ctypes.c_void_p, ctypes.c_ssize_t, ctypes.c_double
DONE, POSITIONS, FAILED = 0, 1, 2  # loop_t.stop
(VEHICLE_STEP, VEHICLE_READ, TRACK_WRITE, TRACK_STEP, TRACK_READ, NEWTON, VEHICLE_FORCES, TRACK_FORCES,
 VEHICLE_RECORD, TRACK_RECORD) = range(10)  # loop_t.failed_call


class _RealCall(ctypes.Structure):
    """``real_call_t`` of _fmi_loop.c: one fmi2GetReal or fmi2SetReal bound to references and a buffer."""

    _fields_ = [("component", _ptr), ("function", _ptr), ("refs", _ptr), ("count", _index), ("values", _ptr)]


class _Loop(ctypes.Structure):
    """``loop_t`` of _fmi_loop.c."""

    _fields_ = [("n", _index), ("n_track", _index), ("dt", _double), ("vehicle", _ptr), ("track", _ptr),
                ("vehicle_do_step", _ptr), ("track_do_step", _ptr),
                *((name, _RealCall) for name in ("vehicle_read", "track_write", "track_read", "vehicle_forces",
                                                 "track_forces", "vehicle_record", "track_record")),
                ("x_at", _index), ("z_at", _index), ("rail_z_at", _index),
                ("wheel_C", _ptr), ("rail_C", _ptr), ("band", _index), ("wheel_at", _ptr), ("rail_at", _ptr),
                ("wheel_count", _index), ("rail_count", _index), ("wheel_values", _ptr), ("rail_values", _ptr),
                ("hertz", _double), ("tol", _double), ("max_iter", _index),
                ("offset", _ptr), ("force", _ptr), ("force_before", _ptr), ("F", _ptr), ("newton_step", _ptr),
                ("work", _ptr), ("iterations", _index), ("rows", _index),
                ("record_step", _ptr), ("record_iterations", _ptr),
                ("record_force", _ptr), ("record_vehicle", _ptr), ("record_track", _ptr),
                ("stop", _index), ("failed_call", _index), ("status", _index)]


def is_native(inst) -> bool:
    """Whether an FMU instance is one of vtim's native FMI 2.0 FMUs (docs/native-fmus.md)."""
    md = inst.model_description
    return md.fmiVersion == "2.0" and (md.generationTool or "").startswith(NATIVE_TOOL)


def compiled_loop(scheme) -> FmiLoop | None:
    """The compiled loop for a feedthrough scheme's FMUs, or None where it cannot run them."""
    c = scheme.coupler
    if (_fmi_loop is None or os.environ.get(SWITCH, "1") == "0" or c.kernels != "compiled"
            or not (is_native(c.pair.vehicle) and is_native(c.pair.track))):
        return None
    return FmiLoop(scheme)


def _address(a: np.ndarray) -> int:
    return a.ctypes.data


class FmiLoop:
    """The loop's structure over a :class:`~orchestrator.coupling.schemes.Feedthrough` scheme's
    FMUs and buffers; a call makes at most ``CAPACITY`` steps. ``usable`` turns False once the
    vehicle's positions were not the ones predicted (the run then steps in Python)."""

    CAPACITY = 512

    def __init__(self, scheme):
        c = scheme.coupler
        pair, a, n = c.pair, c.pair.accessors, c.pair.n
        self.scheme, self.coupler, self.usable = scheme, c, True
        self._keep = []  # the arrays the structure points at
        self._calls = {}  # call id -> (instance, label, names): for the error of a failed call

        def bound(call_id, inst, accessor, names, function):
            component, (address,) = inst.raw_functions(function)
            refs = np.array([inst.vr(name) for name in names], dtype=np.uintc)
            self._keep.append(refs)
            self._calls[call_id] = (inst, function, names)
            return _RealCall(component, address, _address(refs), len(names), _address(accessor.values))

        def read(call_id, inst, reader):
            return bound(call_id, inst, reader, [m for names in reader.blocks.values() for m in names], "fmi2GetReal")

        def write(call_id, inst, writer):
            return bound(call_id, inst, writer, writer.names, "fmi2SetReal")

        def at(reader, block):  # where a block's view starts in the reader's values
            return (_address(reader.view[block]) - _address(reader.values)) // 8

        v, t = pair.vehicle, pair.track
        self._veh_rec, self._trk_rec = a["veh_rec"], a["trk_rec"]
        rows = self.CAPACITY
        self._offset, self._force, self._force_before, self._F = (np.zeros(n) for _ in range(4))
        self.record_step, self.record_iterations = np.zeros(rows, dtype=np.intp), np.zeros(rows, dtype=np.intp)
        self.record_force = np.zeros((rows, n))
        self.record_vehicle = np.zeros((rows, self._veh_rec.values.size))
        self.record_track = np.zeros((rows, self._trk_rec.values.size))
        self._step, self._work = c.contact_work
        places = []
        for put in (scheme._wheel_put, scheme._rail_put):
            places.append((None, 0, None) if put is None else
                          (np.ascontiguousarray(put[0], dtype=np.intp), put[0].size, put[1]))
        self._keep += [p[0] for p in places if p[0] is not None]
        width = scheme._wheel_C.shape[1]
        (vehicle, (vehicle_step,)), (track, (track_step,)) = v.raw_functions("fmi2DoStep"), t.raw_functions("fmi2DoStep")
        self.struct = _Loop(
            n, pair.n_track, c.dt, vehicle, track, vehicle_step, track_step,
            read(VEHICLE_READ, v, a["veh_step"]), write(TRACK_WRITE, t, a["trk_fx"]), read(TRACK_READ, t, a["trk_step"]),
            write(VEHICLE_FORCES, v, a["veh_f"]), write(TRACK_FORCES, t, a["trk_f"]),
            read(VEHICLE_RECORD, v, self._veh_rec), read(TRACK_RECORD, t, self._trk_rec),
            at(a["veh_step"], "x"), at(a["veh_step"], "z"), at(a["trk_step"], "z"),
            _address(scheme._wheel_C), _address(scheme._rail_C), -1 if width == n else (width - 1) // 2,
            *(None if p[0] is None else _address(p[0]) for p in places), *(p[1] for p in places),
            *(None if p[2] is None else _address(p[2]) for p in places),
            c.hertz.coefficient, c.tol, c.max_iter,
            *map(_address, (self._offset, self._force, self._force_before, self._F, self._step, self._work)),
            0, 0, *map(_address, (self.record_step, self.record_iterations, self.record_force, self.record_vehicle,
                                  self.record_track)), 0, 0, 0)
        self._speed = float(v.get_value("speed"))

    def _stretch(self, k: int, count: int):
        """(X, R): the wheelset positions of steps k … k + count − 1 at their ends, x(0) + v (t + Δt),
        and the irregularity under them; None if the irregularity fails (Python steps, and its
        error says where)."""
        c = self.coupler
        steps = np.arange(k, k + count)[:, None]
        X = np.ascontiguousarray(self.scheme.start_x + self._speed * (steps * c.dt + c.dt))  # (the FMU's t + h)
        try:
            return X, np.ascontiguousarray(c.r(X, (steps + 1) * c.dt), dtype=float)  # (Coupler.t_end)
        except Exception:
            return None

    def advance(self, k: int, count: int, record: np.ndarray, sink) -> int:
        """Steps k … k + count − 1 as :meth:`Coupler.advance` makes them: the steps made (fewer
        where the loop stopped at a step whose positions were not predicted, or could not
        predict them; the rest is for Python). A failed step raises its error."""
        c, s = self.coupler, self.struct
        stretch = self._stretch(k, count)
        if stretch is None:
            return 0
        X, R = stretch
        mask = np.ascontiguousarray(record, dtype=np.uint8)
        j = 0
        while j < count:
            end = min(count, j + self.CAPACITY)
            self._force[:], self._force_before[:], self._offset[:] = c.force, c.force_before, c.offset
            s.iterations = 0
            made = _fmi_loop.steps(s, k + j, X[j:end], R[j:end], mask[j:end])
            finished = made + (s.stop == FAILED and s.failed_call >= VEHICLE_RECORD)  # (its forces were set)
            if finished:
                c.force, c.force_before = self._force.copy(), self._force_before.copy()
                c.recording = bool(mask[j + finished - 1])
            c.total_iterations += s.iterations
            c.steps_done = k + j + finished
            rows = s.rows - (s.stop == FAILED and s.failed_call >= VEHICLE_RECORD)
            for row in range(rows):
                step = j + int(self.record_step[row])
                c.t_end = (k + step + 1) * c.dt
                outputs = self.scheme.outputs_of(self._veh_rec.split(self.record_vehicle[row]),
                                                 self._trk_rec.split(self.record_track[row]))
                # (views: the writer copies a row at once, StepData)
                sink(c.record(X[step], R[step], int(self.record_iterations[row]), self.record_force[row], outputs))
            c.t_end = c.steps_done * c.dt
            if s.stop == POSITIONS:  # Python finishes the step the vehicle made, and steps on
                self.usable = False
                data = c.step(k + j + made, bool(mask[j + made]), make=self.scheme.finish)
                if data is not None:
                    sink(data)
                return j + made + 1
            if s.stop == FAILED:
                failed_at = k + j + made
                c.t_end, c.recording = (failed_at + 1) * c.dt, bool(mask[j + made])  # (as Coupler.step sets them)
                try:
                    self._raise(s.failed_call, s.status, failed_at * c.dt)
                except Exception as exc:
                    raise c.failure(failed_at, exc) from exc
            j = end
        return count

    def _raise(self, call: int, status: int, t: float) -> None:
        """Raise the error the Python step raises where ``call`` of the step at ``t`` gave ``status``."""
        if call == NEWTON:
            _converged(status, self._step, self.coupler.max_iter)
        inst, function, names = self._calls.get(call, (None, None, None))
        if call in (VEHICLE_STEP, TRACK_STEP):
            pair = self.coupler.pair
            inst = pair.vehicle if call == VEHICLE_STEP else pair.track
            if not inst._stepped(status, t):
                self.scheme._rejected(inst)
        raise inst._fail(f"{function} of {names[0]}…", status)
