"""Coupling schemes: one class per scheme behind one small protocol, and their registry
(MODEL.md §5; as scipy.integrate has one class per solver).

A scheme advances a :class:`~orchestrator.coupling.Coupler` by one step: :meth:`Scheme.step`
returns the wheel positions, the irregularity under them and the contact iterations, with
the coupler's ``force`` updated to the end-of-step forces. :meth:`Scheme.lacks` says what a
pair of FMUs lacks for the scheme, so that :func:`choose_scheme` can pick the best scheme the
two FMUs support. Adding a scheme is a class here and a line in :data:`REGISTRY`.

``feedthrough``
    One doStep per FMU per step. After the steps, the rail and wheel displacements are affine
    in the end-of-step forces through the compliances the FMUs expose; the Hertz system is
    solved by Newton at the communication point and the forces are set after the step.
``rollback``
    For FMUs that can save and restore their state but expose no compliance: each step is
    repeated (restore, set forces, step) until the forces agree, by quasi-Newton with an
    interface compliance estimated once by finite differences.
``contact-fmu``
    For a vehicle FMU with neither compliance outputs nor state support: the built-in track
    FMU with the contact inside (fmu_track/vtim_track_contact_slave.py) in place of the track,
    the two coupled by plain signal exchange, vehicle first (a Gauss–Seidel master). The track
    FMU takes the wheels at the step's end and solves the Hertz contact itself.
``jacobi``, ``gauss-seidel``
    Explicit: the force found at t is held over the step (or linearly extrapolated).
``monolithic``
    The same track and vehicle cores in one process, Newton on the contact every step: the
    yardstick for every scheme's coupling error.
"""
from __future__ import annotations

from typing import ClassVar

import numpy as np

from fmu_track.contact import band_of

from ..errors import CouplingError, InterfaceError
from ..fmus.instance import FmuInstance
from ..interface import contact_track_signals, diagonal_names, wheelset_names


