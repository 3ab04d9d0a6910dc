"""A lean FMI 2.0 co-simulation importer on top of fmpy, for the master's hot loop.

What it adds to :class:`fmpy.fmi2.FMU2Slave`:

* every instance logs (``loggingOn``) into a list that errors quote, so an FMU's own
  message ("contact[2].x = 812.0 m is outside the track window …") reaches the user; fmpy's
  logger proxy is process-wide (the last instance's callback receives every FMU's lines), so
  each instance passes a component environment of its own and the callback routes each line
  to the instance that environment names;
* each FMU file is unzipped once per process and its library never unloaded: fmpy's
  ``freeInstance()`` also unloads the library, and loading a pythonfmu library again
  corrupts the interpreter, so :meth:`FmuInstance.free` calls only ``fmi2FreeInstance``;
* vectorised reads and writes bound to fixed value references with preallocated buffers
  (:meth:`FmuInstance.real_reader`, :meth:`FmuInstance.real_writer`), and doStep, called
  through bare function pointers of the FMU's library with every argument prebuilt (no
  ctypes argtypes to convert through: 0.5–0.8 µs a call less, issue 16).
"""
from __future__ import annotations

import ctypes
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from fmpy import calloc, extract, free, read_model_description
from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE, fmi2CallbackFunctions,
                       fmi2CallbackLoggerTYPE, fmi2Discard, fmi2Fatal, fmi2OK, fmi2Warning)

from ..errors import FmuError

_STATUS = ["ok", "warning", "discard", "error", "fatal", "pending"]
_EXTRACTED: dict[Path, tuple[object, str]] = {}
_BY_ENVIRONMENT: dict[int, "FmuInstance"] = {}  # component environment -> its instance (log routing)


_KINDS = {"Real": ("a number", lambda v: isinstance(v, (int, float)) and not isinstance(v, bool)),
          "Integer": ("a whole number", lambda v: isinstance(v, int) and not isinstance(v, bool)),
          "Boolean": ("true or false", lambda v: isinstance(v, bool)),
          "String": ("a string", lambda v: isinstance(v, str))}


def wrong_type(fmi_type: str, value) -> str:
    """What is wrong with ``value`` for a variable of ``fmi_type`` (Real, Integer, Boolean, String):
    "must be a number", …; "" if nothing (booleans are not numbers, numbers not booleans)."""
    allowed, fits = _KINDS.get(fmi_type, ("", lambda v: True))
    return "" if fits(value) else f"must be {allowed}"


def not_settable(prefix: str, name: str, value, what: str, settable: list[str]) -> str:
    """The refusal of setting a name that is not a parameter: ``<prefix>.parameters.<name> =
    value is not allowed: <what>; its parameters: …`` (the first 12 of ``settable``)."""
    return (f"{prefix}.parameters.{name} = {value!r} is not allowed: {what}; its parameters: "
            f"{', '.join(settable[:12])}{' …' if len(settable) > 12 else ''}")


@dataclass(frozen=True)
class LogRecord:
    instance: str
    status: int
    category: str
    message: str

    def __str__(self) -> str:
        return f"[{_STATUS[self.status] if 0 <= self.status < 6 else self.status}] {self.instance}: {self.message}"


def _open(path: Path):
    """Model description and unzip folder of an FMU, once per process."""
    path = Path(path).resolve()
    if not path.exists():
        raise FmuError(f"FMU file {path} does not exist")
    if path not in _EXTRACTED:
        try:
            md = read_model_description(str(path), validate=False)
        except Exception as exc:  # fmpy raises bare Exceptions for broken files
            raise FmuError(f"{path} is not a readable FMU: {exc}") from exc
        if md.coSimulation is None:
            raise FmuError(f"{path} is not a co-simulation FMU (FMI 2.0 CS is required)")
        if md.fmiVersion != "2.0":
            raise FmuError(f"{path} is FMI {md.fmiVersion}; vtim needs FMI 2.0")
        folder = tempfile.mkdtemp(prefix="vtim_fmu_")
        try:
            _EXTRACTED[path] = (md, extract(str(path), unzipdir=folder))
        except BaseException:
            shutil.rmtree(folder, ignore_errors=True)
            raise
    return _EXTRACTED[path]


def remove_extracted() -> None:
    """Delete the unzipped FMU folders of this process (call once no instance is used any more;
    the loaded libraries stay mapped). ``vtim`` calls it before every exit."""
    for _, folder in _EXTRACTED.values():
        shutil.rmtree(folder, ignore_errors=True)
    _EXTRACTED.clear()


