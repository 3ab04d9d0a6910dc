"""A lean FMI 2.0 and 3.0 co-simulation importer on top of fmpy, for the master's hot loop.

``FmuInstance(path, name)`` opens an FMI 2.0 FMU as an :class:`FmuInstance` (over
:class:`fmpy.fmi2.FMU2Slave`) and an FMI 3.0 one as an :class:`Fmu3Instance` (over
:class:`fmpy.fmi3.FMU3Slave`): the master sees the same names either way (see
:class:`Fmu3Instance` for how INTERFACE.md's scalar names map onto FMI 3.0 arrays).

What it adds to fmpy's slaves:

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
import os
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from fmpy import calloc, extract, free, read_model_description
from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE, fmi2CallbackFunctions,
                       fmi2CallbackLoggerTYPE, fmi2Discard, fmi2Fatal, fmi2OK, fmi2Warning)
from fmpy.fmi3 import FMU3Slave, fmi3IntermediateUpdateCallback, fmi3LogMessageCallback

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
            raise FmuError(f"{path} is not a co-simulation FMU (FMI 2.0 or 3.0 co-simulation is required)")
        if md.fmiVersion not in ("2.0", "3.0"):
            raise FmuError(f"{path} is FMI {md.fmiVersion}; vtim needs FMI 2.0 or 3.0")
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
    """One instantiated co-simulation slave with name-based, vectorised access (FMI 2.0; an FMI
    3.0 FMU opens as the subclass :class:`Fmu3Instance`)."""

    _STATE_CALLS = {"get": "getFMUstate", "set": "setFMUstate", "free": "freeFMUstate",
                    "serialize": "serializeFMUstate", "deserialize": "deSerializeFMUstate"}
    """fmpy's names of the FMU state calls."""
    _FREE_INSTANCE = "fmi2FreeInstance"

    def __new__(cls, path: str | Path, instance_name: str):
        if cls is FmuInstance and _open(Path(path))[0].fmiVersion == "3.0":
            cls = Fmu3Instance
        return super().__new__(cls)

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
        var = self._settable(name, value)
        wrong = wrong_type(var.type, value)
        if wrong:
            raise FmuError(f"{self.name}.parameters.{name} = {value!r} is not allowed: {wrong} "
                           f"({var.type} in {self.path.name})")
        setter = {"Real": self._fmu.setReal, "Integer": self._fmu.setInteger, "Boolean": self._fmu.setBoolean,
                  "String": self._fmu.setString}[var.type]
        cast = {"Real": float, "Integer": int, "Boolean": bool, "String": str}[var.type]
        try:
            setter([var.valueReference], [cast(value)])
        except Exception as exc:
            raise self._fail(f"setting {name} = {value!r}", getattr(exc, "status", None)) from exc

    def _settable(self, name: str, value):
        """The variable ``name`` if it is a parameter or an input; else the refusal of setting it."""
        var = self.variables.get(name)
        if var is None or var.causality not in ("parameter", "input"):
            settable = sorted(v.name for v in self.variables.values() if v.causality == "parameter")
            what = (f"{self.path.name} has no variable {name!r}" if var is None else
                    f"{name} is a {var.causality} of {self.path.name}, not a parameter")
            raise FmuError(not_settable(self.name, name, value, what, settable))
        return var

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
        return self._call(self._STATE_CALLS["get"])

    def set_state(self, state) -> None:
        self._call(self._STATE_CALLS["set"], state)

    def free_state(self, state) -> None:
        self._call(self._STATE_CALLS["free"], state)

    @property
    def can_serialize_state(self) -> bool:
        return bool(self.model_description.coSimulation.canSerializeFMUstate)

    def serialized_state(self) -> bytes:
        """The instance's state as bytes (fmi2GetFMUstate + fmi2SerializeFMUstate)."""
        state = self.get_state()
        try:
            return bytes(self._call(self._STATE_CALLS["serialize"], state))
        finally:
            self.free_state(state)

    def restore_serialized(self, data: bytes) -> None:
        """Set the state :meth:`serialized_state` returned (fmi2DeSerializeFMUstate + fmi2SetFMUstate)."""
        state = self._call(self._STATE_CALLS["deserialize"], bytes(data))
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
        getattr(self._fmu, self._FREE_INSTANCE)(self._component)
        self._component = None
        _BY_ENVIRONMENT.pop(self._environment, None)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.free()


