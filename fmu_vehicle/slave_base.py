"""The FMI adapter shared by the vehicle slaves: variables, step semantics, state.

No physics here: a subclass names its parameters (with defaults) and builds its model from
them; this class maps FMI 2.0 co-simulation calls onto the :class:`~fmu_vehicle.model.VehicleModel`
protocol with direct feedthrough (MODEL.md §5):

* ``doStep(t, h)``: if a step is pending, commit it with the force inputs as they are now (set
  after the previous doStep, so they are the forces at its end); then predict over [t, t+h].
* outputs read after a doStep are the model's ``outputs(F)`` at t+h for the *current* force
  inputs (recomputed lazily after a force changes); before the first doStep, the static state.
* a non-finite force or step size is logged with status error and the step is refused
  (``do_step`` returns False, i.e. fmi2Discard), leaving the state untouched.
* bad parameters are logged with status error in ``exit_initialization_mode``, then raised;
  so are a fixed parameter set after initialisation and a doStep before initialisation or
  after terminate: pythonfmu 0.7 maps every Python exception to fmi2Fatal (it cannot return
  fmi2Error).

pythonfmu also runs ``__init__`` at build time, so it only registers variables; the model is
first built from the default parameters (for start values) and rebuilt from the importer's
values when initialisation ends. FMU state (get/set/serialise) is the model state plus the
force inputs, serialised as JSON (no pickle).
"""
import json
import math

import numpy as np
from pythonfmu import Boolean, Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Integer, Real
from pythonfmu.enums import Fmi2Status

from .model import force_problem
from .start_values import apply_start_values
from .threads import keep_thread_state