class FmuInstance:
    """One instantiated co-simulation slave with name-based, vectorised access."""

    def __init__(self, path: str | Path, instance_name: str):
        self.path = Path(path)
        self.name = instance_name
        md, unzip_dir = _open(self.path)
        self.model_description = md
        self.variables = {v.name: v for v in md.modelVariables}
        self.log: list[LogRecord] = []
        self._callbacks = fmi2CallbackFunctions()
        self._callbacks.logger = fmi2CallbackLoggerTYPE(self._on_log)
        self._callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self._callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self._environment = max(_BY_ENVIRONMENT, default=0) + 1
        _BY_ENVIRONMENT[self._environment] = self
        self._callbacks.componentEnvironment = self._environment
        try:
            from fmpy.logging import addLoggerProxy

            addLoggerProxy(ctypes.byref(self._callbacks))
        except Exception:  # pragma: no cover - proxy missing on exotic platforms
            pass
        self._fmu = FMU2Slave(
            guid=md.guid,
            unzipDirectory=unzip_dir,
            modelIdentifier=md.coSimulation.modelIdentifier,
            instanceName=instance_name,
        )
        self._call("instantiate", callbacks=self._callbacks, loggingOn=True)
        self._component = self._fmu.component
        self._c_component = ctypes.c_void_p(self._component)
        self._get_real, self._set_real = self._bare("fmi2GetReal"), self._bare("fmi2SetReal")
        self._do_step = self._bare("fmi2DoStep")
        self._step_start, self._step_size = ctypes.c_double(), ctypes.c_double()
        self._step_args = (self._c_component, self._step_start, self._step_size, 1)
        self.can_handle_state = bool(md.coSimulation.canGetAndSetFMUstate)
        self.fatal = False  # after fmi2Fatal, FMI allows no further call on the instance

    # -- logging and errors ------------------------------------------------------------
    def _on_log(self, env, instance, status, category, message):
        owner = _BY_ENVIRONMENT.get(env, self) if env else self
        owner.log.append(
            LogRecord(
                (instance or b"").decode(errors="replace"),
                int(status),
                (category or b"").decode(errors="replace"),
                (message or b"").decode(errors="replace"),
            )
        )

    def errors(self) -> list[LogRecord]:
        """Log records of status warning or worse."""
        return [r for r in self.log if r.status >= fmi2Warning]

    def _fail(self, what: str, status: int | None = None) -> FmuError:
        if status == fmi2Fatal:
            self.fatal = True
        lines = [str(r) for r in self.errors()[-5:]]
        label = f" with status {_STATUS[status]}" if status is not None and 0 <= status < 6 else ""
        detail = ("; FMU log: " + " | ".join(lines)) if lines else ""
        return FmuError(f"{self.name} ({self.path.name}): {what} failed{label}{detail}")

    def _call(self, method: str, *args, **kwargs):
        try:
            return getattr(self._fmu, method)(*args, **kwargs)
        except Exception as exc:
            status = getattr(exc, "status", None)
            raise self._fail(method, status) from exc

    # -- variables -----------------------------------------------------------------------
    def has(self, name: str) -> bool:
        return name in self.variables

    def vr(self, name: str) -> int:
        try:
            return self.variables[name].valueReference
        except KeyError:
            raise FmuError(f"{self.name} ({self.path.name}) has no variable {name!r}") from None

    def set(self, **values) -> None:
        """Set parameters by name (floats, ints or bools): ``inst.set(speed=97.2)``."""
        for name, value in values.items():
            self.set_value(name, value)

    def set_value(self, name: str, value) -> None:
        """Set a parameter or input; unknown names, other causalities and values of the wrong
        type are refused as ``<instance>.parameters.<name> = value is not allowed: …``."""
        var = self.variables.get(name)
        if var is None or var.causality not in ("parameter", "input"):
            settable = sorted(v.name for v in self.variables.values() if v.causality == "parameter")
            what = (f"{self.path.name} has no variable {name!r}" if var is None else
                    f"{name} is a {var.causality} of {self.path.name}, not a parameter")
            raise FmuError(not_settable(self.name, name, value, what, settable))
        wrong = wrong_type(var.type, value)
        if wrong:
            raise FmuError(f"{self.name}.parameters.{name} = {value!r} is not allowed: {wrong} "
                           f"({var.type} in {self.path.name})")
        setter = {"Real": self._fmu.setReal, "Integer": self._fmu.setInteger, "Boolean": self._fmu.setBoolean}[var.type]
        cast = {"Real": float, "Integer": int, "Boolean": bool}[var.type]
        try:
            setter([var.valueReference], [cast(value)])
        except Exception as exc:
            raise self._fail(f"setting {name} = {value!r}", getattr(exc, "status", None)) from exc

    def get_value(self, name: str):
        var = self.variables.get(name)
        if var is None:
            raise FmuError(f"{self.name} ({self.path.name}) has no variable {name!r}")
        getter = {"Real": self._fmu.getReal, "Integer": self._fmu.getInteger, "Boolean": self._fmu.getBoolean}[var.type]
        try:
            return getter([var.valueReference])[0]
        except Exception as exc:
            raise self._fail(f"reading {name}", getattr(exc, "status", None)) from exc

    def _bare(self, function: str):
        """``function`` of the FMU's library as a bare pointer: no argtypes, so every argument
        is passed as a prebuilt ctypes object (fmpy's own pointer keeps its argtypes)."""
        bare = self._fmu.dll[function]  # item access makes a new pointer; attribute access would share fmpy's
        bare.restype = ctypes.c_int
        return bare

    def raw_functions(self, *functions: str) -> tuple[int, list[int]]:
        """The component pointer and the addresses of the FMI 2.0 ``functions`` in the FMU's
        library, as integers: for a compiled master that calls them directly
        (orchestrator/coupling/fmi_loop.py)."""
        return self._component, [ctypes.cast(self._fmu.dll[f], ctypes.c_void_p).value for f in functions]

    def real_reader(self, names: list[str]):
        """``(read, values)``: ``read()`` puts the current values of ``names`` into the array
        ``values`` (owned by the reader, overwritten by each read), one fmi2GetReal."""
        return self._bound_call(self._get_real, "fmi2GetReal", names)

    def real_writer(self, names: list[str]):
        """``(write, values)``: ``write()`` sets ``names`` to what the array ``values`` holds,
        one fmi2SetReal (fill ``values`` first)."""
        return self._bound_call(self._set_real, "fmi2SetReal", names)

    def _bound_call(self, function, label: str, names: list[str]):
        """fmi2GetReal or fmi2SetReal bound to ``names`` and to a buffer that numpy sees as
        ``values`` (the FMU reads or writes it in place): (call, values)."""
        n = len(names)
        refs = (ctypes.c_uint * n)(*[self.vr(name) for name in names])
        buffer = (ctypes.c_double * n)()
        values = np.frombuffer(buffer, dtype=np.float64)
        args = (self._c_component, refs, ctypes.c_size_t(n), buffer)

        def call() -> None:
            status = function(*args)
            if status > fmi2Warning:
                raise self._fail(f"{label} of {names[0]}…", status)

        return call, values

    def real_getter(self, names: list[str]):
        """A function returning the current values of ``names`` as a new numpy array."""
        read, values = self.real_reader(names)

        def get() -> np.ndarray:
            read()
            return values.copy()

        return get

    def real_setter(self, names: list[str]):
        """A function that sets ``names`` from a sequence of floats."""
        write, view = self.real_writer(names)

        def set_(values) -> None:
            view[:] = values
            write()

        return set_

    # -- life cycle ------------------------------------------------------------------------
    def initialize(self, start_time: float = 0.0, **parameters) -> None:
        """setupExperiment, enter initialization mode and set ``parameters`` (then set inputs and
        call :meth:`exit_initialization`)."""
        self._call("setupExperiment", startTime=start_time)
        self._call("enterInitializationMode")
        self.set(**parameters)

    def exit_initialization(self) -> None:
        self._call("exitInitializationMode")

    def do_step(self, t: float, h: float) -> bool:
        """One communication step; False if the FMU rejected it (fmi2Discard)."""
        self._step_start.value, self._step_size.value = t, h
        return self._stepped(self._do_step(*self._step_args), t)

    def stepper(self, h: float):
        """``step(t)``: :meth:`do_step` from ``t`` over the fixed size ``h``, with its arguments
        prebuilt (the master's hot loop): True, or False if the FMU rejected the step."""
        start, function = ctypes.c_double(), self._do_step
        args = (self._c_component, start, ctypes.c_double(h), 1)

        def step(t: float) -> bool:
            start.value = t
            status = function(*args)
            return True if status == fmi2OK else self._stepped(status, t)

        return step

    def _stepped(self, status: int, t: float) -> bool:
        """What a doStep's ``status`` means: True (done), False (fmi2Discard) or an FmuError."""
        if status == fmi2Discard:
            return False
        if status > fmi2Warning:
            raise self._fail(f"doStep at t = {t:.6g} s", status)
        return True

    def get_state(self):
        return self._call("getFMUstate")

    def set_state(self, state) -> None:
        self._call("setFMUstate", state)

    def free_state(self, state) -> None:
        self._call("freeFMUstate", state)

    @property
    def can_serialize_state(self) -> bool:
        return bool(self.model_description.coSimulation.canSerializeFMUstate)

    def serialized_state(self) -> bytes:
        """The instance's state as bytes (fmi2GetFMUstate + fmi2SerializeFMUstate)."""
        state = self.get_state()
        try:
            return bytes(self._call("serializeFMUstate", state))
        finally:
            self.free_state(state)

    def restore_serialized(self, data: bytes) -> None:
        """Set the state :meth:`serialized_state` returned (fmi2DeSerializeFMUstate + fmi2SetFMUstate)."""
        state = self._call("deSerializeFMUstate", bytes(data))
        try:
            self.set_state(state)
        finally:
            self.free_state(state)

    def free(self) -> None:
        """Terminate and free the instance; the library stays loaded (see module doc).

        After fmi2Fatal nothing may be called (FMI 2.0 §2.1.3), and pythonfmu corrupts memory
        if the instance is freed then: such an instance is only forgotten."""
        if self._component is None:
            return
        if self.fatal:
            self._component = None
            return
        try:
            self._fmu.terminate()
        except Exception:
            pass  # an instance in error state cannot terminate; freeing is still required
        self._fmu.fmi2FreeInstance(self._component)
        self._component = None
        _BY_ENVIRONMENT.pop(self._environment, None)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.free()