# -- FMI 3.0 -------------------------------------------------------------------------------------
_FMI2_TYPE = {"Float64": "Real", "Float32": "Real", "Boolean": "Boolean", "String": "String",
              **{f"{u}Int{b}": "Integer" for u in ("", "U") for b in (8, 16, 32, 64)}}
"""The FMI 2.0 type of an FMI 3.0 type (wrong_type's kinds; what the master and the plausibility
checks compare)."""


@dataclass(frozen=True)
class Element:
    """One INTERFACE.md scalar name of an FMI 3.0 FMU: a scalar variable, or element ``index``
    (row-major) of the array variable ``variable`` (``size`` elements). Carries the attributes
    the master reads of fmpy's FMI 2.0 ScalarVariable: ``name``, ``type`` (FMI 2.0 names: Real,
    Integer, Boolean, String), ``causality``, ``variability``, ``unit``, ``start``, ``description``."""

    name: str
    variable: object  # fmpy's ModelVariable
    index: int
    size: int

    @property
    def valueReference(self) -> int:  # noqa: N802 (fmpy's name)
        return self.variable.valueReference

    @property
    def type(self) -> str:
        return _FMI2_TYPE.get(self.variable.type, self.variable.type)

    @property
    def causality(self) -> str:
        return self.variable.causality

    @property
    def variability(self) -> str:
        return self.variable.variability

    @property
    def unit(self):
        return self.variable.unit

    @property
    def description(self):
        return self.variable.description

    @property
    def start(self):
        start = self.variable.start
        if start is None or not self.variable.dimensions:
            return start
        values = str(start).split()
        return values[self.index] if len(values) == self.size else values[0]


def element_names(name: str, shape: tuple[int, ...]) -> list[str]:
    """The INTERFACE.md names of the elements of FMI 3.0 array ``name``, row-major: the first
    index after the name's first part, the second at its end, both counted from 1 (as fmi3.c
    groups them): ``wheelset.z`` (4) → ``wheelset[1].z`` …; ``contact.compliance`` (4, 4) →
    ``contact[1].compliance[1]``, ``contact[1].compliance[2]`` …; a scalar keeps its name."""
    if not shape:
        return [name]
    head, dot, tail = name.partition(".")
    if len(shape) == 1:
        return [f"{head}[{i}]{dot}{tail}" for i in range(1, shape[0] + 1)]
    if len(shape) == 2:
        return [f"{head}[{i}]{dot}{tail}[{k}]" for i in range(1, shape[0] + 1) for k in range(1, shape[1] + 1)]
    raise FmuError(f"array variable {name!r} has {len(shape)} dimensions; vtim maps arrays of 1 or 2 onto names")


def interface_variables(md) -> dict:
    """{INTERFACE.md name: variable} of an FMU's model description: fmpy's variables (FMI 2.0), or
    :class:`Element` s (FMI 3.0: scalars by their names, arrays by :func:`element_names`)."""
    if md.fmiVersion != "3.0":
        return {v.name: v for v in md.modelVariables}
    out = {}
    for var in md.modelVariables:
        if var.causality == "independent":
            continue
        shape = tuple(getattr(var, "shape", ()) or ())
        names = element_names(var.name, shape)
        for index, name in enumerate(names):
            out[name] = Element(name, var, index, len(names))
    return out


