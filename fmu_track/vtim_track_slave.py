"""FMI 2.0 co-simulation slave of the slab track (thin adapter around fmu_track.model).

Variables (../shared/INTERFACE.md): ``n_contacts``; inputs ``contact[j].x`` and
``contact[j].force``; outputs ``contact[j].z``, ``.vz``, ``.az``, ``.slab_z``, ``.csl_z`` and
``contact[j].compliance[k]`` for |j − k| ≤ ``compliance_reach`` (a build option, default 3:
the four contacts of one car; absent entries are zero, docs/model.md "Sparse compliance");
every parameter of TrackParams, MeshParams and WindowParams
under its field name; ``direct_feedthrough``.

Stepping (MODEL.md §5): with ``direct_feedthrough`` (default) doStep first commits the
pending step with the forces set since, then predicts the next one; outputs read afterwards
are those at the end of the step for the forces currently set. Without it, doStep takes the
forces set before it as the end-of-step forces and commits at once (for explicit coupling
and for rollback iteration). Initialisation solves the track statically under the forces
set in initialization mode. Bad parameters are logged and raised (pythonfmu reports any
Python exception as fmi2Fatal); bad inputs during stepping are logged and the step is
discarded (fmi2Discard).
"""

import dataclasses
import json

import numpy as np
from pythonfmu import Boolean, Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Integer, Real
from pythonfmu.enums import Fmi2Status

from fmu_track.model import SlabTrack
from fmu_track.parameters import PARAMETER_CLASSES
from fmu_track.start_values import apply_start_values
from fmu_track.threads import keep_thread_state

OUTPUTS = SlabTrack.RESPONSES  # per contact: z, vz, az, slab_z, csl_z
RAIL, ALL = 1, 2  # how much of the output table a read needs: rail z, vz, az (one compiled call makes all three); all


def _run(indices: list[int]) -> slice | None:
    """The slice that ``indices`` are, if they are consecutive and ascending, else None."""
    first = indices[0]
    return slice(first, first + len(indices)) if indices == list(range(first, first + len(indices))) else None


def _taker(indices: list[int]):
    """What picks ``indices`` out of an array: their slice if they run in order (a view,
    the cheapest read), else an index array."""
    run = _run(indices) if indices else None
    return run if run is not None else np.array(indices, dtype=np.intp)


