"""A test-only ctypes binding of the native track model (fmu_track/native/track_model.h): the C
compiled here into a shared library (once per source and directory), and a thin class over it.
Used by tests/test_native_track.py and benchmarks/native_setup.py."""
from __future__ import annotations

import ctypes
import dataclasses
import hashlib
import os
import subprocess
import sysconfig
from pathlib import Path

import numpy as np

from fmu_track.parameters import MeshParams, TrackParams, WindowParams

ROOT = Path(__file__).resolve().parent.parent
NATIVE = ROOT / "fmu_track" / "native"
SOURCES = [NATIVE / "track_model.c", NATIVE / "record.c", NATIVE / "track_contact.c"]
PARTS = sorted(NATIVE.glob("track_model_*.c"))  # #included by track_model.c, not compiled on their own
HEADERS = [NATIVE / "track_model.h", NATIVE / "record.h", NATIVE / "track_contact.h", NATIVE / "message.h", ROOT / "fmu_track" / "contact_core.h",
           ROOT / "fmu_track" / "track_core.h", ROOT / "fmu_track" / "interp.h"]
FLAGS = ["-O3", "-fno-math-errno", "-ffp-contract=off"]  # as setup.py builds the kernels
PARAMETER_CLASSES = (TrackParams, MeshParams, WindowParams)


def compile_library(directory: Path) -> Path:
    """The model as a shared library in ``directory`` (compiled unless one of these sources is there)."""
    digest = hashlib.sha256(b"".join(p.read_bytes() for p in [*SOURCES, *PARTS, *HEADERS]) + " ".join(FLAGS).encode())
    target = Path(directory) / f"libvtim_track_{digest.hexdigest()[:12]}.so"
    if not target.exists():
        compiler = (sysconfig.get_config_var("CC") or "cc").split()[0]
        partial = target.with_suffix(f".partial-{os.getpid()}")
        subprocess.run([compiler, *FLAGS, "-shared", "-fPIC", "-o", str(partial), *map(str, SOURCES), "-lm"], check=True)
        os.replace(partial, target)
    return target


class Params(ctypes.Structure):
    """``track_params_t``: the fields of TrackParams, MeshParams, WindowParams in order (bool: int)."""

    _fields_ = [(f.name, ctypes.c_int if isinstance(f.default, bool) else ctypes.c_double)
                for cls in PARAMETER_CLASSES for f in dataclasses.fields(cls)]

    @classmethod
    def of(cls, track: TrackParams, mesh: MeshParams, window: WindowParams) -> "Params":
        return cls(**{k: v for part in (track, mesh, window) for k, v in dataclasses.asdict(part).items()})


class ParamInfo(ctypes.Structure):
    _fields_ = [("name", ctypes.c_char_p), ("offset", ctypes.c_size_t), ("kind", ctypes.c_char)]


class Record(ctypes.Structure):
    """``record_t`` of record.h."""

    _fields_ = [("n", ctypes.c_ssize_t), ("x", ctypes.POINTER(ctypes.c_double)), ("r", ctypes.POINTER(ctypes.c_double))]


class Hertz(ctypes.Structure):
    """``hertz_t`` of track_contact.h."""

    _fields_ = [("wheel_radius", ctypes.c_double), ("rail_head_radius", ctypes.c_double),
                ("youngs_modulus", ctypes.c_double), ("poisson_ratio", ctypes.c_double), ("law", ctypes.c_int)]


_P, _D, _I = ctypes.c_void_p, ctypes.POINTER(ctypes.c_double), ctypes.c_ssize_t
_SIGNATURES = {
    "hertz_default": (None, [ctypes.POINTER(Hertz)]),
    "hertz_coefficient": (ctypes.c_int, [ctypes.POINTER(Hertz), _D, ctypes.c_char_p, ctypes.c_size_t]),
    "track_contact_create": (_P, [ctypes.POINTER(Params), ctypes.POINTER(Hertz), _I, ctypes.c_void_p, ctypes.c_double,
                                  ctypes.c_char_p, ctypes.c_size_t]),
    "track_contact_free": (None, [_P]),
    "track_contact_error": (ctypes.c_char_p, [_P]),
    "track_contact_start": (ctypes.c_int, [_P, ctypes.c_double, _D, _D, _D]),
    "track_contact_step": (ctypes.c_int, [_P, ctypes.c_double, ctypes.c_double, _D, _D, _D, _D, _D]),
    "track_contact_outputs": (_D, [_P]),
    "track_contact_set_reach": (ctypes.c_int, [_P, _I]),
    "track_contact_set_speed": (ctypes.c_int, [_P, ctypes.c_double]),
    "record_read": (ctypes.c_int, [ctypes.c_char_p, ctypes.POINTER(Record), ctypes.c_char_p, ctypes.c_size_t]),
    "record_free": (None, [ctypes.POINTER(Record)]),
    "record_at": (ctypes.c_int, [ctypes.POINTER(Record), ctypes.c_double, _D]),
    "track_params_default": (None, [ctypes.POINTER(Params)]),
    "track_model_create": (_P, [ctypes.POINTER(Params), _I, _D, ctypes.c_char_p, ctypes.c_size_t]),
    "track_model_free": (None, [_P]),
    "track_model_error": (ctypes.c_char_p, [_P]),
    "track_model_static": (ctypes.c_int, [_P, _D]),
    "track_model_prepare": (ctypes.c_int, [_P, ctypes.c_double]),
    "track_model_predict": (ctypes.c_int, [_P, _D, ctypes.c_double]),
    "track_model_commit": (ctypes.c_int, [_P, _D]),
    "track_model_step": (ctypes.c_int, [_P, _D, _D, ctypes.c_double]),
    "track_model_pending": (ctypes.c_int, [_P]),
    "track_model_response": (None, [_P, _D, _D]),
    "track_model_compliance": (_D, [_P]),
    "track_model_state_size": (ctypes.c_size_t, [_P]),
    "track_model_get_state": (None, [_P, _D]),
    "track_model_set_state": (ctypes.c_int, [_P, _D]),
    "track_model_n_dof": (_I, [_P]),
    "track_model_n_rail": (_I, [_P]),
    "track_model_n_elements": (_I, [_P]),
    "track_model_x0": (ctypes.c_double, [_P]),
    "track_model_time": (ctypes.c_double, [_P]),
    "track_model_shifts": (_I, [_P]),
    "track_model_band": (_I, [_P, ctypes.c_char, _D]),
    "track_model_factor": (_I, [_P, ctypes.c_char, _D]),
    "track_model_gain_rows": (None, [_P, _D]),
    "track_model_set_reach": (ctypes.c_int, [_P, _I]),
}


