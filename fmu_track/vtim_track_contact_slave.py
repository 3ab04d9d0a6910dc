"""FMI 2.0 CS slave of the slab track with the wheel–rail contact inside (INTERFACE.md, "Track
FMU with contact"), for fixed-step masters that solve no algebraic loop (libcosim, SSP tools,
fmpy): connected name to name with a vehicle FMU, car + track run with no master-side code.

Variables: the track parameters of :class:`~fmu_track.vtim_track_slave.VtimTrack` (shared
registration); the contact law's parameters, one per field of the master's ``Hertz``
(``wheel_radius`` in m, and whatever else that law has); ``irregularity_file`` (a record r(x):
``.npz`` with arrays ``x`` and ``r``, or two whitespace-separated columns x, r, all in m; relative
paths are taken in the FMU's resources folder; empty: ``resources/irregularity.npz`` when the FMU
carries one, else a perfect rail), ``irregularity_speed`` (m/s; fixed-point runs: the rail moves
under a standing vehicle, r(x + v·t)), ``speed`` (m/s, the vehicle's speed along the track: the
first step's prediction of the wheels' positions, see below); inputs ``wheelset[i].x``, ``.z``,
``.vz``, ``.static_load`` and, optional, ``.az`` and ``.compliance[k]`` for |i − k| ≤
``compliance_reach`` (a build option, default 3, as the track's outputs: an absent entry is zero,
docs/model.md "Sparse compliance"); outputs ``wheelset[i].force`` and ``contact[i].z``, ``.vz``,
``.az``, ``.irregularity``.

Static start (MODEL.md §5): in initialisation (or at the first step, if the master sets no
inputs before) the track is solved statically under the ``static_load`` inputs and the Hertz
offset is chosen so that the static compression δ₀ carries them; the force outputs are then
the static loads. Contacts whose static load is 0 are spare: they ride with the rearmost
wheelset and carry nothing, so a track built with more contacts runs any shorter vehicle.

A step [t, t+Δt] (docs/model.md, "Track FMU with contact"): a parallel master hands over the
vehicle's outputs at t, computed with the forces it had *before* the ones this FMU output last;
with the vehicle's compliance C_w the FMU corrects them to those forces (Newmark: z, vz, az by
C_w·ΔF times 1, 2/Δt, 4/Δt²). It predicts the wheel at t+Δt as z + vz·Δt + ½az·Δt² + C_w·(F − F_t)
at x + (x − x_before) (constant speed; at the first step, which has no x_before, at
x + ``speed``·Δt), steps its own track implicitly with the end-of-step forces F solved by Newton on
F = Hertz(z_wheel(F) + offset − z_rail(F) − r), and outputs F for the vehicle's next step. Both
compliances keep the entries |i − k| ≤ ``compliance_reach``; where 2·reach + 1 < n they are kept
in band storage and the Newton is the band LU of contact_core.h, so the inputs and the Newton
grow linearly with the wheelsets n.
"""
import dataclasses
import math
from pathlib import Path

import numpy as np
from pythonfmu import Boolean, Fmi2Causality, Fmi2Variability, Integer, Real, String
from pythonfmu.enums import Fmi2Status

from fmu_track import contact as contact_law
from fmu_track.contact import band_dot, band_of, dense_from_band
from fmu_track.model import SlabTrack
from fmu_track.vtim_track_slave import VtimTrack, keep_thread_state

TABLE = ("force", "z", "vz", "az", "irregularity")  # output blocks of n: wheelset[i].force, contact[i].*
WHEEL_INPUTS = ("x", "z", "vz", "az", "static_load")
BUNDLED_IRREGULARITY = "irregularity.npz"
MASTER_ORDERS = ("parallel", "vehicle-first", "track-first")  # how the master steps vehicle and track (master_order)
PER_WHEELSET = ("wheels",)  # Hertz fields fixed by the model (two wheels per wheelset), not parameters


