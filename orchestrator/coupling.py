"""The co-simulation master: vehicle and track coupled through Hertz contact (MODEL.md §4–5).

Schemes (registry :data:`SCHEMES`, chosen by name):

``feedthrough`` (default)
    One doStep per FMU per step. After the steps, the rail and wheel displacements are affine
    in the end-of-step forces through the compliances the FMUs expose; the Hertz system is
    solved by Newton at the communication point and the forces are set after the step.
``rollback``
    For FMUs that can save and restore their state but expose no compliance: each step is
    repeated (restore, set forces, step) until the forces agree, by quasi-Newton with an
    interface compliance estimated once by finite differences.
``jacobi``, ``gauss-seidel``
    Explicit: the force found at t is held over the step (or linearly extrapolated).
``monolithic``
    The same track and vehicle cores in one process, Newton on the contact every step: the
    yardstick for every scheme's coupling error.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .contact import Hertz, solve_contact
from .fmi import FmuInstance

SCHEMES = ("feedthrough", "rollback", "jacobi", "gauss-seidel", "monolithic")


class CouplingError(RuntimeError):
    """A coupled run could not go on; the message says where and why."""


class InterfaceError(ValueError):
    """An FMU lacks what the coupling needs."""


@dataclass
class StepData:
    """What one communication point gives the results writer (arrays per wheelset)."""

    t: float
    x: np.ndarray
    force: np.ndarray
    wheel_z: np.ndarray
    rail_z: np.ndarray
    rail_vz: np.ndarray
    rail_az: np.ndarray
    slab_z: np.ndarray
    csl_z: np.ndarray
    irregularity: np.ndarray
    carbody_az: float
    carbody_z: float
    iterations: int


RECORD_FIELDS = {
    "x": "m", "force": "N", "wheel_z": "m", "rail_z": "m", "rail_vz": "m/s", "rail_az": "m/s²",
    "slab_z": "m", "csl_z": "m", "irregularity": "m",
}


def wheelset_names(prefix: str, n: int, field_: str) -> list[str]:
    return [f"{prefix}[{i + 1}].{field_}" for i in range(n)]


def matrix_names(prefix: str, n: int) -> list[str]:
    return [f"{prefix}[{i + 1}].compliance[{k + 1}]" for i in range(n) for k in range(n)]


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
        need[vehicle] += matrix_names("wheelset", n)
        need[track] += matrix_names("contact", n)
    for inst, names in need.items():
        missing = [name for name in names if not inst.has(name)]
        if missing:
            more = f" and {len(missing) - 3} more" if len(missing) > 3 else ""
            raise InterfaceError(f"{inst.name} FMU {inst.path.name} lacks {', '.join(missing[:3])}{more} (INTERFACE.md)")
    return n, n_track


def open_pair(vehicle_fmu, track_fmu, *, speed: float, x_start: float, feedthrough: bool,
              vehicle_parameters: dict, track_parameters: dict) -> FmuPair:
    """Instantiate both FMUs, check the interface, and make the static start (MODEL.md §5)."""
    vehicle = FmuInstance(vehicle_fmu, "vehicle")
    try:
        track = FmuInstance(track_fmu, "track")
    except Exception:
        vehicle.free()
        raise
    try:
        n, n_track = check_interface(vehicle, track, need_compliance=feedthrough)
        if vehicle.has("direct_feedthrough"):
            vehicle_parameters = {**vehicle_parameters, "direct_feedthrough": feedthrough}
        if track.has("direct_feedthrough"):
            track_parameters = {**track_parameters, "direct_feedthrough": feedthrough}
        vehicle.initialize(speed=speed, x_start=x_start, **vehicle_parameters)
        vehicle.exit_initialization()
        x = vehicle.real_getter(wheelset_names("wheelset", n, "x"))()
        loads = vehicle.real_getter(wheelset_names("wheelset", n, "static_load"))()
        vehicle.real_setter(wheelset_names("wheelset", n, "force"))(loads)
        track.initialize(**track_parameters)
        pad = n_track - n  # spare contacts ride with wheelset 1 and carry nothing
        track.real_setter(wheelset_names("contact", n_track, "x"))(np.concatenate([x, np.full(pad, x[0])]))
        track.real_setter(wheelset_names("contact", n_track, "force"))(np.concatenate([loads, np.zeros(pad)]))
        track.exit_initialization()
        carbody = "carbody.az" if vehicle.has("carbody.az") else None
        pair = FmuPair(vehicle, track, n, n_track, loads, feedthrough, carbody)
        pair.accessors = _accessors(pair)
        return pair
    except Exception:
        vehicle.free()
        track.free()
        raise


class Reader:
    """One vectorised getReal of several named blocks, split into arrays on return."""

    def __init__(self, inst: FmuInstance, blocks: dict[str, list[str]]):
        self.blocks = {name: names for name, names in blocks.items() if names}
        self._get = inst.real_getter([name for names in self.blocks.values() for name in names])
        bounds = np.cumsum([0] + [len(names) for names in self.blocks.values()])
        self._slices = {name: slice(bounds[i], bounds[i + 1]) for i, name in enumerate(self.blocks)}

    def __call__(self) -> dict[str, np.ndarray]:
        values = self._get()
        return {name: values[sl] for name, sl in self._slices.items()}


def _present(inst: FmuInstance, names: list[str]) -> list[str]:
    """``names`` if the FMU has all of them, else none (optional outputs come whole or not)."""
    return names if all(inst.has(name) for name in names) else []


def _accessors(pair: FmuPair) -> dict:
    """The few vectorised reads and writes of a step: after doStep and after setting forces."""
    v, t, n = pair.vehicle, pair.track, pair.n
    compliance = pair.feedthrough
    return {
        "veh_step": Reader(v, {"x": wheelset_names("wheelset", n, "x"), "z": wheelset_names("wheelset", n, "z"),
                               "C": matrix_names("wheelset", n) if compliance else []}),
        "trk_step": Reader(t, {"z": wheelset_names("contact", n, "z"),
                               "C": matrix_names("contact", n) if compliance else []}),
        "veh_rec": Reader(v, {"z": wheelset_names("wheelset", n, "z"),
                              "carbody_az": _present(v, ["carbody.az"]), "carbody_z": _present(v, ["carbody.z"])}),
        "trk_rec": Reader(t, {"z": wheelset_names("contact", n, "z"),
                              **{f: _present(t, wheelset_names("contact", n, f)) for f in ("vz", "az", "slab_z", "csl_z")}}),
        "veh_f": v.real_setter(wheelset_names("wheelset", n, "force")),
        "trk_x": t.real_setter(wheelset_names("contact", n, "x")),
        "trk_f": t.real_setter(wheelset_names("contact", n, "force")),
        "trk_fx": t.real_setter(wheelset_names("contact", n, "force") + wheelset_names("contact", n, "x")),
    }


# -- stepping -------------------------------------------------------------------------------------
class Coupler:
    """Drives one coupled run step by step; each scheme is one ``_step_*`` method, which
    returns (x, r, iterations) at the end of the step; :meth:`record` reads what results keep."""

    def __init__(self, scheme: str, hertz: Hertz, irregularity, dt: float, *, pair: FmuPair | None = None,
                 cores=None, extrapolate: bool = False, tol: float = 1e-9, max_iter: int = 30,
                 irregularity_speed: float = 0.0):
        if scheme not in SCHEMES:
            raise ValueError(f"coupling = {scheme!r} is not allowed: choose one of {', '.join(SCHEMES)}")
        self.scheme, self.hertz, self.irregularity, self.dt = scheme, hertz, irregularity, dt
        self.pair, self.cores = pair, cores
        self.extrapolate, self.tol, self.max_iter = extrapolate, tol, max_iter
        # Fixed-point excitation (FPE): the vehicle stands, the irregularity moves under it.
        self.irregularity_speed = irregularity_speed
        self.t_end = 0.0
        self._step = getattr(self, "_step_" + scheme.replace("-", "_"))
        if scheme == "monolithic":
            vehicle, track = cores
            self.n = vehicle.n_wheelsets
            loads = np.asarray(vehicle.static_loads, dtype=float)
            x0 = vehicle.wheelset_x(0.0)
            track.static(loads)
            rail0 = track.contact_response()["z"]
            wheel0 = vehicle.wheelset_z(loads)
        else:
            self.n = pair.n
            loads = pair.static_loads
            veh, trk = pair.accessors["veh_step"](), pair.accessors["trk_step"]()
            x0, rail0, wheel0 = veh["x"], trk["z"], veh["z"]
        self.static_loads = loads
        self.force = loads.copy()
        self.force_before = loads.copy()
        # Wheel heights are measured from static equilibrium: this offset puts the wheels on
        # the rail with the static compression δ₀ at t = 0 (MODEL.md §5).
        self.offset = hertz.compression(loads) + rail0 + self.r(x0) - wheel0
        self.interface_compliance = None
        self.total_iterations = 0
        self._last = None
        self._recording = True  # whether the step being made will be recorded

    def r(self, x):
        """Rail irregularity under wheel positions ``x`` at the end of the current step."""
        return self.irregularity.at(x + self.irregularity_speed * self.t_end)

    def gap(self, wheel_z, rail_z, r):
        """Hertz compression δ = z_wheel + offset − z_rail − r."""
        return wheel_z + self.offset - rail_z - r

    def step(self, k: int, record: bool = True) -> StepData | None:
        """Advance from t_k = k·Δt to t_{k+1}; return what the results need if ``record``."""
        t = k * self.dt
        self.t_end = (k + 1) * self.dt
        self._recording = record
        try:
            x, r, iterations = self._step(t)
            self.total_iterations += iterations
            return self.record(x, r, iterations) if record else None
        except Exception as exc:  # FMU errors, Newton failures: say where the run stopped
            raise CouplingError(f"step {k + 1} (t = {t + self.dt:.6g} s): {exc}") from exc

    # FMU helpers -----------------------------------------------------------------------------------
    def _do_step(self, inst: FmuInstance, t: float) -> None:
        if not inst.do_step(t, self.dt):
            raise CouplingError(f"{inst.name} rejected the step: {' | '.join(str(r) for r in inst.errors()[-1:])}")

    def _step_both(self, t: float, track_forces: np.ndarray | None = None):
        """Step the vehicle, move the contacts to its wheelsets (and set ``track_forces`` on
        the track in the same call, if given), step the track; return the vehicle's and the
        track's reads after the step."""
        a = self.pair.accessors
        self._do_step(self.pair.vehicle, t)
        veh = a["veh_step"]()
        if track_forces is None:
            a["trk_x"](veh["x"])
        else:
            a["trk_fx"](np.concatenate([track_forces, veh["x"]]))
        self._do_step(self.pair.track, t)
        return veh, a["trk_step"]()

    def _set_forces(self, force: np.ndarray) -> None:
        a = self.pair.accessors
        a["veh_f"](force)
        a["trk_f"](force)

    # feedthrough ----------------------------------------------------------------------------------
    def _step_feedthrough(self, t: float):
        # The last step's end forces reach the track with the new positions, in one FMI call
        # (INTERFACE.md: set after that step, before the next); on a recorded step they were
        # also set at once, so that the outputs recorded include them.
        veh, trk = self._step_both(t, track_forces=self.force)
        n, x = self.n, veh["x"]
        r = self.r(x)
        coupling = veh["C"].reshape(n, n) - trk["C"].reshape(n, n)
        force, iterations = solve_contact(self.hertz, self.gap(veh["z"], trk["z"], r), coupling,
                                          self.force, self.tol, self.max_iter, self._extrapolated_force())
        self.pair.accessors["veh_f"](force)
        if self._recording:
            self.pair.accessors["trk_f"](force)
        self.force_before, self.force = self.force, force
        return x, r, iterations

    def _extrapolated_force(self) -> np.ndarray:
        """The forces extrapolated linearly from the last two steps, at least 0: where the
        contact Newton starts (one iteration fewer than from the last forces), and the
        explicit schemes' held force with ``extrapolate``."""
        start = 2.0 * self.force - self.force_before
        np.maximum(start, 0.0, out=start)
        return start

    # rollback ---------------------------------------------------------------------------------------
    def _advance_fmus(self, t: float, force: np.ndarray):
        """Set end-of-step forces, step both FMUs; return (x, r, gap)."""
        self._set_forces(force)
        veh, trk = self._step_both(t)
        x = veh["x"]
        r = self.r(x)
        return x, r, self.gap(veh["z"], trk["z"], r)

    def _step_rollback(self, t: float):
        pair = self.pair
        saved = (pair.vehicle.get_state(), pair.track.get_state())

        def restore():
            pair.vehicle.set_state(saved[0])
            pair.track.set_state(saved[1])

        force = self._extrapolated_force() if self.extrapolate else self.force.copy()
        try:
            if self.interface_compliance is None:  # ∂gap/∂F by finite differences, once
                _, _, base = self._advance_fmus(t, force)
                columns = []
                for k in range(self.n):
                    restore()
                    dF = 1e-3 * max(float(np.max(self.static_loads)), 1.0)
                    _, _, shifted = self._advance_fmus(t, force + dF * np.eye(self.n)[k])
                    columns.append((shifted - base) / dF)
                self.interface_compliance = np.column_stack(columns)
                restore()
            for iteration in range(1, self.max_iter + 1):
                x, r, gap = self._advance_fmus(t, force)
                residual = force - self.hertz.force(gap)
                if np.max(np.abs(residual)) <= self.tol * max(float(np.max(np.abs(force))), 1.0) * 10:
                    break
                jacobian = np.eye(self.n) - self.hertz.stiffness(gap)[:, None] * self.interface_compliance
                force = force - np.linalg.solve(jacobian, residual)
                restore()
            else:
                raise CouplingError(f"rollback iteration did not converge in {self.max_iter} iterations")
        finally:
            for inst, state in zip((pair.vehicle, pair.track), saved):
                inst.free_state(state)
        self.force_before, self.force = self.force, force
        return x, r, iteration

    # explicit -----------------------------------------------------------------------------------------
    def _held_force(self) -> np.ndarray:
        return self._extrapolated_force() if self.extrapolate else self.force

    def _step_jacobi(self, t: float):
        x, r, gap = self._advance_fmus(t, self._held_force())
        self.force_before, self.force = self.force, self.hertz.force(gap)
        return x, r, 1

    def _step_gauss_seidel(self, t: float):
        a, pair = self.pair.accessors, self.pair
        a["veh_f"](self._held_force())
        self._do_step(pair.vehicle, t)
        veh = a["veh_step"]()
        x = veh["x"]
        r = self.r(x)
        a["trk_x"](x)
        a["trk_f"](self.hertz.force(self.gap(veh["z"], a["trk_step"]()["z"], r)))  # with the new wheels
        self._do_step(pair.track, t)
        self.force_before, self.force = self.force, self.hertz.force(self.gap(veh["z"], a["trk_step"]()["z"], r))
        return x, r, 1

    # monolithic -----------------------------------------------------------------------------------------
    def _step_monolithic(self, t: float):
        vehicle, track = self.cores
        dt = self.dt
        vehicle.predict(dt)
        x = vehicle.wheelset_x(t + dt)
        track.predict(x, dt)
        r = self.r(x)
        guess = self.force
        gap = self.gap(vehicle.wheelset_z(guess), track.rail_z(guess), r)
        force, iterations = solve_contact(self.hertz, gap, vehicle.compliance - track.compliance, guess,
                                          self.tol, self.max_iter, self._extrapolated_force())
        if self._recording:  # read while the step is pending, as the FMUs' outputs are
            self._last = (track.contact_response(force), vehicle.outputs(force), vehicle.wheelset_z(force))
        vehicle.commit(force)
        track.commit(force)
        self.force_before, self.force = self.force, force
        return x, r, iterations

    # results ----------------------------------------------------------------------------------------------
    def record(self, x: np.ndarray, r: np.ndarray, iterations: int) -> StepData:
        """What the results keep of the step just made (read after the forces were set)."""
        nan = np.full(self.n, np.nan)
        if self.scheme == "monolithic":
            rail, car, wheel_z = self._last
            car_az, car_z = car.get("carbody.az", np.nan), car.get("carbody.z", np.nan)
        else:
            veh, rail = self.pair.accessors["veh_rec"](), self.pair.accessors["trk_rec"]()
            wheel_z = veh["z"]
            car_az = float(veh["carbody_az"][0]) if "carbody_az" in veh else np.nan
            car_z = float(veh["carbody_z"][0]) if "carbody_z" in veh else np.nan
        return StepData(self.t_end, x, self.force, wheel_z, rail["z"], rail.get("vz", nan), rail.get("az", nan),
                        rail.get("slab_z", nan), rail.get("csl_z", nan), r, car_az, car_z, iterations)


def make_in_process_slave(cls, parameters: dict, build_options: dict | None = None):
    """Instantiate a slave class in process and set ``parameters`` through its FMI setters."""
    slave = cls(instance_name="monolithic", **(build_options or {}))
    by_name = {var.name: var for var in slave.vars.values()}
    for name, value in parameters.items():
        if name not in by_name:
            raise InterfaceError(f"{cls.__name__} has no parameter {name!r}")
        by_name[name].setter(value)
    return slave, by_name