class Fmu3Instance(FmuInstance):
    """An FMI 3.0 co-simulation slave (fmpy's FMU3Slave) behind :class:`FmuInstance`'s interface.

    The master asks for INTERFACE.md's scalar names; an FMI 3.0 FMU may hold them as arrays
    (vtim's native FMUs do: ``wheelset.z`` of 4 values, the 4 × 4 ``wheelset.compliance``,
    docs/native-fmus.md). :func:`interface_variables` names each element: ``wheelset[i].z`` is
    element i − 1 of ``wheelset.z``, ``contact[j].compliance[k]`` element (j − 1, k − 1) of
    ``contact.compliance``. A read gets the arrays it touches in one fmi3GetFloat64 and picks its
    elements; a write sets whole arrays in one fmi3SetFloat64, the elements it does not name at
    their current values. Names and arrays that coincide (the common case: all of ``wheelset.z``
    in order) are read and written in place, with no copy."""

    _STATE_CALLS = {"get": "getFMUState", "set": "setFMUState", "free": "freeFMUState",
                    "serialize": "serializeFMUState", "deserialize": "deserializeFMUState"}
    _FREE_INSTANCE = "fmi3FreeInstance"

    def __init__(self, path: str | Path, instance_name: str):
        self.path = Path(path)
        self.name = instance_name
        md, unzip_dir = _open(self.path)
        self.model_description = md
        self.variables = interface_variables(md)
        self.log: list[LogRecord] = []
        self._environment = max(_BY_ENVIRONMENT, default=0) + 1
        _BY_ENVIRONMENT[self._environment] = self
        self._component = None
        self._fmu = FMU3Slave(guid=md.instantiationToken, unzipDirectory=unzip_dir,
                              modelIdentifier=md.coSimulation.modelIdentifier, instanceName=instance_name)
        label = instance_name.encode()
        # (kept on the instance: C holds these pointers while the instance lives)
        self._fmu.logMessage = fmi3LogMessageCallback(
            lambda env, status, category, message: self._on_log(env, label, status, category, message))
        self._fmu.intermediateUpdate = fmi3IntermediateUpdateCallback()
        resources = (os.path.join(unzip_dir, "resources") + os.path.sep).encode()
        component = self._fmu.fmi3InstantiateCoSimulation(
            label, md.instantiationToken.encode(), resources, False, True, False, False, None, 0,
            ctypes.c_void_p(self._environment), self._fmu.logMessage, self._fmu.intermediateUpdate)
        if not component:
            raise self._fail("fmi3InstantiateCoSimulation")
        self._fmu.component = self._component = component
        self._c_component = ctypes.c_void_p(self._component)
        self._get_real, self._set_real = self._bare("fmi3GetFloat64"), self._bare("fmi3SetFloat64")
        self._do_step = self._bare("fmi3DoStep")
        self._step_flags = [ctypes.c_bool() for _ in range(3)] + [ctypes.c_double()]
        self._steppers: dict[float, object] = {}  # step size -> stepper, for do_step
        self.can_handle_state = bool(md.coSimulation.canGetAndSetFMUstate)
        self.fatal = False

    # -- variables -----------------------------------------------------------------------------
    def _element(self, name: str) -> Element:
        element = self.variables.get(name)
        if element is None:
            raise FmuError(f"{self.name} ({self.path.name}) has no variable {name!r}")
        return element

    _GET = {"Float64": "getFloat64", "Int32": "getInt32", "Boolean": "getBoolean"}
    _SET = {"Float64": "setFloat64", "Int32": "setInt32", "Boolean": "setBoolean"}
    _CAST = {"Float64": float, "Int32": int, "Boolean": bool}

    def _array(self, element: Element) -> list:
        kind = element.variable.type
        if kind not in self._GET:
            raise FmuError(f"{self.name} ({self.path.name}): {element.name} is {kind}; vtim reads and sets "
                           f"{', '.join(self._GET)} variables")
        return getattr(self._fmu, self._GET[kind])([element.valueReference], element.size)

    def set_value(self, name: str, value) -> None:
        """As :meth:`FmuInstance.set_value`; an element of an array sets the array with the
        other elements as they are."""
        element = self._settable(name, value)
        wrong = wrong_type(element.type, value)
        if wrong:
            raise FmuError(f"{self.name}.parameters.{name} = {value!r} is not allowed: {wrong} "
                           f"({element.variable.type} in {self.path.name})")
        kind = element.variable.type
        try:
            values = self._array(element)
            values[element.index] = self._CAST[kind](value)
            getattr(self._fmu, self._SET[kind])([element.valueReference], values)
        except FmuError:
            raise
        except Exception as exc:
            raise self._fail(f"setting {name} = {value!r}", getattr(exc, "status", None)) from exc

    def get_value(self, name: str):
        element = self._element(name)
        try:
            return self._array(element)[element.index]
        except FmuError:
            raise
        except Exception as exc:
            raise self._fail(f"reading {name}", getattr(exc, "status", None)) from exc

    def _layout(self, names: list[str]):
        """(value references, their element counts, the position of each name in the
        concatenated arrays) of the Float64 variables that hold ``names``."""
        refs, offsets, positions = [], {}, []
        total = 0
        for name in names:
            element = self._element(name)
            if element.variable.type != "Float64":
                raise FmuError(f"{self.name} ({self.path.name}): {name} is {element.variable.type}, not Float64")
            vr = element.valueReference
            if vr not in offsets:
                offsets[vr] = total
                refs.append(vr)
                total += element.size
            positions.append(offsets[vr] + element.index)
        return refs, total, np.array(positions, dtype=np.intp)

    def _bound_call(self, function, label: str, names: list[str]):
        """fmi3GetFloat64 or fmi3SetFloat64 of the arrays that hold ``names``, bound to a buffer:
        (call, values), ``values`` the named elements (the buffer itself where they are all of
        it, in order; else a gather after the read, or a read, scatter and write)."""
        refs, total, positions = self._layout(names)
        c_refs = (ctypes.c_uint * len(refs))(*refs)
        buffer = (ctypes.c_double * total)()
        whole = np.frombuffer(buffer, dtype=np.float64)
        args = (self._c_component, c_refs, ctypes.c_size_t(len(refs)), buffer, ctypes.c_size_t(total))
        get, fail = self._get_real, self._fail

        def check(status: int) -> None:
            if status > fmi2Warning:
                raise fail(f"{label} of {names[0]}…", status)

        if len(positions) == total and np.array_equal(positions, np.arange(total)):
            def call() -> None:
                check(function(*args))

            return call, whole
        values = np.zeros(len(names))
        if function is get:
            def call() -> None:
                check(get(*args))
                np.take(whole, positions, out=values)
        else:
            def call() -> None:
                check(get(*args))  # (the elements not named keep their values)
                whole[positions] = values
                check(function(*args))

        return call, values

    # -- life cycle ----------------------------------------------------------------------------
    def initialize(self, start_time: float = 0.0, **parameters) -> None:
        """Enter initialization mode at ``start_time`` and set ``parameters`` (then set inputs and
        call :meth:`exit_initialization`)."""
        self._call("enterInitializationMode", startTime=start_time)
        self.set(**parameters)

    def do_step(self, t: float, h: float) -> bool:
        """One communication step (fmi3DoStep); False if the FMU rejected it (fmi3Discard)."""
        if h not in self._steppers:
            self._steppers[h] = self.stepper(h)
        return self._steppers[h](t)

    def stepper(self, h: float):
        """As :meth:`FmuInstance.stepper`, over fmi3DoStep (its four outputs prebuilt; the
        scheme may set an earlier state: noSetFMUStatePriorToCurrentPoint is false)."""
        start, function = ctypes.c_double(), self._do_step
        args = (self._c_component, start, ctypes.c_double(h), ctypes.c_bool(False),
                *(ctypes.byref(flag) for flag in self._step_flags))

        def step(t: float) -> bool:
            start.value = t
            status = function(*args)
            return True if status == fmi2OK else self._stepped(status, t)

        return step