class Scheme:
    """The protocol: a scheme's class attributes say what it needs, its methods make a step."""

    name: ClassVar[str]
    direct_feedthrough: ClassVar[bool] = False  # FMUs' outputs after doStep depend on forces set after it
    needs_compliance: ClassVar[bool] = False  # the compliance outputs of INTERFACE.md
    needs_state: ClassVar[bool] = False  # fmi2Get/SetFMUstate
    in_process: ClassVar[bool] = False  # couples the models' cores, not FMUs
    contact_track: ClassVar[bool] = False  # couples the track FMU with the contact inside (open_pair opens it)

    def __init__(self, coupler):
        self.coupler = coupler

    @classmethod
    def lacks(cls, vehicle: FmuInstance, track: FmuInstance) -> list[str]:
        """What the two FMUs lack for this scheme, one phrase each (empty: it runs them)."""
        missing = []
        if cls.needs_compliance:
            n = int(vehicle.get_value("n_wheelsets"))
            for inst, prefix in ((vehicle, "wheelset"), (track, "contact")):
                absent = [name for name in diagonal_names(prefix, n) if not inst.has(name)]
                if absent:
                    missing.append(f"{inst.name} FMU {inst.path.name} has no {absent[0]} (compliance outputs)")
        if cls.needs_state:
            missing += [f"{inst.name} FMU {inst.path.name} cannot get and set its state (canGetAndSetFMUstate)"
                        for inst in (vehicle, track) if not inst.can_handle_state]
        return missing

    def start(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(static loads, wheel x, rail z, wheel z) at t = 0, from static equilibrium."""
        pair = self.coupler.pair
        veh, trk = pair.accessors["veh_step"](), pair.accessors["trk_step"]()
        return pair.static_loads, veh["x"], trk["z"], veh["z"]

    def step(self, t: float) -> tuple[np.ndarray, np.ndarray, int]:
        """Advance from t to t + Δt; (x, r, contact iterations) at the end of the step."""
        raise NotImplementedError

    def advance(self, k: int, count: int, record: np.ndarray, sink) -> None:
        """Steps k … k + count − 1 (:meth:`Coupler.advance`): one :meth:`Coupler.step` each."""
        c = self.coupler
        for j, rec in enumerate(record.tolist()):
            data = c.step(k + j, rec)
            if data is not None:
                sink(data)

    @property
    def checkpointable(self) -> bool:
        """Whether :meth:`state` can be taken: both FMUs serialise their state."""
        pair = self.coupler.pair
        return all(inst.can_serialize_state for inst in (pair.vehicle, pair.track))

    def state(self) -> dict:
        """What :meth:`restore` needs to go on bit for bit after a checkpoint (between steps):
        both FMUs' states, serialised (fmi2SerializeFMUstate)."""
        pair = self.coupler.pair
        return {"fmus": [inst.serialized_state() for inst in (pair.vehicle, pair.track)]}

    def restore(self, state: dict) -> None:
        pair = self.coupler.pair
        for inst, data in zip((pair.vehicle, pair.track), state["fmus"]):
            inst.restore_serialized(data)

    def outputs(self) -> tuple[np.ndarray, dict, float, float]:
        """(wheel z, rail outputs by name, car-body az, car-body z) of the step just made: the
        two recording reads, their arrays views of the readers' buffers (valid until the next
        step; the results writer copies them)."""
        a = self.coupler.pair.accessors
        return self.outputs_of(a["veh_rec"].fresh(), a["trk_rec"].fresh())

    @staticmethod
    def outputs_of(veh: dict, rail: dict) -> tuple[np.ndarray, dict, float, float]:
        """:meth:`outputs` from the blocks of the two recording reads (``veh_rec``, ``trk_rec``)."""
        car_az = veh["carbody_az"].item() if "carbody_az" in veh else np.nan
        car_z = veh["carbody_z"].item() if "carbody_z" in veh else np.nan
        return veh["z"], rail, car_az, car_z

    # FMU helpers -----------------------------------------------------------------------------------
    def _do_step(self, inst: FmuInstance, t: float) -> None:
        if not inst.do_step(t, self.coupler.dt):
            self._rejected(inst)

    @staticmethod
    def _rejected(inst: FmuInstance):
        raise CouplingError(f"{inst.name} rejected the step: {' | '.join(str(r) for r in inst.errors()[-1:])}")

    def _step_both(self, t: float, track_forces: np.ndarray | None = None):
        """Step the vehicle, move the contacts to its wheelsets (and set ``track_forces`` on
        the track in the same call, if given), step the track; return the vehicle's and the
        track's reads after the step."""
        pair = self.coupler.pair
        a = pair.accessors
        self._do_step(pair.vehicle, t)
        veh = a["veh_step"]()
        x = pair.contact_x(veh["x"])
        if track_forces is None:
            a["trk_x"](x)
        else:
            a["trk_fx"](np.concatenate([track_forces, x]))
        self._do_step(pair.track, t)
        return veh, a["trk_step"]()

    def _set_forces(self, force: np.ndarray) -> None:
        a = self.coupler.pair.accessors
        a["veh_f"](force)
        a["trk_f"](force)

    def _advance_fmus(self, t: float, force: np.ndarray):
        """Set end-of-step forces, step both FMUs; return (x, r, gap)."""
        c = self.coupler
        self._set_forces(force)
        veh, trk = self._step_both(t)
        x = veh["x"]
        r = c.r(x)
        return x, r, c.gap(veh["z"], trk["z"], r)


class Feedthrough(Scheme):
    name = "feedthrough"
    direct_feedthrough = True
    needs_compliance = True

    def __init__(self, coupler):
        super().__init__(coupler)
        pair = coupler.pair
        n, a = pair.n, pair.accessors
        # The step's few FMI calls, each with its arguments and buffers prebuilt: the reads
        # land in fixed arrays (views below), the writes go from fixed arrays.
        self._step_vehicle, self._step_track = pair.vehicle.stepper(coupler.dt), pair.track.stepper(coupler.dt)
        self._read_vehicle, self._read_track = a["veh_step"].read, a["trk_step"].read
        view = a["veh_step"].view
        self._wheel_z, self._wheel_x = view["z"], view["x"]
        self._rail_z = a["trk_step"].view["z"]
        # The compliances as read (all n × n entries, row by row), or scattered into banded or
        # dense storage for the reach of the two (absent entries zero, INTERFACE.md)
        reach = max(p.reach for p in pair.patterns)
        self._wheel_C, self._wheel_put = _coupling_store(view["C"], pair.patterns[0], n, reach)
        self._rail_C, self._rail_put = _coupling_store(a["trk_step"].view["C"], pair.patterns[1], n, reach)
        fx = a["trk_fx"]  # [forces (n); contact x (n_track)]
        self._write_fx, self._fx_force, self._fx_x = fx.write, fx.values[:n], fx.values[n:]
        self._contact_x = pair.contact_x
        self._vehicle_forces, self._track_forces = a["veh_f"], a["trk_f"]
        self._loop = False  # the compiled loop (orchestrator/coupling/fmi_loop.py), made at the first advance

    def start(self):
        loads, x, rail, wheel = super().start()
        self.start_x = x.copy()  # the wheelset positions at t = 0 (the compiled loop's positions start from them)
        return loads, x, rail, wheel

    def advance(self, k, count, record, sink):
        """The steps in the compiled loop over native FMUs where it runs them (bit for bit as
        :meth:`step`: orchestrator/coupling/fmi_loop.py; off with VTIM_FMI_LOOP=0), else, and
        for the steps it leaves, one :meth:`step` each."""
        if self._loop is False:
            from .fmi_loop import compiled_loop

            self._loop = compiled_loop(self)
        done = 0 if self._loop is None else self._loop.advance(k, count, record, sink)
        if self._loop is not None and not self._loop.usable:
            self._loop = None
        if done < count:
            super().advance(k + done, count - done, record[done:], sink)

    def step(self, t):
        if not self._step_vehicle(t):
            self._rejected(self.coupler.pair.vehicle)
        self._read_vehicle()
        return self.finish(t)

    def finish(self, t):
        """The rest of :meth:`step` after the vehicle's step and read."""
        # The last step's end forces reach the track with the new positions, in one FMI call
        # (INTERFACE.md: set after that step, before the next); on a recorded step they were
        # also set at once, so that the outputs recorded include them.
        c = self.coupler
        x = self._wheel_x.copy()
        self._fx_force[:] = c.force
        self._contact_x(x, out=self._fx_x)
        self._write_fx()
        if not self._step_track(t):
            self._rejected(c.pair.track)
        self._read_track()
        if self._wheel_put is not None:
            self._wheel_C.put(*self._wheel_put)
        if self._rail_put is not None:
            self._rail_C.put(*self._rail_put)
        r = c.r(x)
        force, iterations = c.contact(self._wheel_z, self._rail_z, r, self._wheel_C, self._rail_C)
        self._vehicle_forces(force)
        if c.recording:
            self._track_forces(force)
        c.force_before, c.force = c.force, force
        return x, r, iterations


def _coupling_store(values: np.ndarray, pattern, n: int, reach: int):
    """(the compliance array the contact Newton takes, None or the (positions, values) to put
    into it after each read): the read values themselves where they are the whole n × n matrix
    and the band is not narrower; else a zeroed array, banded n × (2 reach + 1) where that is
    narrower than n, else n × n (:meth:`~orchestrator.interface.CompliancePattern.positions`)."""
    w = 2 * reach + 1
    if w >= n and pattern.rows.size == n * n:
        return values.reshape(n, n), None
    return np.zeros((n, w if w < n else n)), (pattern.positions(n, reach), values)


class Rollback(Scheme):
    name = "rollback"
    needs_state = True

    def __init__(self, coupler):
        super().__init__(coupler)
        self.interface_compliance = None  # ∂gap/∂F, by finite differences on the first step

    def state(self):
        return {**super().state(), "interface_compliance": self.interface_compliance}

    def restore(self, state):
        super().restore(state)
        self.interface_compliance = state["interface_compliance"]

    def step(self, t):
        c = self.coupler
        pair = c.pair
        saved = (pair.vehicle.get_state(), pair.track.get_state())

        def restore():
            pair.vehicle.set_state(saved[0])
            pair.track.set_state(saved[1])

        force = c.extrapolated_force() if c.extrapolate else c.force.copy()
        try:
            if self.interface_compliance is None:  # ∂gap/∂F by finite differences, once
                _, _, base = self._advance_fmus(t, force)
                columns = []
                for k in range(c.n):
                    restore()
                    dF = 1e-3 * max(float(np.max(c.static_loads)), 1.0)
                    _, _, shifted = self._advance_fmus(t, force + dF * np.eye(c.n)[k])
                    columns.append((shifted - base) / dF)
                self.interface_compliance = np.column_stack(columns)
                restore()
            for iteration in range(1, c.max_iter + 1):
                x, r, gap = self._advance_fmus(t, force)
                residual = force - c.hertz.force(gap)
                if np.max(np.abs(residual)) <= c.tol * max(float(np.max(np.abs(force))), 1.0) * 10:
                    break
                jacobian = np.eye(c.n) - c.hertz.stiffness(gap)[:, None] * self.interface_compliance
                force = force - np.linalg.solve(jacobian, residual)
                restore()
            else:
                raise CouplingError(f"rollback iteration did not converge in {c.max_iter} iterations")
        finally:
            for inst, state in zip((pair.vehicle, pair.track), saved):
                inst.free_state(state)
        c.force_before, c.force = c.force, force
        return x, r, iteration


class ContactFmu(Scheme):
    """The vehicle FMU and the track FMU with the contact inside, by signal exchange only, one
    doStep each per step, vehicle first (the track's ``master_order = "vehicle-first"``): the
    vehicle steps with the forces it holds; its outputs, now at the step's end, go to the
    track's inputs of the same name (:func:`~orchestrator.interface.contact_track_signals`); the
    track steps, solving the Hertz contact at the step's end with those wheels (docs/model.md,
    "Track FMU with contact"); its ``wheelset[i].force`` go to the vehicle. Measured against
    feedthrough, this order was 5 times closer than a parallel master's and has no start
    transient (docs/scenario.md, "Coupling schemes"). The track gets the scenario's vehicle
    speed as its ``speed`` all the same (:func:`~orchestrator.contact_track.contact_track_parameters`;
    it matters only to a parallel or track-first master's first step)."""

    name = "contact-fmu"
    direct_feedthrough = True  # a vehicle that has the switch gives its outputs for the forces set last, as in export
    contact_track = True
    master_order = "vehicle-first"  # the track with contact's parameter: how this scheme steps the two

    @classmethod
    def lacks(cls, vehicle, track):
        """Nothing of the vehicle (the interface check asks for what the track with contact
        takes); of the track: that it is the track with contact or has it as a twin
        (``contact_twin``, given to :func:`~orchestrator.coupling.driver.open_pair` for the built-in track)."""
        if track.has("wheelset[1].force") or getattr(track, "contact_twin", None) is not None:
            return []
        return [f"track FMU {track.path.name} has no twin with the contact inside (the built-in track has: "
                'track.fmu = "track")']

    def __init__(self, coupler):
        super().__init__(coupler)
        pair = coupler.pair
        vehicle, track, n = pair.vehicle, pair.track, pair.n
        self._steps = ((vehicle, vehicle.stepper(coupler.dt)), (track, track.stepper(coupler.dt)))
        signals = contact_track_signals(n, lambda name: causality_of(vehicle, name) == "output",
                                        lambda name: causality_of(track, name) == "input")
        self._read_signals, self._signals = vehicle.real_reader(signals)
        self._write_signals, self._track_inputs = track.real_writer(signals)
        self._read_track, self._track_outputs = track.real_reader(
            wheelset_names("wheelset", n, "force") + wheelset_names("contact", n, "irregularity"))
        self._wheel_x = [signals.index(name) for name in wheelset_names("wheelset", n, "x")]

    def step(self, t):
        c = self.coupler
        n = c.n
        (vehicle, step_vehicle), (track, step_track) = self._steps
        if not step_vehicle(t):
            self._rejected(vehicle)
        self._read_signals()
        self._track_inputs[:] = self._signals
        self._write_signals()
        if not step_track(t):
            self._rejected(track)
        self._read_track()
        force = self._track_outputs[:n].copy()
        c.pair.accessors["veh_f"](force)
        c.force_before, c.force = c.force, force
        return self._signals[self._wheel_x].copy(), self._track_outputs[n:].copy(), 1


def causality_of(inst: FmuInstance, name: str) -> str | None:
    """The causality of FMU variable ``name`` (None: the FMU has no such variable)."""
    var = inst.variables.get(name)
    return None if var is None else var.causality


class Jacobi(Scheme):
    name = "jacobi"

    def step(self, t):
        c = self.coupler
        x, r, gap = self._advance_fmus(t, c.held_force())
        c.force_before, c.force = c.force, c.hertz.force(gap)
        return x, r, 1


class GaussSeidel(Scheme):
    name = "gauss-seidel"

    def step(self, t):
        c = self.coupler
        pair = c.pair
        a = pair.accessors
        a["veh_f"](c.held_force())
        self._do_step(pair.vehicle, t)
        veh = a["veh_step"]()
        x = veh["x"]
        r = c.r(x)
        a["trk_x"](pair.contact_x(x))
        a["trk_f"](c.hertz.force(c.gap(veh["z"], a["trk_step"]()["z"], r)))  # with the new wheels
        self._do_step(pair.track, t)
        c.force_before, c.force = c.force, c.hertz.force(c.gap(veh["z"], a["trk_step"]()["z"], r))
        return x, r, 1


class Monolithic(Scheme):
    name = "monolithic"
    in_process = True
    checkpointable = True  # (the cores' states, :meth:`state`)

    @classmethod
    def lacks(cls, vehicle, track):
        return ["monolithic couples the built-in models in process, not FMUs"]

    def start(self):
        vehicle, track = self.coupler.cores
        names = vehicle.output_names  # the car body's outputs in output_vector, if the vehicle has them
        self._car = [names.index(name) if name in names else None for name in ("carbody.az", "carbody.z")]
        loads = np.asarray(vehicle.static_loads, dtype=float)
        track.static(loads)
        self._last = None
        self._loop = False  # the compiled loop (orchestrator/coupling/monolithic.py), made at the first advance
        self._ahead = None  # (first step, X, R) made ahead for it
        return loads, vehicle.wheelset_x(0.0), track.contact_response()["z"], vehicle.wheelset_z(loads)

    AHEAD = 1000  # steps whose wheel positions and irregularity are made at once for the loop

    def _positions(self, k: int, count: int):
        """(k, X, R): the wheelset positions of steps k … k + count − 1 at their ends, as
        :meth:`step` has them, and the irregularity under them; None if the irregularity fails."""
        c = self.coupler
        dt, steps = c.dt, np.arange(k, k + count)
        X = np.ascontiguousarray(c.cores[0].wheelset_x((steps * dt + dt)[:, None]))
        try:
            return k, X, np.ascontiguousarray(c.r(X, ((steps + 1) * dt)[:, None]), dtype=float)
        except Exception:
            return None

    def _stretch(self, k: int, count: int):
        """(X, R) of steps k … k + count − 1, from positions made :data:`AHEAD` steps at a
        time (or for these steps alone where that fails); None if the irregularity fails."""
        ahead = self._ahead
        if ahead is None or not (ahead[0] <= k and k + count <= ahead[0] + len(ahead[1])):
            ahead = self._ahead = (self._positions(k, max(count, self.AHEAD))
                                   or (self._positions(k, count) if count < self.AHEAD else None))
            if ahead is None:
                return None
        first = k - ahead[0]
        return ahead[1][first:first + count], ahead[2][first:first + count]

    def advance(self, k, count, record, sink):
        """The steps in the compiled loop where it runs these cores (bit for bit as :meth:`step`),
        in calls of at most its capacity; those it leaves (a window shift, an error to name)
        and any other cores' by :meth:`step`."""
        c = self.coupler
        if self._loop is False:
            from .monolithic import compiled_loop

            self._loop = compiled_loop(c)
        loop = self._loop
        if loop is None:
            return super().advance(k, count, record, sink)
        stretch = self._stretch(k, count)
        if stretch is None:  # (an irregularity that fails somewhere: step by step, the error says where)
            return super().advance(k, count, record, sink)
        X, R = stretch
        mask = np.ascontiguousarray(record, dtype=np.uint8)
        j = 0
        while j < count:
            end = min(count, j + loop.CAPACITY)
            made = loop.steps(X[j:end], R[j:end], mask[j:end])
            recorded = loop.struct.rows  # (copied: the next call writes the same buffers)
            force, rail, vehicle, wheel_z = (a[:recorded].copy() for a in (
                loop.record_force, loop.record_rail, loop.record_vehicle, loop.record_wheel_z))
            for row, (s, iterations) in enumerate(zip(loop.record_step[:recorded].tolist(),
                                                      loop.record_iterations[:recorded].tolist())):
                c.t_end = (k + j + s + 1) * c.dt
                self._last = (dict(zip(loop.rail_names, rail[row])), vehicle[row], wheel_z[row])
                sink(c.record(X[j + s], R[j + s], iterations, force[row]))
            j += made
            c.steps_done = k + j
            if j < end:  # a step the loop leaves to Python
                data = c.step(k + j, bool(mask[j]))
                if data is not None:
                    sink(data)
                j += 1
        c.t_end = (k + count) * c.dt

    def step(self, t):
        c = self.coupler
        vehicle, track = c.cores
        dt = c.dt
        vehicle.predict(dt)
        x = vehicle.wheelset_x(t + dt)
        track.predict(x, dt)
        r = c.r(x)
        guess = c.force
        # the entries the FMUs expose, in the same storage (so that co-simulation gives the same bits)
        reach = max(track.reach, getattr(vehicle, "reach", vehicle.n_wheelsets - 1))
        force, iterations = c.contact(vehicle.wheelset_z(guess), track.rail_z(guess), r,
                                      band_of(vehicle.compliance, reach), band_of(track.compliance, reach))
        if c.recording:  # read while the step is pending, as the FMUs' outputs are
            self._last = (track.contact_response(force), vehicle.output_vector(force), vehicle.wheelset_z(force))
        vehicle.commit(force)
        track.commit(force)
        c.force_before, c.force = c.force, force
        return x, r, iterations

    def state(self):
        return {"models": [model.get_state() for model in self.coupler.cores]}

    def restore(self, state):
        for model, saved in zip(self.coupler.cores, state["models"]):
            model.set_state(saved)

    def outputs(self):
        rail, values, wheel_z = self._last
        car_az, car_z = (np.nan if j is None else values.item(j) for j in self._car)
        return wheel_z, rail, car_az, car_z


REGISTRY: dict[str, type[Scheme]] = {cls.name: cls for cls in (Feedthrough, Rollback, ContactFmu, Jacobi, GaussSeidel,
                                                                  Monolithic)}
SCHEMES = tuple(REGISTRY)
AUTO = "auto"
PREFERRED = (Feedthrough, Rollback)  # what "auto" picks, best first: both implicit
FALLBACK = ContactFmu  # what "auto" picks where neither runs: the track FMU with contact, by signal exchange


def scheme_class(name: str) -> type[Scheme]:
    try:
        return REGISTRY[name]
    except KeyError:
        raise ValueError(f"coupling = {name!r} is not allowed: choose one of {', '.join((AUTO,) + SCHEMES)}") from None


def choose_scheme(vehicle: FmuInstance, track: FmuInstance) -> str:
    """The best scheme the two FMUs support (feedthrough, then rollback, then contact-fmu, which
    couples the track's twin with the contact inside), or an :class:`InterfaceError` naming what
    each lacks and which schemes would run them."""
    reasons = []
    for cls in PREFERRED + (FALLBACK,):
        missing = cls.lacks(vehicle, track)
        if not missing:
            return cls.name
        reasons.append(f"{cls.name} needs what they lack: {'; '.join(missing)}")
    would = [cls.name for cls in REGISTRY.values() if not cls.in_process and not cls.lacks(vehicle, track)]
    raise InterfaceError(f"no implicit coupling scheme runs these FMUs ({' / '.join(reasons)}); "
                         f"schemes that would run them (explicit, less accurate): {', '.join(would) or 'none'}; "
                         "name one with run.coupling")
