"""The co-simulation master: vehicle and track coupled through Hertz contact (MODEL.md §4–5).

:func:`open_pair` instantiates and checks two FMUs and makes the static start; :class:`Coupler`
drives a run step by step with one of the coupling schemes of :mod:`orchestrator.coupling.schemes`
(registry ``SCHEMES``, chosen by name, or by :func:`~orchestrator.coupling.schemes.choose_scheme`
for ``auto``).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from fmu_track.contact import ContactNotConverged, Hertz, contact_step, dense_from_band, solve_contact

from ..errors import CouplingError, InterfaceError
from ..fmus.instance import FmuInstance
from ..interface import CompliancePattern, contact_track_signals, diagonal_names, wheelset_names
from ..results.record import StepData
from .schemes import AUTO, REGISTRY, causality_of, choose_scheme, scheme_class


# -- the FMU pair -------------------------------------------------------------------------------
@dataclass
class FmuPair:
    """A vehicle and a track FMU instantiated, checked and started from static equilibrium."""

    vehicle: FmuInstance
    track: FmuInstance
    n: int
    n_track: int
    static_loads: np.ndarray
    feedthrough: bool
    carbody: str | None = None
    accessors: dict = field(default_factory=dict)
    scheme: str | None = None  # the coupling scheme the pair was checked for
    patterns: tuple = ()  # (vehicle, track) CompliancePattern: the compliance entries each has

    def contact_x(self, x: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """Track contact positions for wheelset positions ``x``: spare contacts (a track with
        more contacts than the vehicle has wheelsets) ride with the rearmost wheelset, unloaded.
        ``out`` (n_track): written in place and returned (a step's prebuilt write buffer)."""
        pad = self.n_track - self.n
        if out is not None:
            out[: self.n] = x
            if pad:
                out[self.n:] = min(x.tolist())
            return out
        return x if pad == 0 else np.concatenate([x, np.full(pad, min(x.tolist()))])

    def free(self) -> None:
        self.vehicle.free()
        self.track.free()


def check_interface(vehicle: FmuInstance, track: FmuInstance, need_compliance: bool) -> tuple[int, int]:
    """Refuse FMUs that lack interface variables, naming exactly what is missing."""
    if not vehicle.has("n_wheelsets"):
        raise InterfaceError(f"vehicle FMU {vehicle.path} has no variable 'n_wheelsets' (INTERFACE.md)")
    if not track.has("n_contacts"):
        raise InterfaceError(f"track FMU {track.path} has no variable 'n_contacts' (INTERFACE.md)")
    n, n_track = int(vehicle.get_value("n_wheelsets")), int(track.get_value("n_contacts"))
    if n_track < n:
        raise InterfaceError(
            f"track FMU {track.path.name} accepts {n_track} contacts but the vehicle has {n} wheelsets; "
            f"build a track with more contacts: vtim build track --n-contacts {n}"
        )
    need = {vehicle: ["speed", "x_start"] + [name for f in ("force", "x", "z", "static_load")
                                             for name in wheelset_names("wheelset", n, f)],
            track: [name for f in ("x", "force", "z") for name in wheelset_names("contact", n, f)]}
    if need_compliance:
        need[vehicle] += diagonal_names("wheelset", n)  # (entries beyond the diagonal may be absent)
        need[track] += diagonal_names("contact", n)
    for inst, names in need.items():
        missing = [name for name in names if not inst.has(name)]
        if missing:
            more = f" and {len(missing) - 3} more" if len(missing) > 3 else ""
            raise InterfaceError(f"{inst.name} FMU {inst.path.name} lacks {', '.join(missing[:3])}{more} (INTERFACE.md)")
    return n, n_track


def open_pair(vehicle_fmu, track_fmu, *, speed: float, x_start: float, vehicle_parameters: dict,
              track_parameters: dict, feedthrough: bool | None = None, scheme: str | None = None,
              contact_twin=None) -> FmuPair:
    """Instantiate both FMUs, check the interface for ``scheme`` (``auto``: the best scheme the
    two support, :func:`~orchestrator.coupling.schemes.choose_scheme`; or, without a scheme, what
    ``feedthrough`` needs), and make the static start (MODEL.md §5). ``pair.scheme`` names the
    scheme checked for. ``contact_twin`` (the built-in track's): ``contact_twin(n, wheelset x at
    t = 0)`` gives (the track FMU with the contact inside for n wheelsets, its parameters beyond
    ``track_parameters``), which replaces the track for a scheme that couples it (contact-fmu)."""
    vehicle = FmuInstance(vehicle_fmu, "vehicle")
    try:
        track = FmuInstance(track_fmu, "track")
    except Exception:
        vehicle.free()
        raise
    track.contact_twin = contact_twin
    try:
        n, n_track = check_interface(vehicle, track, need_compliance=False)
        cls = None
        if scheme is not None:
            if scheme == AUTO:
                scheme = choose_scheme(vehicle, track)
            cls = scheme_class(scheme)
            missing = cls.lacks(vehicle, track)
            if missing:
                would = [name for name, other in REGISTRY.items() if not other.in_process and not other.lacks(vehicle, track)]
                raise InterfaceError(f"coupling = {scheme!r} cannot run these FMUs: {'; '.join(missing)}; "
                                     f"schemes that would: {', '.join(would) or 'none'}")
            feedthrough = cls.direct_feedthrough
        elif feedthrough:
            check_interface(vehicle, track, need_compliance=True)
        feedthrough = bool(feedthrough)
        if vehicle.has("direct_feedthrough"):
            vehicle_parameters = {**vehicle_parameters, "direct_feedthrough": feedthrough}
        vehicle.initialize(speed=speed, x_start=x_start, **vehicle_parameters)
        vehicle.exit_initialization()
        x = vehicle.real_getter(wheelset_names("wheelset", n, "x"))()
        loads = vehicle.real_getter(wheelset_names("wheelset", n, "static_load"))()
        vehicle.real_setter(wheelset_names("wheelset", n, "force"))(loads)
        contact = cls is not None and cls.contact_track
        if contact:
            track, n_track = _start_contact_track(vehicle, track, n, x,
                                                  {**track_parameters, "master_order": cls.master_order})
        else:
            if track.has("direct_feedthrough"):
                track_parameters = {**track_parameters, "direct_feedthrough": feedthrough}
            track.initialize(**track_parameters)
        pair = FmuPair(vehicle, track, n, n_track, loads, feedthrough,
                       "carbody.az" if vehicle.has("carbody.az") else None)
        if not contact:
            pad = n_track - n  # spare contacts ride with the rearmost wheelset and carry nothing
            track.real_setter(wheelset_names("contact", n_track, "x"))(pair.contact_x(x))
            track.real_setter(wheelset_names("contact", n_track, "force"))(np.concatenate([loads, np.zeros(pad)]))
            track.exit_initialization()
        if feedthrough:
            pair.patterns = (CompliancePattern.of(vehicle.has, "wheelset", n), CompliancePattern.of(track.has, "contact", n))
        pair.accessors = _accessors(pair)
        pair.scheme = scheme
        return pair
    except Exception:
        vehicle.free()
        track.free()
        raise


def _start_contact_track(vehicle: FmuInstance, track: FmuInstance, n: int, x: np.ndarray,
                         track_parameters: dict) -> tuple[FmuInstance, int]:
    """(the track FMU with the contact inside, its contacts), in place of ``track`` unless it is
    one: initialised with ``track_parameters`` and its twin's, and the vehicle's initial outputs
    as its inputs, so that it starts statically under their static loads."""
    if not track.has("wheelset[1].force"):
        path, parameters = track.contact_twin(n, x)
        track_parameters = {**track_parameters, **parameters}
        track.free()
        track = FmuInstance(path, "track")
    try:
        n_track = int(track.get_value("n_contacts"))
        missing = [name for name in wheelset_names("wheelset", n, "force") + wheelset_names("contact", n, "z")
                   if not track.has(name)]
        if n_track < n or missing:
            raise InterfaceError(f"track FMU {track.path.name} is no track with contact for {n} wheelsets: it lacks "
                                 f"{(missing or [f'wheelset[{n}].force'])[0]} (INTERFACE.md, \"Track FMU with contact\")")
        track.initialize(**track_parameters)
        signals = contact_track_signals(n, lambda name: causality_of(vehicle, name) == "output",
                                        lambda name: causality_of(track, name) == "input")
        track.real_setter(signals)(vehicle.real_getter(signals)())
        track.exit_initialization()
    except Exception:
        track.free()
        raise
    return track, n_track


class Reader:
    """One vectorised getReal of several named blocks. Calling the reader returns fresh arrays
    per block; the hot loop instead calls :meth:`read`, which refreshes ``values`` in place,
    and uses the block views ``view[name]`` into it (nothing allocated); :meth:`fresh` does
    both: it reads and returns ``view`` (valid until the next read)."""

    def __init__(self, inst: FmuInstance, blocks: dict[str, list[str]]):
        self.blocks = {name: names for name, names in blocks.items() if names}
        self.read, self.values = inst.real_reader([name for names in self.blocks.values() for name in names])
        bounds = np.cumsum([0] + [len(names) for names in self.blocks.values()]).tolist()
        self._slices = {name: slice(bounds[i], bounds[i + 1]) for i, name in enumerate(self.blocks)}
        self.view = {name: self.values[sl] for name, sl in self._slices.items()}

    def __call__(self) -> dict[str, np.ndarray]:
        self.read()
        return self.split(self.values.copy())

    def split(self, values: np.ndarray) -> dict[str, np.ndarray]:
        """``values`` (as :attr:`values` holds them, e.g. a copy kept) as views per block."""
        return {name: values[sl] for name, sl in self._slices.items()}

    def fresh(self) -> dict[str, np.ndarray]:
        """Read, and return the block views (overwritten by the next read: copy what is kept)."""
        self.read()
        return self.view


class Writer:
    """One vectorised setReal of fixed variables: ``writer(values)``, or, in the hot loop,
    fill ``writer.values`` (views of it) and call ``writer.write()``."""

    def __init__(self, inst: FmuInstance, names: list[str]):
        self.names = names
        self.write, self.values = inst.real_writer(names)

    def __call__(self, values) -> None:
        self.values[:] = values
        self.write()


def _present(inst: FmuInstance, names: list[str]) -> list[str]:
    """``names`` if the FMU has all of them, else none (optional outputs come whole or not)."""
    return names if all(inst.has(name) for name in names) else []


def _accessors(pair: FmuPair) -> dict:
    """The few vectorised reads and writes of a step: after doStep and after setting forces."""
    v, t, n = pair.vehicle, pair.track, pair.n
    vehicle_C, track_C = (p.names for p in pair.patterns) if pair.patterns else ([], [])
    return {
        "veh_step": Reader(v, {"x": wheelset_names("wheelset", n, "x"), "z": wheelset_names("wheelset", n, "z"),
                               "C": vehicle_C}),
        # (the compliance first: vtim's track FMU holds it before z, so that the read is one slice)
        "trk_step": Reader(t, {"C": track_C,
                               "z": wheelset_names("contact", n, "z")}),
        "veh_rec": Reader(v, {"z": wheelset_names("wheelset", n, "z"),
                              "carbody_az": _present(v, ["carbody.az"]), "carbody_z": _present(v, ["carbody.z"])}),
        "trk_rec": Reader(t, {"z": wheelset_names("contact", n, "z"),
                              **{f: _present(t, wheelset_names("contact", n, f)) for f in ("vz", "az", "slab_z", "csl_z")}}),
        "veh_f": Writer(v, wheelset_names("wheelset", n, "force")),
        **({} if not t.has("contact[1].x") else {  # (a track with contact takes the wheelsets' outputs instead)
            "trk_x": Writer(t, wheelset_names("contact", pair.n_track, "x")),
            "trk_f": Writer(t, wheelset_names("contact", n, "force")),
            "trk_fx": Writer(t, wheelset_names("contact", n, "force") + wheelset_names("contact", pair.n_track, "x"))}),
    }


NEWTON_HINT = ("likely causes: a parameter in the wrong unit (SI: pad_stiffness in N/m, 6e7, not 60 kN/mm), "
               "dt_s too large for the contact stiffness (try half), or an explicit run.coupling that diverged "
               "(jacobi, gauss-seidel: use auto)")
"""Appended to a contact Newton failure: what usually causes one."""


# -- stepping -------------------------------------------------------------------------------------
class Coupler:
    """Drives one coupled run step by step with the scheme named (:mod:`orchestrator.coupling.schemes`);
    holds what every scheme shares: the forces, the static offset, the irregularity under the
    wheels; :meth:`record` reads what results keep."""

    def __init__(self, scheme: str, hertz: Hertz, irregularity, dt: float, *, pair: FmuPair | None = None,
                 cores=None, extrapolate: bool = False, tol: float = 1e-9, max_iter: int = 30,
                 irregularity_speed: float = 0.0):
        from fmu_track.contact import contact_kernels, contact_work

        self.kernels = contact_kernels()  # the contact Newton's path, resolved once ($VTIM_KERNELS)
        self.scheme, self.hertz, self.irregularity, self.dt = scheme, hertz, irregularity, dt
        self.pair, self.cores = pair, cores
        self.extrapolate, self.tol, self.max_iter = extrapolate, tol, max_iter
        # Fixed-point excitation (FPE): the vehicle stands, the irregularity moves under it.
        self.irregularity_speed = irregularity_speed
        self.t_end = 0.0
        self._scheme = scheme_class(scheme)(self)
        loads, x0, rail0, wheel0 = self._scheme.start()
        self.n = len(loads)
        self.contact_work = contact_work(self.n)
        self.static_loads = loads
        self.force = loads.copy()
        self.force_before = loads.copy()
        # Wheel heights are measured from static equilibrium: this offset puts the wheels on
        # the rail with the static compression δ₀ at t = 0 (MODEL.md §5).
        self.offset = hertz.compression(loads) + rail0 + self.r(x0) - wheel0
        self.total_iterations = 0
        self.steps_done = 0  # steps made (k + 1 of the last one): where a failed run stopped
        self.recording = True  # whether the step being made will be recorded
        self._nan = np.full(self.n, np.nan)  # what results hold for outputs an FMU lacks
        self._nan.flags.writeable = False

    def r(self, x, t_end=None):
        """Rail irregularity under wheel positions ``x`` at the end of the current step (or at
        times ``t_end``, broadcast against x)."""
        if self.irregularity_speed:
            x = x + self.irregularity_speed * (self.t_end if t_end is None else t_end)
        return self.irregularity.at(x)

    def gap(self, wheel_z, rail_z, r):
        """Hertz compression δ = z_wheel + offset − z_rail − r."""
        return wheel_z + self.offset - rail_z - r

    @property
    def checkpointable(self) -> bool:
        """Whether a checkpoint can be written (the scheme's state can be taken)."""
        return self._scheme.checkpointable

    def extrapolated_force(self) -> np.ndarray:
        """The forces extrapolated linearly from the last two steps, at least 0: where the
        contact Newton starts (one iteration fewer than from the last forces), and the
        explicit schemes' held force with ``extrapolate``."""
        start = 2.0 * self.force - self.force_before
        np.maximum(start, 0.0, out=start)
        return start

    def solve(self, gap: np.ndarray, coupling: np.ndarray) -> tuple[np.ndarray, int]:
        """(end-of-step forces, Newton iterations) for the gap δ at the current forces and
        the coupling ∂δ/∂F (:func:`~fmu_track.contact.solve_contact`, from the
        extrapolated forces)."""
        return solve_contact(self.hertz, gap, coupling, self.force, self.tol, self.max_iter,
                             self.extrapolated_force(), self.kernels, self.contact_work)

    def contact(self, wheel_z, rail_z, r, wheel_C, rail_C) -> tuple[np.ndarray, int]:
        """(end-of-step forces, Newton iterations) from the wheel and rail heights at the
        current forces, the irregularity and the two compliances: :meth:`solve` of the gap
        :meth:`gap` and the coupling C_wheel − C_rail, in one compiled call where built
        (:func:`~fmu_track.contact.contact_step`, the same numbers). The compliances are
        n × n, or banded n × (2b + 1) (:func:`~fmu_track.contact.dense_from_band`)."""
        if self.kernels == "compiled":
            return contact_step(self.hertz, wheel_z, self.offset, rail_z, r, wheel_C, rail_C, self.force,
                                self.force_before, self.tol, self.max_iter, self.contact_work)
        return self.solve(self.gap(wheel_z, rail_z, r), dense_from_band(wheel_C - rail_C))

    def held_force(self) -> np.ndarray:
        """The force the explicit schemes hold over a step."""
        return self.extrapolated_force() if self.extrapolate else self.force

    def step(self, k: int, record: bool = True, make=None) -> StepData | None:
        """Advance from t_k = k·Δt to t_{k+1}; return what the results need if ``record``.
        ``make(t)``: what makes the step instead of the scheme's :meth:`~Scheme.step` (the
        compiled feedthrough loop finishing a step it began)."""
        t = k * self.dt
        self.t_end = (k + 1) * self.dt
        self.recording = record
        try:
            x, r, iterations = (make or self._scheme.step)(t)
            self.total_iterations += iterations
            self.steps_done = k + 1
            return self.record(x, r, iterations) if record else None
        except Exception as exc:  # FMU errors, Newton failures: say where the run stopped
            raise self.failure(k, exc) from exc

    def failure(self, k: int, exc: Exception) -> CouplingError:
        """The error of step k + 1 failing with ``exc``: where the run stopped, and why."""
        hint = f"; {NEWTON_HINT}" if isinstance(exc, ContactNotConverged) else ""
        return CouplingError(f"step {k + 1} (t = {k * self.dt + self.dt:.6g} s): {exc}{hint}")

    def advance(self, k: int, count: int, record, sink) -> None:
        """Steps k … k + count − 1 (from t_k to t_{k+count}); what the results need of those
        where ``record`` (count booleans) given to ``sink`` as each is made (so a failure
        later keeps them). The same as :meth:`step` count times (monolithic: in compiled
        calls, orchestrator/coupling/monolithic.py)."""
        self._scheme.advance(k, count, np.asarray(record, dtype=bool), sink)

    def record(self, x: np.ndarray, r: np.ndarray, iterations: int, force: np.ndarray | None = None,
               outputs: tuple | None = None) -> StepData:
        """What the results keep of the step just made (read after the forces were set), or of
        an earlier one of ``force`` (the scheme's outputs, or ``outputs`` as
        :meth:`~Scheme.outputs` gives them, and ``t_end`` set for it)."""
        nan = self._nan
        wheel_z, rail, car_az, car_z = outputs or self._scheme.outputs()
        return StepData(self.t_end, x, self.force if force is None else force, wheel_z, rail["z"], rail.get("vz", nan),
                        rail.get("az", nan), rail.get("slab_z", nan), rail.get("csl_z", nan), r, car_az, car_z,
                        iterations)


def make_in_process_slave(cls, parameters: dict, build_options: dict | None = None):
    """Instantiate a slave class in process and set ``parameters`` through its FMI setters."""
    slave = cls(instance_name="monolithic", **(build_options or {}))
    by_name = {var.name: var for var in slave.vars.values()}
    for name, value in parameters.items():
        if name not in by_name:
            raise InterfaceError(f"{cls.__name__} has no parameter {name!r}")
        by_name[name].setter(value)
    return slave, by_name