def load(path: Path) -> ctypes.CDLL:
    lib = ctypes.CDLL(str(path))
    for name, (result, args) in _SIGNATURES.items():
        function = getattr(lib, name)
        function.restype, function.argtypes = result, args
    return lib


def _ptr(array: np.ndarray):
    return array.ctypes.data_as(_D)


def _doubles(values, size: int) -> np.ndarray:
    array = np.ascontiguousarray(values, dtype=float)
    if array.shape != (size,):
        raise ValueError(f"expected {size} numbers, got shape {array.shape}")
    return array


class NativeError(ValueError):
    """A call of the native model failed; the message is the model's."""


class _Handle:
    """A native object by its handle: freed by ``lib.<prefix>_free``, its last message by
    ``lib.<prefix>_error``."""

    prefix = ""
    handle = None

    def close(self) -> None:
        if self.handle:
            getattr(self.lib, f"{self.prefix}_free")(self.handle)
            self.handle = None

    __del__ = close

    def _check(self, status: int) -> None:
        if status != 0:
            raise NativeError(getattr(self.lib, f"{self.prefix}_error")(self.handle).decode())


class NativeTrack(_Handle):
    """The native model for parameter sets as the Python SlabTrack takes them."""

    prefix = "track_model"

    def __init__(self, lib: ctypes.CDLL, contact_x, track=TrackParams(), mesh=MeshParams(), window=WindowParams(),
                 params: Params | None = None, reach: int | None = None):
        """``params``: the C parameters as they are (unchecked by the dataclasses), else from track, mesh, window.
        ``reach``: the compliance entries kept, |j − k| ≤ reach (None: all; SlabTrack's ``reach``)."""
        self.lib = lib
        self.handle = None
        x = np.ascontiguousarray(contact_x, dtype=float)
        self.m = x.size
        error = ctypes.create_string_buffer(512)
        self.params = params if params is not None else Params.of(track, mesh, window)
        self.handle = lib.track_model_create(ctypes.byref(self.params), self.m, _ptr(x), error, 512)
        if not self.handle:
            raise NativeError(error.value.decode())
        self.n = lib.track_model_n_dof(self.handle)
        if reach is not None:
            self._check(lib.track_model_set_reach(self.handle, reach))

    def static(self, F) -> None:
        self._check(self.lib.track_model_static(self.handle, _ptr(_doubles(F, self.m))))

    def prepare(self, dt: float) -> None:
        self._check(self.lib.track_model_prepare(self.handle, dt))

    def predict(self, x, dt: float) -> None:
        self._check(self.lib.track_model_predict(self.handle, _ptr(_doubles(x, self.m)), dt))

    def commit(self, F) -> None:
        self._check(self.lib.track_model_commit(self.handle, _ptr(_doubles(F, self.m))))

    def step(self, F, x, dt: float) -> None:
        self._check(self.lib.track_model_step(self.handle, _ptr(_doubles(F, self.m)), _ptr(_doubles(x, self.m)), dt))

    def response(self, F) -> np.ndarray:
        """(5, m): rail z, vz, az, slab z, CSL z."""
        out = np.empty(5 * self.m)
        self.lib.track_model_response(self.handle, _ptr(_doubles(F, self.m)), _ptr(out))
        return out.reshape(5, self.m)

    @property
    def compliance(self) -> np.ndarray:
        return np.ctypeslib.as_array(self.lib.track_model_compliance(self.handle), (self.m, self.m)).copy()

    def get_state(self) -> np.ndarray:
        state = np.empty(self.lib.track_model_state_size(self.handle))
        self.lib.track_model_get_state(self.handle, _ptr(state))
        return state

    def set_state(self, state) -> None:
        self._check(self.lib.track_model_set_state(self.handle, _ptr(np.ascontiguousarray(state, dtype=float))))

    x0 = property(lambda self: self.lib.track_model_x0(self.handle))
    t = property(lambda self: self.lib.track_model_time(self.handle))
    shifts = property(lambda self: self.lib.track_model_shifts(self.handle))
    pending = property(lambda self: bool(self.lib.track_model_pending(self.handle)))
    n_elements = property(lambda self: self.lib.track_model_n_elements(self.handle))

    def band(self, which: str) -> np.ndarray:
        """(kd + 1, n) upper diagonals of 'M', 'C', 'K' or 'E' (K_eff): band[k, i] = A[i, i + k]."""
        return self._banded(self.lib.track_model_band, which)

    def factor(self, which: str) -> np.ndarray:
        """LAPACK dpbtrf upper band storage of the Cholesky factor of 'K' or 'E'."""
        return self._banded(self.lib.track_model_factor, which)

    def _banded(self, function, which: str) -> np.ndarray:
        """(kd + 1, n) from a C function that gives kd for a NULL buffer, else fills it."""
        kd = function(self.handle, which.encode(), None)
        if kd < 0:
            raise NativeError(f"no {which!r} here (K_eff and its factor exist after prepare)")
        out = np.empty((kd + 1) * self.n)
        function(self.handle, which.encode(), _ptr(out))
        return out.reshape(kd + 1, self.n)

    def gain_rows(self) -> np.ndarray:
        out = np.empty((self.lib.track_model_n_rail(self.handle), self.n))
        self.lib.track_model_gain_rows(self.handle, _ptr(out))
        return out