class VtimTrackContact(VtimTrack):
    description = ("Slab track (cyclic calculation method) with Hertz wheel-rail contact, rail irregularity "
                   "and static offset inside, for generic fixed-step FMI masters (Xu, Chen & Zhai 2017)")

    def __init__(self, n_contacts: int = 4, compliance_reach: int = 3, **kwargs):
        super().__init__(n_contacts=n_contacts, compliance_reach=compliance_reach, **kwargs)  # (pythonfmu bakes both)

    def _stales_outputs(self, array, indices):
        return False  # outputs are computed in doStep, not on reads

    def _register_interface(self) -> None:
        n = self.n_contacts
        # the contact law's parameters are its dataclass fields (whatever the master's law has)
        self.contact = {f.name: f.default for f in dataclasses.fields(contact_law.Hertz) if f.name not in PER_WHEELSET}
        for name, default in self.contact.items():
            kind = {bool: Boolean, int: Integer, str: String}.get(type(default), Real)
            self.register_variable(kind(name, causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed,
                                        description="contact law parameter (fmu_track/contact.py, Hertz)",
                                        getter=lambda name=name: self.contact[name],
                                        setter=lambda value, name=name: self._set_fixed(name, value,
                                                                                        self.contact.__setitem__)),
                                   nested=False)
        self.irregularity_file = ""
        self.irregularity_speed = 0.0
        self.master_order = "parallel"
        self.register_variable(String("master_order", causality=Fmi2Causality.parameter,
                                      variability=Fmi2Variability.fixed,
                                      description="how the master steps the two FMUs: parallel (both from the same "
                                                  "values, libcosim), vehicle-first or track-first (sequential, "
                                                  "Gauss-Seidel)", setter=self._fixed_attribute("master_order", str)),
                               nested=False)
        self.register_variable(Real("irregularity_speed", causality=Fmi2Causality.parameter,
                                    variability=Fmi2Variability.fixed,
                                    description="m/s, speed the rail irregularity moves under the wheels "
                                                "(fixed-point runs; 0 otherwise)",
                                    setter=self._fixed_attribute("irregularity_speed")), nested=False)
        self.register_variable(String("irregularity_file", causality=Fmi2Causality.parameter,
                                      variability=Fmi2Variability.fixed,
                                      description="rail irregularity record (.npz x, r or two columns x r, "
                                                  "in m); empty: the one bundled in resources, else none",
                                      setter=self._fixed_attribute("irregularity_file", str)),
                               nested=False)
        self.speed = 0.0
        self.register_variable(Real("speed", causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed,
                                    description="m/s, the vehicle's speed along the track: where the wheels "
                                                "are predicted at the end of the first step (parallel and "
                                                "track-first masters; 0: where they stand)",
                                    setter=self._fixed_attribute("speed")), nested=False)
        for name in WHEEL_INPUTS:
            setattr(self, f"wheel_{name}", np.zeros(n))
        # the vehicle's compliance |i − k| <= reach: band storage n × (2 reach + 1) (entry (i, k) at
        # i·w + k − i + reach) where that is narrower than n, else dense n × n
        reach = self.compliance_reach
        self._width = w = 2 * reach + 1 if 2 * reach + 1 < n else n
        self.wheel_compliance = np.zeros(n * w)
        self._table = np.zeros(len(TABLE) * n)
        for i in range(n):
            wheelset = f"wheelset[{i + 1}]"
            for name in WHEEL_INPUTS:
                self._register_input(f"{wheelset}.{name}", f"wheel_{name}", i)
            for k in range(max(0, i - reach), min(n, i + reach + 1)):
                self._register_input(f"{wheelset}.compliance[{k + 1}]", "wheel_compliance",
                                     i * w + k - i + reach if w < n else i * n + k)
            self._register_output(f"{wheelset}.force", i)
        for b, name in enumerate(TABLE[1:], start=1):
            for i in range(n):
                self._register_output(f"contact[{i + 1}].{name}", b * n + i)
        self._register_reach()
        self.hertz = None
        self._started = False

    # -- outputs: computed in doStep, read as they are -----------------------------------------
    def _outputs(self, level: int = 0) -> np.ndarray:
        return self._table

    def _level_of(self, position: int) -> int:
        return 0

    # -- life cycle ------------------------------------------------------------------------------
    def exit_initialization_mode(self):
        try:
            defaults = {f.name: f.default for f in dataclasses.fields(contact_law.Hertz)}
            self.hertz = contact_law.Hertz(**{name: type(defaults[name])(value) for name, value in self.contact.items()})
            self._parts = self._parameter_sets()
            self._irregularity = self._read_irregularity()
            for name in ("irregularity_speed", "speed"):
                if not math.isfinite(getattr(self, name)):
                    raise ValueError(f"{name} = {getattr(self, name)!r} m/s is not allowed: must be finite")
            problem = self._bad_static_load()
            if problem:
                raise ValueError(problem)
            if self.master_order not in MASTER_ORDERS:
                raise ValueError(f"master_order = {self.master_order!r} is not allowed: choose {', '.join(MASTER_ORDERS)}")
            if np.any(self.wheel_static_load > 0):
                self._start(0.0)
        except (ValueError, OSError) as exc:
            self._error(f"track-with-contact FMU initialisation failed: {exc}")
            raise
        self._phase = "initialised"
        if not self._started:  # the master sets no inputs in initialisation (fmpy's SSP loop): start at the first step
            self.log("no wheelset[i].static_load > 0 set in initialization mode: the static start waits "
                     "for the first step", Fmi2Status.warning)

    def _bad_static_load(self) -> str:
        """What is wrong with the ``wheelset[i].static_load`` inputs ("" if nothing): each must be
        a finite number >= 0 N (0: a spare contact)."""
        loads = self.wheel_static_load
        bad = np.flatnonzero(~(np.isfinite(loads) & (loads >= 0)))
        if not bad.size:
            return ""
        i = int(bad[0])
        return f"wheelset[{i + 1}].static_load = {float(loads[i])!r} N is not allowed: must be a finite number >= 0"

    def _read_irregularity(self):
        """(x, r) of the rail irregularity record, or None for a perfect rail."""
        name = str(self.irregularity_file or "")
        resources = Path(self.resources) if self.resources else None
        if not name:
            bundled = resources / BUNDLED_IRREGULARITY if resources else None
            if bundled is None or not bundled.exists():
                return None
            path = bundled
        else:
            path = Path(name)
            if not path.is_absolute() and resources is not None:
                path = resources / path
            if not path.exists():
                raise ValueError(f"irregularity_file = {name!r} is not allowed: no such file ({path})")
        if path.suffix == ".npz":
            with np.load(path) as data:
                x, r = np.asarray(data["x"], dtype=float), np.asarray(data["r"], dtype=float)
        else:
            table = np.loadtxt(path, ndmin=2)
            if table.shape[1] != 2:
                raise ValueError(f"irregularity_file = {name!r} is not allowed: needs two columns x, r (m)")
            x, r = table[:, 0], table[:, 1]
        if x.size < 2 or not np.all(np.diff(x) > 0) or not np.all(np.isfinite(r)):
            raise ValueError(f"irregularity_file = {name!r} is not allowed: x must increase strictly and r be finite")
        return x, r

    def _r(self, x: np.ndarray, t: float) -> np.ndarray:
        """Rail irregularity under ``x`` at time ``t`` (ValueError outside the record)."""
        if self._irregularity is None:
            return np.zeros_like(x)
        xs, rs = self._irregularity
        where = x + self.irregularity_speed * t
        if where.min() < xs[0] or where.max() > xs[-1]:
            raise ValueError(f"track position x = {where.min() if where.min() < xs[0] else where.max()} m "
                             f"is outside the irregularity record [{xs[0]}, {xs[-1]}] m")
        return np.interp(where, xs, rs)

    def _positions(self) -> np.ndarray:
        """Contact positions: the wheelsets', spare contacts at the rearmost one."""
        x = self.wheel_x.copy()
        x[self._n:] = x[:self._n].min()
        return x

    def _start(self, t: float) -> None:
        """Static start under the static loads (MODEL.md §5): track solved statically, offset
        so that the static compression carries them, forces out = static loads."""
        loads = self.wheel_static_load.copy()
        active = np.flatnonzero(loads > 0)
        self._n = n = int(active.size)
        if not np.array_equal(active, np.arange(n)):
            raise ValueError(f"wheelset[{int(np.flatnonzero(loads <= 0)[0]) + 1}].static_load = 0 before a loaded "
                             "wheelset: connect wheelsets 1..n of the vehicle, spare contacts last")
        x = self._positions()
        self.model = SlabTrack(x, *self._parts, reach=self.compliance_reach)
        self.log(f"track stepping kernels: {self.model.kernels}", Fmi2Status.ok)
        self.model.static(loads)
        rail = self.model.contact_response()
        r = self._r(x, t)
        self._offset = self.hertz.compression(loads[:n]) + rail["z"][:n] + r[:n] - self.wheel_z[:n]
        self.force = loads.copy()
        self.force_before = loads.copy()
        self.x_before = x[:n].copy()
        self._stepped = False  # no step since the static start: no x_before to extrapolate from
        self._kernels = contact_law.contact_kernels()  # once, not per step
        self._contact_work = contact_law.contact_work(n, 2 * self.compliance_reach + 1)
        self._write_table(rail, r)
        self._started = True

    def _write_table(self, rail: dict, r: np.ndarray) -> None:
        n = self.n_contacts
        # track-first: the vehicle steps after this FMU and commits its step [t − Δt, t] with the
        # forces it gets now, so it gets the forces at t (one step late), those of a parallel master
        self._table[:n] = self.force_before if self.master_order == "track-first" else self.force
        for b, name in enumerate(TABLE[1:4], start=1):
            self._table[b * n:(b + 1) * n] = rail[name]
        self._table[4 * n:] = r

    def do_step(self, current_time: float, step_size: float) -> bool:
        keep_thread_state()  # a C++ master's worker thread: keep its Python state between calls
        problem = self._check_step_call(current_time, step_size) or (
            "" if self._started else self._bad_static_load())
        if problem:
            self._error(f"step at t = {current_time} s rejected: {problem}")
            return False
        try:
            if not self._started:
                if not np.any(self.wheel_static_load > 0):
                    # fmpy's SSP loop sets its inputs (zeros at first) only just before doStep
                    self.log(f"step at t = {current_time} s: no wheelset[i].static_load > 0 yet; forces "
                             "stay 0 until the vehicle's outputs arrive", Fmi2Status.warning)
                    return True
                self._start(current_time)
            self._step(current_time, step_size)
        except (ValueError, RuntimeError) as exc:  # bad inputs, contact Newton failure
            self._error(f"step at t = {current_time} s rejected: {exc}")
            return False
        return True

    def _step(self, t: float, dt: float) -> None:
        n, dt2 = self._n, dt * dt
        inputs = np.stack([self.wheel_x[:n], self.wheel_z[:n], self.wheel_vz[:n], self.wheel_az[:n]])
        if not math.isfinite(float(inputs.sum()) + float(self.wheel_compliance.sum())):
            raise ValueError("a wheelset[i] input (x, z, vz, az or compliance[k]) is not finite")
        x, z, vz, az = inputs
        C_w = self._wheel_coupling()
        x_end = np.empty(self.n_contacts)
        if self.master_order == "vehicle-first":  # the vehicle stepped first: its outputs are at t + Δt,
            x_end[:n] = x  # for the forces this FMU output last (F_t)
            wheel_end = z
        else:  # parallel, or track-first (which outputs its forces a step late, so the vehicle sees the same):
            # outputs at t, made with the forces before the last ones: corrected
            change = band_dot(C_w, self.force[:n] - self.force_before[:n])
            z = z + change
            vz = vz + (2.0 / dt) * change
            az = az + (4.0 / dt2) * change
            # constant speed: from the last two positions, or at the first step from the parameter
            x_end[:n] = 2.0 * x - self.x_before if self._stepped else x + self.speed * dt
            wheel_end = z + vz * dt + 0.5 * dt2 * az  # for the forces F_t; + C_w (F − F_t)
        x_end[n:] = x_end[:n].min()
        r = self._r(x_end, t + dt)
        model = self.model
        model.predict(x_end, dt)
        guess = self.force
        gap = wheel_end + self._offset - model.rail_z(guess)[:n] - r[:n]
        coupling = C_w - band_of(model.compliance[:n, :n], self.compliance_reach)
        force_n, _ = contact_law.solve_contact(self.hertz, gap, coupling, guess[:n], kernels=self._kernels,
                                               work=self._contact_work)
        force = np.zeros(self.n_contacts)
        force[:n] = force_n
        model.commit(force)
        self.force_before, self.force = self.force, force
        self.x_before = x
        self._stepped = True
        self._write_table(model.contact_response(), r)

    def _wheel_coupling(self) -> np.ndarray:
        """The vehicle's compliance among the n loaded wheelsets: band storage n × (2 reach + 1)
        where that is narrower than n (:func:`~fmu_track.contact.band_of`), else n × n."""
        n, reach, w = self._n, self.compliance_reach, self._width
        rows = self.wheel_compliance.reshape(self.n_contacts, w)[:n]
        if w == self.n_contacts:  # dense storage
            return rows[:, :n]
        if w < n and n == self.n_contacts:  # the band as stored
            return rows
        # the loaded wheelsets' entries (spare contacts' columns left out), as band or dense
        return band_of(dense_from_band(rows, reach), reach)

    # -- FMU state (rollback masters) ----------------------------------------------------------
    def _get_fmu_state(self):
        state = {name: getattr(self, f"wheel_{name}").copy() for name in WHEEL_INPUTS + ("compliance",)}
        state["started"] = self._started
        state["table"] = self._table.copy()
        if self._started:
            state.update(model=self.model.get_state(), force=self.force.copy(),
                         force_before=self.force_before.copy(), x_before=self.x_before.copy(),
                         offset=self._offset.copy(), n=self._n, stepped=self._stepped)
        return state

    def _set_fmu_state(self, state):
        for name in WHEEL_INPUTS + ("compliance",):
            setattr(self, f"wheel_{name}", np.array(state[name], dtype=float))
        self._table = np.array(state["table"], dtype=float)
        if state["started"] and not self._started:
            raise ValueError("a state saved after the static start cannot be restored before it")
        self._started = bool(state["started"])
        if self._started:
            self.model.set_state(state["model"])
            self.force, self.force_before, self.x_before, self._offset = (
                np.array(state[k], dtype=float) for k in ("force", "force_before", "x_before", "offset"))
            self._n = int(state["n"])
            self._stepped = bool(state["stepped"])