class VtimTrack(Fmi2Slave):
    author = "vtim developers"
    description = ("Slab track FE model with the cyclic calculation method (Xu, Chen & Zhai 2017); "
                   "contact[j].compliance[k] only for |j - k| <= compliance_reach, absent entries are zero")

    def __init__(self, n_contacts: int = 4, compliance_reach: int = 3, **kwargs):
        super().__init__(**kwargs)
        self.compliance_reach = min(int(compliance_reach), int(n_contacts) - 1)  # (a build option)
        self._register_parameters(n_contacts)
        self._register_interface()
        apply_start_values(self)  # an exported FMU's scenario (vtim export)

    def _register_interface(self) -> None:
        """The contact inputs and outputs of INTERFACE.md, "Track FMU"."""
        n = self.n_contacts
        self.direct_feedthrough = True
        # [forces; x] in one array, so that the master's write of both is one slice of it
        self.inputs = np.zeros(2 * n)
        self.forces, self.x = self.inputs[:n], self.inputs[n:]
        self.pending = False
        self.dt = 0.0
        # All outputs as one vector: the compliance (n × n), then [z, vz, az, slab_z, csl_z] per
        # contact, so that the master's two reads (compliance and z; z to csl_z) are slices of
        # it; the compliance block is written when it changes, the rest computed when asked for.
        self._table = np.zeros(n * n + len(OUTPUTS) * n)
        # (views written in place: the compliance; the rail's z, vz, az; all of OUTPUTS)
        self._compliance, self._rail, self._responses = (self._table[:n * n], self._table[n * n:n * n + 3 * n],
                                                         self._table[n * n:])
        self.register_variable(Boolean("direct_feedthrough", causality=Fmi2Causality.parameter,
                                       variability=Fmi2Variability.fixed,
                                       description="outputs after doStep depend on forces set after it",
                                       setter=self._fixed_attribute("direct_feedthrough", bool)),
                               nested=False)
        for j in range(n):
            c = f"contact[{j + 1}]"
            for name, index, setter in (("x", n + j, self._set_x), ("force", j, self._set_force)):
                self._register_input(f"{c}.{name}", "inputs", index, setter=lambda v, j=j, setter=setter: setter(j, v))
            for i, out in enumerate(OUTPUTS):
                self._register_output(f"{c}.{out}", n * n + i * n + j)
            # the banded compliance (docs/model.md "Sparse compliance"): |j − k| <= compliance_reach
            for k in range(max(0, j - self.compliance_reach), min(n, j + self.compliance_reach + 1)):
                self._register_output(f"{c}.compliance[{k + 1}]", j * n + k)
        self._register_reach()
        self.register_variable(Real("window_start", causality=Fmi2Causality.output, initial=Fmi2Initial.exact,
                                    start=0.0, getter=lambda: self.model.x0 if self.model else 0.0), nested=False)

    def _register_reach(self) -> None:
        """``compliance_reach``, the build option, as a calculated parameter (both track FMUs)."""
        self.register_variable(Integer("compliance_reach", causality=Fmi2Causality.calculatedParameter,
                                       variability=Fmi2Variability.fixed, initial=Fmi2Initial.calculated,
                                       getter=lambda: self.compliance_reach,
                                       description="compliance[k] exists for |j - k| <= compliance_reach; "
                                                   "an absent entry is zero (a build option)"), nested=False)

    def _register_parameters(self, n_contacts: int) -> None:
        """``n_contacts`` and every field of TrackParams, MeshParams and WindowParams under its
        name (shared with the track-with-contact variant), and the fast read and write plans."""
        self.n_contacts = int(n_contacts)
        self._phase = "instantiated"  # -> "initialised" (exitInitializationMode) -> "terminated"
        self.params = {f.name: f.default for cls in PARAMETER_CLASSES for f in dataclasses.fields(cls)}
        self.model = None  # SlabTrack, built in exit_initialization_mode
        self._table_level = 0  # how much of the output table is current: 0 nothing, then RAIL or ALL
        self._read_plans = {}  # value references asked for -> (table positions, other getters, level)
        self._output_position = {}  # value reference -> position in the output table
        self._input_position = {}  # value reference -> (input array attribute, index in it)
        self._write_plans = {}  # value references written -> _write_plan(them), None if not all inputs
        self.register_variable(Integer("n_contacts", causality=Fmi2Causality.calculatedParameter,
                                       variability=Fmi2Variability.fixed, initial=Fmi2Initial.calculated,
                                       getter=lambda: self.n_contacts), nested=False)
        for name, default in self.params.items():
            kind = Boolean if isinstance(default, bool) else Real
            self.register_variable(kind(name, causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed,
                                        getter=lambda name=name: self.params[name],
                                        setter=lambda value, name=name: self._set_fixed(name, value,
                                                                                        self.params.__setitem__)),
                                   nested=False)

    def _register_input(self, name: str, array: str, index: int, setter=None, **options) -> None:
        """A Real input stored at ``getattr(self, array)[index]`` (vectorised writes use that)."""
        if setter is None:
            setter = lambda v: getattr(self, array).__setitem__(index, v)  # noqa: E731
        var = Real(name, causality=Fmi2Causality.input, start=0.0,
                   getter=lambda: getattr(self, array)[index], setter=setter, **options)
        self.register_variable(var, nested=False)
        self._input_position[var.value_reference] = (array, index)

    # -- inputs and outputs ------------------------------------------------------------------
    def _set_x(self, j: int, value: float) -> None:
        self.x[j] = value

    def _set_force(self, j: int, value: float) -> None:
        self.forces[j] = value
        self._table_level = 0

    def _register_output(self, name: str, position: int) -> None:
        var = Real(name, causality=Fmi2Causality.output, initial=Fmi2Initial.exact, start=0.0,
                   getter=lambda: self._outputs(self._level_of(position))[position])
        self.register_variable(var, nested=False)
        self._output_position[var.value_reference] = position

    def _outputs(self, level: int = ALL) -> np.ndarray:
        """The output table, current up to ``level`` for the forces currently set (recomputed
        only after a step or a force change, and only as far as asked: the master's hot path
        needs the rail z alone; slab and CSL need the whole end-of-step state)."""
        if self._table_level < level and self.model is not None:  # (before initialisation: start values)
            model = self.model
            if self.pending and level == RAIL:
                model.rail_response(self.forces, out=self._rail)
            else:
                model.write_response(self.forces, self._responses)
                level = ALL
            self._table_level = level
        return self._table

    def _set_compliance(self) -> None:
        """Write the compliance of the step now pending (zero if none) into the output table."""
        if self.pending:
            self.model.write_compliance(self._compliance)
        else:
            self._compliance[:] = 0.0
        self._table_level = 0

    def get_real(self, vrs):
        """One vectorised read of the outputs asked for, whatever else is asked with them
        (vtim's master asks for outputs only; libcosim's observer for every variable, parameters
        included): the output table is computed once, as far as the outputs need, and read as
        one slice where the outputs run in the table's order; inputs are gathered from their
        arrays, and only parameters go through their getters (pythonfmu would call one getter
        per variable)."""
        key = tuple(vrs)
        plan = self._read_plans.get(key)
        if plan is None:
            plan = self._read_plans[key] = self._read_plan(vrs)
        level, take, mixed = plan
        if mixed is None:  # outputs only: the master's reads
            return self._outputs(level)[take].tolist()
        where, inputs, others, getters = mixed
        values = np.empty(len(key))
        values[where] = self._outputs(level)[take]
        for array, into, indices in inputs:
            values[into] = getattr(self, array)[indices]
        if getters:
            values[others] = [getter() for getter in getters]
        return values.tolist()

    def _read_plan(self, vrs):
        """(table level the outputs need, what picks them out of the table, None if nothing
        else is asked for, else (where the outputs go in the answer, [(input array, where its
        entries go, their indices)], where the other variables go, their getters))."""
        positions = [self._output_position.get(vr) for vr in vrs]
        where = [i for i, p in enumerate(positions) if p is not None]
        level = max((self._level_of(positions[i]) for i in where), default=0)
        take = _taker([positions[i] for i in where])
        rest = [i for i, p in enumerate(positions) if p is None]
        if not rest:
            return level, take, None
        inputs = {}
        for i in rest:
            if vrs[i] in self._input_position:
                array, index = self._input_position[vrs[i]]
                inputs.setdefault(array, ([], []))
                inputs[array][0].append(i)
                inputs[array][1].append(index)
        others = [i for i in rest if vrs[i] not in self._input_position]
        return level, take, (np.array(where, dtype=np.intp),
                             [(array, np.array(into), np.array(indices)) for array, (into, indices) in inputs.items()],
                             np.array(others, dtype=np.intp), [self.vars[vrs[i]].getter for i in others])

    def _level_of(self, position: int) -> int:
        """How far the output table must be current to read ``position`` of it."""
        n = self.n_contacts
        return RAIL if position < n * n + 3 * n else ALL  # the compliance, or rail z, vz, az

    def set_real(self, vrs, values):
        """Vectorised writes when every variable is an input, in any order (the master's hot
        path; pythonfmu would call one setter per variable)."""
        key = tuple(vrs)
        plan = self._write_plans.get(key, False)
        if plan is False:  # a new set of variables: None unless all of them are inputs
            plan = self._write_plans[key] = self._write_plan(vrs)
        if plan is None:
            return super().set_real(vrs, values)
        groups, outputs_change = plan
        if not isinstance(groups[0][2], slice):
            values = np.asarray(values, dtype=float)
        for array, positions, block in groups:
            getattr(self, array)[positions] = values[block]
        if outputs_change:
            self._table_level = 0

    def _write_plan(self, vrs):
        """([(input array, indices in it, indices in the values)], whether the output table
        goes stale), or None unless every variable is an input."""
        targets = [self._input_position.get(vr) for vr in vrs]
        if None in targets:
            return None
        groups = {}
        for i, (array, index) in enumerate(targets):
            groups.setdefault(array, ([], []))
            groups[array][0].append(index)
            groups[array][1].append(i)
        # runs of consecutive entries (the master's writes) go as slices, with no array made of the values
        runs = all(_run(indices) and _run(block) for indices, block in groups.values())
        return ([(array, _run(indices), _run(block)) if runs else (array, np.array(indices), np.array(block))
                 for array, (indices, block) in groups.items()],
                any(self._stales_outputs(array, indices) for array, (indices, _) in groups.items()))

    def _stales_outputs(self, array: str, indices: list[int]) -> bool:
        """Whether writing ``indices`` of the input array ``array`` makes the output table
        stale: the forces do (the outputs are affine in them), the positions do not."""
        return array == "inputs" and min(indices) < self.n_contacts

    def _error(self, message: str) -> None:
        self.log(message, Fmi2Status.error)

    # -- the FMI state machine: what may be called when ------------------------------------------
    def _set_fixed(self, name: str, value, store) -> None:
        """Set fixed parameter ``name``; refused (logged, then raised: pythonfmu reports
        fmi2Fatal) once initialisation has ended, when a new value would be ignored."""
        if self._phase != "instantiated":
            self._refuse(f"setting {name} = {value!r} is not allowed after initialisation: it is a fixed "
                         "parameter (set it between instantiate and exitInitializationMode)")
        store(name, value)

    def _fixed_attribute(self, name: str, kind=float):
        """The setter of a fixed parameter held as attribute ``name``."""
        return lambda value: self._set_fixed(name, kind(value), lambda _, v: setattr(self, name, v))

    def _refuse(self, message: str):
        """Log ``message`` with status error and raise it (pythonfmu turns it into fmi2Fatal)."""
        self._error(message)
        raise ValueError(message)

    def _check_step_call(self, current_time: float, step_size: float) -> str:
        """Refuse a doStep in the wrong state (raised); the problem with ``step_size`` ("" if none)."""
        if self._phase != "initialised":
            self._refuse(f"doStep at t = {current_time!r} s is not allowed "
                         + ("after terminate" if self._phase == "terminated" else "before exitInitializationMode"))
        if not 0.0 < step_size < float("inf"):  # (NaN fails both)
            return f"step size {step_size!r} s is not allowed: it must be finite and > 0"
        return ""

    def terminate(self):
        self._phase = "terminated"

    # -- life cycle --------------------------------------------------------------------------
    def exit_initialization_mode(self):
        try:
            self.model = SlabTrack(self.x.copy(), *self._parameter_sets(), reach=self.compliance_reach)
            self.log(f"track stepping kernels: {self.model.kernels}", Fmi2Status.ok)
            self.model.static(self.forces)
        except ValueError as exc:
            self._error(f"track FMU initialisation failed: {exc}")
            raise
        self._table_level = 0
        self._phase = "initialised"

    def _parameter_sets(self):
        """TrackParams, MeshParams, WindowParams from the parameters set (ValueError if bad)."""
        return [cls(**{f.name: self._typed(f, self.params[f.name]) for f in dataclasses.fields(cls)})
                for cls in PARAMETER_CLASSES]

    @staticmethod
    def _typed(field, value):
        return bool(value) if isinstance(field.default, bool) else float(value)

    def do_step(self, current_time: float, step_size: float) -> bool:
        keep_thread_state()  # a C++ master's worker thread: keep its Python state between calls
        model = self.model
        # A discarded step must change nothing: the model checks its inputs before it changes
        # anything, except that without feedthrough the forces are committed after a predict
        # (which may shift the window), so they are checked first.
        problem = self._check_step_call(current_time, step_size) or (
            "" if self.direct_feedthrough else self._not_finite())
        if problem:
            self._error(f"step at t = {current_time} s rejected: {problem}")
            return False
        try:
            if self.pending:  # (direct feedthrough): the new step's compliance goes into the table with it
                model.commit_and_predict(self.forces, self.x, step_size, compliance=self._compliance)
            else:
                model.predict(self.x, step_size)
                if not self.direct_feedthrough:
                    model.commit(self.forces)
        except ValueError as exc:
            self._error(f"step at t = {current_time} s rejected: {self._not_finite() or exc}")
            return False
        self.dt = step_size
        if self.pending:
            self._table_level = 0
        else:
            self.pending = self.direct_feedthrough
            self._set_compliance()
        return True

    def _not_finite(self) -> str:
        """The inputs that are not finite, by FMI name ("" if none)."""
        bad = [f"contact[{j + 1}].{name} = {values[j]}" for name, values in (("force", self.forces), ("x", self.x))
               for j in np.flatnonzero(~np.isfinite(values))]
        return f"{', '.join(bad)} is not finite" if bad else ""

    # -- rollback: the numpy state too (the base class saves only registered variables) --------
    def _get_fmu_state(self):
        return {
            "model": self.model.get_state() if self.model else None,
            "pending": self.pending,
            "dt": self.dt,
            "x": self.x.copy(),
            "forces": self.forces.copy(),
            "params": dict(self.params),
            "direct_feedthrough": self.direct_feedthrough,
        }

    def _set_fmu_state(self, state):
        self.params = dict(state["params"])
        self.direct_feedthrough = bool(state["direct_feedthrough"])
        self.x[:], self.forces[:] = state["x"], state["forces"]  # (views of self.inputs)
        self.dt = float(state["dt"])
        self.pending = bool(state["pending"])
        if state["model"] is not None:
            self.model.set_state(state["model"])
            if self.pending:
                self.model.predict(np.array(state["model"]["contact_x"]), self.dt)
        self._set_compliance()

    @staticmethod
    def _fmu_state_to_bytes(state) -> bytes:
        return json.dumps(state, default=lambda a: a.tolist()).encode("utf-8")

    @staticmethod
    def _fmu_state_from_bytes(data: bytes):
        return json.loads(data.decode("utf-8"))