class VehicleSlave(Fmi2Slave):
    """Base of the vehicle slaves; subclasses define ``_defaults`` and ``_make_model``."""

    description = "vtim vehicle model"

    def _defaults(self) -> dict[str, float]:
        """Parameter names (FMI variable names) and default values."""
        raise NotImplementedError

    def _make_model(self, values: dict[str, float]):
        """The model for parameter ``values``; raises ValueError naming a bad parameter."""
        raise NotImplementedError

    def _integers(self) -> dict[str, int]:
        """Structural sizes exposed as calculated Integer parameters (beyond n_wheelsets)."""
        return {}

    # -- registration ---------------------------------------------------------------------------
    def _register_all(self) -> None:
        self._par = dict(self._defaults())
        self._model = self._make_model(self._par)
        n = self._model.n_wheelsets
        self._forces = np.array(self._model.static_loads, dtype=float)
        self._values = None  # cached output vector, None when stale
        self._pending = False  # a predicted step waits for its end-of-step forces

        self._phase = "instantiated"  # -> "initialised" (exitInitializationMode) -> "terminated"
        for name in self._par:
            self.register_variable(Real(
                name, causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed,
                start=self._par[name], getter=lambda name=name: self._par[name],
                setter=lambda value, name=name: self._set_fixed(name, value, self._par.__setitem__, float),
            ), nested=False)
        self._feedthrough = True
        self.register_variable(Boolean(
            "direct_feedthrough", causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed,
            start=True, getter=lambda: self._feedthrough,
            setter=lambda value: self._set_fixed("direct_feedthrough", value,
                                                 lambda _, v: setattr(self, "_feedthrough", v), bool),
            description="outputs after doStep depend on forces set after it; false: doStep "
                        "takes the forces set before it as end-of-step forces",
        ), nested=False)
        sizes = {"n_wheelsets": n, **self._integers()}
        for name, value in sizes.items():
            self.register_variable(Integer(
                name, causality=Fmi2Causality.calculatedParameter, variability=Fmi2Variability.fixed,
                initial=Fmi2Initial.calculated, getter=lambda value=value: value,
            ), nested=False)
        self._force_position = {}  # value reference -> wheelset index
        self._write_plans = {}  # value references written -> their wheelset indices, None if not all forces
        for i in range(n):
            var = Real(
                f"wheelset[{i + 1}].force", causality=Fmi2Causality.input,
                variability=Fmi2Variability.continuous, start=float(self._forces[i]),
                getter=lambda i=i: self._forces[i], setter=lambda value, i=i: self._set_force(i, value),
            )
            self.register_variable(var, nested=False)
            self._force_position[var.value_reference] = i
        start = self._model.output_vector(self._forces)
        self._output_position = {}  # value reference -> index in output_vector
        self._read_plans = {}  # value references asked for -> (output slots, positions, other slots, getters)
        for j, name in enumerate(self._model.output_names):
            var = Real(
                name, causality=Fmi2Causality.output, variability=Fmi2Variability.continuous,
                initial=Fmi2Initial.exact, start=float(start[j]), getter=lambda j=j: self._output(j),
            )
            self.register_variable(var, nested=False)
            self._output_position[var.value_reference] = j
        apply_start_values(self)  # an exported FMU's scenario (vtim export)

    def _set_fixed(self, name: str, value, store, kind) -> None:
        """Set fixed parameter ``name``; refused (logged, then raised: pythonfmu reports
        fmi2Fatal) once initialisation has ended, when a new value would be ignored."""
        if self._phase != "instantiated":
            self._refuse(f"setting {name} = {value!r} is not allowed after initialisation: it is a fixed "
                         "parameter (set it between instantiate and exitInitializationMode)")
        store(name, kind(value))

    def _refuse(self, message: str):
        """Log ``message`` with status error and raise it (pythonfmu turns it into fmi2Fatal)."""
        self.log(message, Fmi2Status.error)
        raise ValueError(message)

    def _set_force(self, i: int, value: float) -> None:
        self._forces[i] = value
        self._values = None

    def _output(self, j: int) -> float:
        return self._output_values()[j]

    def _output_values(self) -> np.ndarray:
        values = self._values
        if values is None:
            values = self._values = self._model.output_vector(self._forces)
        return values

    def get_real(self, vrs):
        """One vectorised read of the outputs asked for (the master's hot path; pythonfmu would
        call one getter per variable), one slice where they run in the output vector's order;
        variables that are not outputs (a master such as libcosim's observer reads every one)
        go through their getters."""
        key = tuple(vrs)
        plan = self._read_plans.get(key)
        if plan is None:
            plan = self._read_plans[key] = self._read_plan(vrs)
        take, others = plan
        values = self._values
        if values is None:
            values = self._values = self._model.output_vector(self._forces)
        if others is None:
            return values[take].tolist()
        where, at, getters = others
        out = np.empty(len(key))
        out[where] = values[take]
        out[at] = [getter() for getter in getters]
        return out.tolist()

    def _read_plan(self, vrs):
        """(what picks the outputs asked for out of the output vector, None if nothing else is
        asked for, else (where the outputs go in the answer, where the others go, their getters))."""
        positions = [self._output_position.get(vr) for vr in vrs]
        where = [i for i, p in enumerate(positions) if p is not None]
        picked = [positions[i] for i in where]
        run = picked and picked == list(range(picked[0], picked[0] + len(picked)))
        take = slice(picked[0], picked[0] + len(picked)) if run else np.array(picked, dtype=np.intp)
        others = [i for i, p in enumerate(positions) if p is None]
        if not others:
            return take, None
        return take, (np.array(where, dtype=np.intp), np.array(others, dtype=np.intp),
                      [self.vars[vrs[i]].getter for i in others])

    def set_real(self, vrs, values):
        """One vectorised write when every variable is a force input (the master's hot path;
        pythonfmu would call one setter per variable)."""
        key = tuple(vrs)
        positions = self._write_plans.get(key, False)
        if positions is False:  # a new set of variables: None unless all of them are forces
            found = [self._force_position.get(vr) for vr in vrs]
            positions = self._write_plans[key] = (None if None in found else slice(None)
                                                  if found == list(range(len(self._forces))) else np.array(found))
        if positions is None:
            return super().set_real(vrs, values)
        self._forces[positions] = values
        self._values = None

    # -- life cycle -----------------------------------------------------------------------------
    def exit_initialization_mode(self):
        try:
            model = self._make_model(self._par)
        except ValueError as exc:
            self.log(f"invalid parameter: {exc}", Fmi2Status.error)
            raise
        if model.n_wheelsets != self._model.n_wheelsets:  # cannot happen: sizes are build options
            raise RuntimeError("the number of wheelsets changed after build")
        self._model = model
        self._values = None
        self._phase = "initialised"

    def terminate(self):
        self._phase = "terminated"

    def do_step(self, current_time, step_size):
        keep_thread_state()  # a C++ master's worker thread: keep its Python state between calls
        if self._phase != "initialised":
            self._refuse(f"doStep at t = {current_time!r} s is not allowed "
                         + ("after terminate" if self._phase == "terminated" else "before exitInitializationMode"))
        if not 0.0 < step_size < math.inf:  # (NaN fails both)
            self.log(f"doStep at t = {current_time!r} s: step size {step_size!r} s is not allowed; "
                     "it must be finite and > 0", Fmi2Status.error)
            return False
        model = self._model
        # A refused step changes nothing: commit checks the forces before it changes anything;
        # without feedthrough they are committed after the predict, so they are checked first.
        # The clock is the master's, not a sum of steps: wheelset positions are then exactly
        # x_start − offset + v·(t + Δt), as in the monolithic reference (no drift in which step
        # a CCM window shift falls on).
        problem = None if self._feedthrough else force_problem(self._forces, model.n_wheelsets)
        if not problem:
            try:
                if self._pending:  # (with feedthrough) commit, clock, predict: one compiled call where built
                    model.commit_and_predict(self._forces, current_time, step_size)
                else:
                    model.t = float(current_time)
                    model.predict(step_size)
            except ValueError as exc:
                problem = str(exc)
        if problem:
            self.log(f"doStep at t = {current_time!r} s refused: {problem}", Fmi2Status.error)
            return False
        self._pending = self._feedthrough
        if not self._feedthrough:
            model.commit(self._forces)
        self._values = None
        return True

    # -- FMU state ------------------------------------------------------------------------------
    def _get_fmu_state(self):
        return {"model": self._model.get_state(), "forces": self._forces.copy(), "pending": self._pending,
                "direct_feedthrough": self._feedthrough}

    def _set_fmu_state(self, state):
        self._model.set_state(state["model"])
        self._forces = np.array(state["forces"], dtype=float)
        self._pending = bool(state["pending"])
        self._feedthrough = bool(state.get("direct_feedthrough", True))
        self._values = None

    @staticmethod
    def _fmu_state_to_bytes(state) -> bytes:
        def plain(obj):
            if isinstance(obj, np.ndarray):
                return obj.tolist()
            raise TypeError(f"cannot serialise {type(obj).__name__} in an FMU state")

        return json.dumps(state, default=plain).encode("utf-8")

    @staticmethod
    def _fmu_state_from_bytes(data: bytes):
        return json.loads(bytes(data).decode("utf-8"))