def parameter_table(lib: ctypes.CDLL) -> list[tuple[str, str]]:
    """(name, kind) of the C model's TRACK_PARAMS table, in order."""
    count = ctypes.c_int.in_dll(lib, "TRACK_N_PARAMS").value
    table = (ParamInfo * count).in_dll(lib, "TRACK_PARAMS")
    return [(entry.name.decode(), entry.kind.decode()) for entry in table]


def read_record(lib: ctypes.CDLL, path) -> Record:
    """The C reader's record at ``path`` (free it with ``lib.record_free``), or NativeError with its message."""
    record, message = Record(), ctypes.create_string_buffer(512)
    if lib.record_read(str(path).encode(), ctypes.byref(record), message, 512) != 0:
        raise NativeError(message.value.decode())
    return record


def record_at(lib: ctypes.CDLL, record: Record, x: float) -> float | None:
    """r at x by the C lookup, None where it refuses x."""
    r = ctypes.c_double()
    return r.value if lib.record_at(ctypes.byref(record), x, ctypes.byref(r)) == 0 else None


class NativeTrackContact(_Handle):
    """The native track with contact (track_contact.h) for parameter sets as SlabTrack takes
    them; ``record``: a Record read by :func:`read_record` (None: a perfect rail)."""

    prefix = "track_contact"

    def __init__(self, lib, n_contacts: int, track=TrackParams(), mesh=MeshParams(), window=WindowParams(),
                 hertz: Hertz | None = None, record: Record | None = None, speed: float = 0.0,
                 reach: int | None = None, wheel_speed: float = 0.0):
        """``reach``: the compliance entries used, |i − k| ≤ reach (None: all; the twin's compliance_reach);
        ``speed``: the irregularity's (m/s, the twin's irregularity_speed); ``wheel_speed``: the vehicle's
        (m/s, the twin's speed, the first step's prediction)."""
        self.lib, self.m, self.handle = lib, n_contacts, None
        if hertz is None:
            hertz = Hertz()
            lib.hertz_default(hertz)
        error = ctypes.create_string_buffer(512)
        params = Params.of(track, mesh, window)
        self.handle = lib.track_contact_create(ctypes.byref(params), ctypes.byref(hertz), n_contacts,
                                               None if record is None else ctypes.addressof(record), speed, error, 512)
        if not self.handle:
            raise NativeError(error.value.decode())
        if reach is not None:
            self._check(lib.track_contact_set_reach(self.handle, reach))
        self._check(lib.track_contact_set_speed(self.handle, wheel_speed))

    def start(self, t: float, x, z, static_load) -> None:
        m = self.m
        self._check(self.lib.track_contact_start(self.handle, t, *(_ptr(_doubles(v, m)) for v in (x, z, static_load))))

    def step(self, t: float, dt: float, x, z, vz, az, wheel_compliance=None) -> None:
        m = self.m
        compliance = None if wheel_compliance is None else _ptr(_doubles(np.ravel(wheel_compliance), m * m))
        self._check(self.lib.track_contact_step(self.handle, t, dt, *(_ptr(_doubles(v, m)) for v in (x, z, vz, az)),
                                                compliance))

    def outputs(self) -> np.ndarray:
        """(5, m): force, rail z, vz, az, irregularity."""
        return np.ctypeslib.as_array(self.lib.track_contact_outputs(self.handle), (5, self.m)).copy()
