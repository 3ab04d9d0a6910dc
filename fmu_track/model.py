"""The slab track on a moving window: cyclic calculation method (paper §3, Fig. 3).

:class:`SlabTrack` holds a window of track that starts at a slab joint at ``x0`` (track
coordinates) and is N + 2L + (contact span) + one slab pitch long. Whenever the rearmost
contact is more than L + N past ``x0`` the window moves ahead by N: DOFs that leave at the
rear are dropped, DOFs entering at the front start at rest, all others keep their state
(:meth:`SlabTrack._shift`). Since N is a whole number of slab pitches, M, C, K and the stepper's
factorisation are the same before and after every shift, so they are built once and memory
does not grow with the distance run.

A step is split for implicit coupling (MODEL.md §5, "direct feedthrough"): :meth:`predict`
computes the free response u_free for zero contact force at the end of the step; the
displacement for end-of-step forces F is u_free + Σ F_j g_j with g_j = K_eff⁻¹ S_jᵀ (S_j the
shape-function row of contact j); :meth:`commit` accepts the step for given F. The g_j come
from the rows of K_eff⁻¹ for all rail DOFs, precomputed once over their numerical support (a
few hundred doubles each, :class:`fmu_track.kernels.GainRows`).
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from . import kernels as _kernels
from .assembly import NO_DOF, TrackMesh, absorbing_damping, assemble
from .elements import hermite_at, hermite_coefficients, hermite_slope
from .newmark import BandedSolver, GeneralizedAlphaStepper, NewmarkStepper, same_step
from .parameters import MeshParams, ParameterError, TrackParams, WindowParams


FULL_STEP_EVERY = 1000
"""Newmark steps from equilibrium between two full steps (:meth:`SlabTrack.commit`)."""


class ContactOutsideWindow(ValueError):
    """A contact point lies outside the current track window."""


@dataclass(slots=True)
class ContactGeometry:
    """Where the contacts act: element, rail DOFs and shape-function values per contact."""

    x: np.ndarray  # (n,) track coordinates
    element: np.ndarray  # (n,) element index in the window
    rows: np.ndarray  # (n, 4) indices into the rail-DOF list
    dofs: np.ndarray  # (n, 4) global rail DOFs
    N: np.ndarray  # (n, 4) Hermite shape functions at the contacts
    slab_dofs: np.ndarray  # (n, 4)
    csl_dofs: np.ndarray  # (n, 4)


@dataclass(slots=True)
class ContactGains:
    """The K_eff⁻¹ entries that contacts in a given set of elements need (MODEL.md §5).

    Built when a contact enters another element (every ~30 steps at 350 km/h), not per step.
    """

    elements: bytes  # the element indices they belong to
    rows: np.ndarray  # (n·4, n_dof): K_eff⁻¹ rows of the contacts' rail DOFs, g = rowsᵀ (F N)
    rail: np.ndarray  # (n, 4, n, 4): K_eff⁻¹ between those rail DOFs, [j, p, k, q]
    state_index: np.ndarray  # (3, n, 4): where u, v, a of those DOFs sit in the state Y
    layer_dofs: np.ndarray  # (2, n, 4): slab and CSL DOFs of the contacts' elements


def window_elements(track: TrackParams, mesh: MeshParams, window: WindowParams, span: float) -> int:
    """Elements in the window: N + 2L + span + one pitch of alignment slack, or the fixed length."""
    if window.cyclic:
        length = window.cycle_length + 2 * window.buffer_length + span + track.slab_pitch
    else:
        length = window.fixed_track_length
    return max(1, math.ceil(length / mesh.element_length - 1e-9))


class SlabTrack:
    """The slab-track model: static solve, Newmark stepping, CCM window, contact outputs."""

    def __init__(
        self,
        contact_x,
        track: TrackParams = TrackParams(),
        mesh: MeshParams = MeshParams(),
        window: WindowParams = WindowParams(),
        kernels: str | None = None,
        reach: int | None = None,
    ):
        """``kernels``: ``compiled``, ``numpy`` or ``auto`` (None: ``$VTIM_KERNELS``), see
        :mod:`fmu_track.kernels`; the path taken is ``self.kernels``. ``reach``: the
        compliance entries kept, |j − k| ≤ reach (None: all; the others are zero, and the
        rail response uses only those kept: docs/model.md "Sparse compliance")."""
        self.kernels = _kernels.choose(kernels)
        contact_x = _finite_array("contact x", contact_x)
        mesh.check_against(track)
        window.check_against(track)
        self.track, self.mesh, self.window = track, mesh, window
        span = float(np.max(contact_x) - np.min(contact_x))
        self.fem: TrackMesh = assemble(track, mesh, window_elements(track, mesh, window, span))
        if window.absorbing_length > 0 and window.absorbing_damping > 0:
            rail_mass = 2 * track.rail_mass  # two rails as one
            scale = {"slab": track.slab_mass / rail_mass, "csl": track.csl_mass / rail_mass} if window.absorbing_by_mass else None
            extra = absorbing_damping(self.fem, window.absorbing_length, window.absorbing_damping, scale)
            self.fem = dataclasses.replace(self.fem, C=(self.fem.C + extra).tocsr())
        pitch = track.slab_pitch
        self.x0 = math.floor((np.min(contact_x) - window.buffer_length) / pitch + 1e-9) * pitch
        if not window.cyclic and np.max(contact_x) > self.x0 + self.fem.length:
            raise ParameterError(
                f"fixed_track_length = {window.fixed_track_length!r} is not allowed: the window "
                f"[{self.x0}, {self.x0 + self.fem.length}] m must hold every contact (up to x = {np.max(contact_x)} m)"
            )
        self.rail_dofs = self.fem.rail.ravel()
        rail_row = np.full(self.fem.n_dof, NO_DOF)
        rail_row[self.rail_dofs] = np.arange(self.rail_dofs.size)
        elements = np.arange(self.fem.n_elements)
        self._layered = not track.rigid_slab
        layers = ("rail", "slab", "csl") if self._layered else ("rail", "rail", "rail")
        rail = self.fem.element_dofs("rail", elements)
        # One row per element: rail-DOF rows of K_eff⁻¹, then rail, slab and CSL DOFs.
        self._elem_table = np.hstack([rail_row[rail]] + [self.fem.element_dofs(l, elements) for l in layers])
        self._shift_source = self._shift_map() if window.cyclic else None
        self._per_element = 1.0 / mesh.element_length
        self._shape_coefficients = hermite_coefficients(mesh.element_length)
        n = self.fem.n_dof
        self.Y = np.zeros(3 * n)  # the state [u, v, a]: one buffer, written in place (the compiled step holds it)
        self.t = 0.0
        self.shifts = 0
        self._stepper: NewmarkStepper | GeneralizedAlphaStepper | None = None
        self._gain_rows: _kernels.GainRows | None = None
        self._gains: ContactGains | None = None
        self._increment = (None, None, None)  # (forces as bytes, end-of-step increment d, its load part)
        self._load_response = None  # K_eff⁻¹ f of the committed state's forces while in equilibrium
        self._steps_in_equilibrium = 0
        self._static_solver: BandedSolver | None = None
        self._track: _kernels.CompiledTrack | None = None  # the compiled step, built with the stepper
        self._m = contact_x.size
        if reach is not None and (isinstance(reach, bool) or not isinstance(reach, int) or reach < 0):
            raise ParameterError(f"compliance_reach = {reach!r} is not allowed; a whole number >= 0 is required")
        self.reach = self._m - 1 if reach is None else min(reach, self._m - 1)
        j = np.arange(self._m)
        self._band = np.abs(j[:, None] - j[None, :]) <= self.reach  # the compliance entries kept
        self._geo = self.locate(contact_x)
        self._compliance = np.zeros((self._m, self._m))
        # The committed contact forces and where they act (generalised-α needs f_n); on the
        # compiled path the step keeps them (prev_F, prev_x) once it exists
        self._forces, self._forces_at = np.zeros(contact_x.size), self._geo
        self._pending = None

    # Views of the state Y = [u, v, a]: displacements, velocities, accelerations.
    u = property(lambda self: self.Y[: self.n_dof])
    v = property(lambda self: self.Y[self.n_dof: 2 * self.n_dof])
    a = property(lambda self: self.Y[2 * self.n_dof:])

    def energy(self) -> float:
        """Kinetic plus strain energy of the window, ½u̇ᵀMu̇ + ½uᵀKu (J), of the committed state."""
        M, K = self.fem.M, self.fem.K
        return float(0.5 * self.v @ (M @ self.v) + 0.5 * self.u @ (K @ self.u))

    # -- geometry ----------------------------------------------------------------------------
    @property
    def n_dof(self) -> int:
        return self.fem.n_dof

    @property
    def window_range(self) -> tuple[float, float]:
        return self.x0, self.x0 + self.fem.length

    def locate(self, x) -> ContactGeometry:
        """Elements and shape functions at track positions ``x`` (must lie in the window)."""
        x = _finite_array("contact x", x)
        lo, hi = self.window_range
        if x.min() < lo or x.max() > hi:
            j = int(np.flatnonzero((x < lo) | (x > hi))[0])
            raise ContactOutsideWindow(
                f"contact[{j + 1}].x = {float(x[j])} m is outside the track window [{lo}, {hi}] m "
                "(contacts may only move forward, and by less than the buffer per step)"
            )
        return self._geometry(x)

    def _geometry(self, x: np.ndarray) -> ContactGeometry:
        """:meth:`locate` for positions already checked."""
        scaled = (x - self.x0) * self._per_element  # position in element lengths
        e = scaled.astype(np.intp)
        np.minimum(e, self.fem.n_elements - 1, out=e)
        N = hermite_at(scaled - e, self._shape_coefficients)
        t = self._elem_table[e]
        # (a copy of x: an FMU passes its input array, which the master overwrites before the next step)
        return ContactGeometry(x.copy(), e, t[:, 0:4], t[:, 4:8], N, t[:, 8:12], t[:, 12:16])

    def _shift_map(self) -> np.ndarray:
        """Source index in [u, v, a, 0] of every state entry after a shift by N (the trailing
        zero where a DOF enters at rest)."""
        shift_nodes = round(self.window.cycle_length / self.mesh.element_length)
        kinds = self.fem.node_kinds()
        where = {kind: dof for dof, kind in enumerate(kinds)}
        n = self.fem.n_dof
        src = np.array([where.get((node + shift_nodes, name), -1) for node, name in kinds])
        stacked = np.concatenate([np.where(src >= 0, src + block * n, 3 * n) for block in range(3)])
        return stacked

    @property
    def geometry(self) -> ContactGeometry:
        """Where the contacts are: those of the pending step, else of the last one."""
        if self._geo is None:  # the compiled step located them
            self._geo = self._geometry(self._track.x.copy())
        return self._geo

    @property
    def compliance(self) -> np.ndarray:
        """∂z_j/∂F_k (m/N) of the rail under the contacts for the pending step."""
        return self._track.compliance.copy() if self._track is not None else self._compliance

    def write_compliance(self, out: np.ndarray) -> None:
        """:attr:`compliance` flattened into ``out`` (contacts², an FMU's output table), no copy between."""
        out[:] = (self._track.compliance if self._track is not None else self._compliance).ravel()

    def _shift(self) -> None:
        self.Y[:] = np.append(self.Y, 0.0)[self._shift_source]
        self.x0 += self.window.cycle_length
        if self._track is not None:
            self._track.struct.x0 = self.x0
        self.shifts += 1
        self._load_response = None  # the shifted state is not in equilibrium at the window ends

    @property
    def shift_limit(self) -> float:
        """How far past the window's start the rearmost contact shifts the window, L + N (inf
        for a fixed window)."""
        w = self.window
        return w.buffer_length + w.cycle_length - 1e-9 if w.cyclic else math.inf

    def _plan_window(self, x: np.ndarray) -> bool:
        """Whether this step shifts the window by N (the rearmost contact is L + N past its
        start); refuses, without changing anything, positions the step cannot take: outside
        the window as it will be, or so far ahead that more than one shift would be due."""
        w = self.window
        values = x.tolist()
        x_min, x_max = min(values), max(values)
        limit = self.shift_limit
        shift = x_min - self.x0 >= limit
        lo = self.x0 + (w.cycle_length if shift else 0.0)
        hi = lo + self.fem.length
        if x_min < lo or x_max > hi or x_min - lo >= limit:
            j = int(np.argmin(x)) if x_min < lo else int(np.argmax(x))
            raise ContactOutsideWindow(
                f"contact[{j + 1}].x = {float(x[j])} m is outside the track window [{lo}, {hi}] m "
                "(contacts may only move forward, and by less than one cycle length per step)"
            )
        return shift

    # -- solves ------------------------------------------------------------------------------
    def static(self, forces) -> None:
        """Static equilibrium K u = Σ F_j S_jᵀ under contact ``forces`` at the current contacts."""
        forces = _finite_array("contact force", forces, self._m)
        if self._static_solver is None:
            self._static_solver = BandedSolver(self.fem.K)
        f = np.zeros(self.n_dof)
        geo = self.geometry
        np.add.at(f, geo.dofs, forces[:, None] * geo.N)
        self.Y[:] = np.concatenate([self._static_solver.solve(f), np.zeros(2 * self.n_dof)])
        self._set_committed_load(forces, geo)
        self._pending = None
        self._load_response = None

    def _set_committed_load(self, forces: np.ndarray, geo: ContactGeometry) -> None:
        self._forces, self._forces_at = forces.copy(), geo
        if self._track is not None:
            self._track.prev_F[:], self._track.prev_x[:] = forces, geo.x

    def _committed_load(self) -> tuple[np.ndarray, np.ndarray]:
        """(forces, their positions) of the committed state."""
        if self._track is not None:
            return self._track.prev_F.copy(), self._track.prev_x.copy()
        return self._forces.copy(), self._forces_at.x.copy()

    def stepper(self, dt: float) -> NewmarkStepper | GeneralizedAlphaStepper:
        """The stepper for ``dt`` (Newmark, or generalised-α when ``mesh.rho_infinity`` < 1),
        with K_eff⁻¹ rows of the rail DOFs (built once per step size; a size within 1e-9 of
        the last one reuses it, see :func:`same_step`)."""
        if self._stepper is None or not same_step(dt, self._stepper.dt):
            M, C, K = self.fem.M, self.fem.C, self.fem.K
            self._stepper = (NewmarkStepper(M, C, K, dt, self.kernels) if self.mesh.newmark
                             else GeneralizedAlphaStepper(M, C, K, dt, self.mesh.rho_infinity, self.kernels))
            self._load_response = None
            self._gain_rows = _kernels.GainRows.solve(self._stepper.solver, self.rail_dofs, self.n_dof)
            self._gains = None
            if self._stepper.compiled is not None:
                forces, at = self._committed_load()
                self._track = _kernels.CompiledTrack(self._stepper.compiled, self._stepper, self._m, self.Y,
                                                     self._elem_table, self._gain_rows, self._shape_coefficients,
                                                     self._per_element, self.x0, self.reach)
                self._track.prev_F[:], self._track.prev_x[:] = forces, at
                self._plain_window = (self.shift_limit, self.fem.length)  # CompiledTrack.step's bounds
        return self._stepper

    def _contact_gains(self, geo: ContactGeometry) -> ContactGains:
        """:class:`ContactGains` of the contacts' elements (rebuilt only when those change)."""
        key = geo.element.tobytes()
        if self._gains is None or self._gains.elements != key:
            n, nd = geo.x.size, self.n_dof
            rows = self._gain_rows.dense(geo.rows.ravel())
            rail = rows[:, geo.dofs.ravel()].reshape(n, 4, n, 4).transpose(2, 3, 0, 1)
            self._gains = ContactGains(key, rows, np.ascontiguousarray(rail),
                                       np.stack([geo.dofs, geo.dofs + nd, geo.dofs + 2 * nd]),
                                       np.stack([geo.slab_dofs, geo.csl_dofs]))
        return self._gains

    def predict(self, x, dt: float) -> None:
        """Free response over one step of ``dt`` with the contacts at ``x`` at the end of it.

        Afterwards ``compliance[j, k]`` = ∂z_j/∂F_k (m/N) for the rail under the contacts.
        """
        x = _finite_array("contact x", x, self._m)
        self._predict(x, self._plan_window(x), dt)

    def commit_and_predict(self, forces, x, dt: float, compliance: np.ndarray | None = None) -> None:
        """:meth:`commit` the pending step with ``forces``, then :meth:`predict` the next one
        to ``x``, refusing bad input before anything changes (a discarded FMU step must leave
        the state as it was). ``compliance`` (contacts², an FMU's output table): written with
        the new step's :attr:`compliance`.

        A track FMU's every step: on the compiled path, with ``forces`` and ``x`` float arrays
        (contiguous, of the contacts) and neither a window shift nor a new step size due, one
        compiled call (``CompiledTrack.step``) does it all."""
        track = self._track
        fused = (compliance is not None and track is not None and self._pending is True and dt == self._stepper.dt
                 and getattr(forces, "dtype", None) is _FLOAT and getattr(x, "dtype", None) is _FLOAT)
        from_equilibrium = (self._steps_in_equilibrium + 1) % FULL_STEP_EVERY != 0  # (what _committed will decide)
        if fused and track.step(forces, x, *self._plain_window, from_equilibrium, compliance):
            self._committed(track.load_response)
            self._pending, self._geo, self._increment = True, None, (None, None, None)  # (as _predict)
            return
        x = _finite_array("contact x", x, self._m)
        shift = self._plan_window(x)  # the window origin does not change in a commit
        self.commit(forces)
        self._predict(x, shift, dt)
        if compliance is not None:
            self.write_compliance(compliance)

    def _predict(self, x: np.ndarray, shift: bool, dt: float) -> None:
        """:meth:`predict` for positions already checked, ``shift`` from :meth:`_plan_window`."""
        stepper = self.stepper(dt)
        if shift:
            self._shift()
        track = self._track
        if track is not None:  # the compiled step: geometry, free increment and response in one call
            track.struct.use_equilibrium = self._load_response is not None
            track.predict(x)
            self._geo = None
            self._pending = True
            self._increment = (None, None, None)
            return
        geo = self._geometry(x)
        gains = self._contact_gains(geo)
        if self.mesh.newmark:
            d_free = stepper.free_increment(self.Y, self._load_response)
        else:  # the load f_n at the start of the step: committed forces where they acted
            if shift:
                self._forces_at = self._geometry(self._forces_at.x)
            start = self._forces_at
            d_free = stepper.free_increment(self.Y, start.dofs, self._forces[:, None] * start.N)
        N = geo.N
        # Free rail z, vz, az at the contacts from N·(u₀, v₀, a₀, d) by the scheme's update
        # (Newmark: v₁ = (2/Δt) d − v₀, a₁ = (4/Δt²) d − (4/Δt) v₀ − a₀), and ∂z_j/∂F_k = N_j·K_eff⁻¹·N_k.
        at = np.einsum("jp,ijp->ij", N, np.concatenate([self.Y.take(gains.state_index), d_free.take(geo.dofs)[None]]))
        free = stepper.free_from_contacts.dot(at)  # (ndarray.dot: half the call cost of @ on arrays this small)
        self._compliance = np.einsum("jp,jpkq,kq->jk", N, gains.rail, N)
        if self.reach < self._m - 1:
            self._compliance *= self._band
        self._geo = geo
        self._pending = (geo, gains, d_free, free)
        self._increment = (None, None, None)

    def rail_z(self, forces) -> np.ndarray:
        """Rail displacement under the contacts at the end of the pending step for ``forces``."""
        return self.rail_response(forces)[0]

    def rail_response(self, forces, out: np.ndarray | None = None) -> np.ndarray:
        """Rail [z; vz; az] (3 × contacts) under the contacts at the end of the pending step
        for ``forces``: the free response plus the scheme's ∂(u, v, a)/∂d · compliance·F
        ((1, 2/Δt, 4/Δt²) for Newmark). ``out``: a contiguous array of 3 × contacts written in
        place and returned (an FMU's output table)."""
        pending = self._require_pending()
        if self._track is not None:
            return self._track.response(_contiguous(forces, self._m), False, out)
        rail = pending[3] + self._stepper.response_rates * self._compliance.dot(forces)
        if out is None:
            return rail
        out[:] = rail.ravel()
        return out

    def _end_increment(self, forces) -> np.ndarray:
        """d = u₁ − u₀ of the pending step for end-of-step contact ``forces``: the free
        increment plus Σ_j F_j g_j (kept for the last ``forces`` asked for)."""
        forces = np.asarray(forces, dtype=float)
        key = forces.tobytes()
        if self._increment[0] != key:
            self._require_pending()
            if self._track is not None:  # (not on the compiled step's path: for end_state)
                geo, d_free = self.geometry, self._track.d_free
                rows = self._gain_rows.dense(geo.rows.ravel())
            else:
                geo, gains, d_free, _ = self._pending
                rows = gains.rows
            load_response = (forces[:, None] * geo.N).ravel().dot(rows)  # K_eff⁻¹ Σ F_j S_jᵀ
            self._increment = (key, d_free + load_response, load_response)
        return self._increment[1]

    def end_state(self, forces) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(u, v, a) at the end of the predicted step for end-of-step contact ``forces``."""
        Y = self._stepper.advance(self.Y, self._end_increment(forces))
        n = self.n_dof
        return Y[:n], Y[n:2 * n], Y[2 * n:]

    def commit(self, forces) -> None:
        """Accept the predicted step with end-of-step contact ``forces`` (N, downward)."""
        forces = _finite_array("contact force", forces, self._m)
        self._require_pending()
        if self._track is not None:  # the load response, the update and the committed load in one call
            self._track.commit(forces)
            load_response = self._track.load_response
        else:
            self.Y[:] = self._stepper.advance(self.Y, self._end_increment(forces))
            self._forces, self._forces_at = forces.copy(), self._geo
            load_response = self._increment[2]
        self._committed(load_response)

    def _committed(self, load_response: np.ndarray) -> None:
        """What a commit leaves besides the state: the time, no step pending, and whether the
        next step starts from equilibrium."""
        self.t += self._stepper.dt
        self._pending = None
        # The new state is in equilibrium under these forces (see NewmarkStepper); a full
        # step now and then keeps round-off from accumulating in that assumption.
        self._steps_in_equilibrium += 1
        self._load_response = load_response if self._steps_in_equilibrium % FULL_STEP_EVERY else None

    def step(self, x, forces, dt: float) -> None:
        """One monolithic step with prescribed end-of-step ``forces`` at ``x``."""
        self.predict(x, dt)
        self.commit(forces)

    def _require_pending(self):
        if self._pending is None:
            raise RuntimeError("no step is pending: call predict() first")
        return self._pending

    # -- outputs -----------------------------------------------------------------------------
    def contact_response(self, forces=None, layers: bool = True) -> dict[str, np.ndarray]:
        """Rail z, vz, az and (with ``layers``) slab/CSL z at the contacts: after a pending
        step for end-of-step ``forces`` (affine in them, through the compliance), or for the
        committed state when no step is pending."""
        if self._pending is None:
            geo = self.geometry
            out = {name: _dot(geo.N, vec[geo.dofs]) for name, vec in (("z", self.u), ("vz", self.v), ("az", self.a))}
            if self._layered:
                out["slab_z"] = _dot(geo.N, self.u[geo.slab_dofs])
                out["csl_z"] = _dot(geo.N, self.u[geo.csl_dofs])
            return out
        forces = np.asarray(forces, dtype=float)
        if self._track is not None:
            layers = self._layered and layers
            rows = self._track.response(_contiguous(forces, self._m), layers)
            return dict(zip(("z", "vz", "az", "slab_z", "csl_z") if layers else ("z", "vz", "az"), rows))
        rail = self.rail_response(forces)
        out = {"z": rail[0], "vz": rail[1], "az": rail[2]}
        if self._layered and layers:
            dofs = self._pending[1].layer_dofs
            out["slab_z"], out["csl_z"] = np.einsum("jp,ijp->ij", self._geo.N, self.Y.take(dofs) + self._end_increment(forces).take(dofs))
        return out

    RESPONSES = ("z", "vz", "az", "slab_z", "csl_z")  # contact_response's names, in the order write_response writes

    def write_response(self, forces, out: np.ndarray) -> np.ndarray:
        """:meth:`contact_response` for ``forces`` written into ``out`` (5 × contacts, flat, in
        the order of :data:`RESPONSES`; a rigid slab's slab and CSL rows are left as they are)
        and returned: an FMU's output table, in one compiled call on the compiled path."""
        m = self._m
        if self._track is not None and self._pending is not None:
            self._track.response(_contiguous(forces, m), self._layered, out if self._layered else out[:3 * m])
            return out
        response = self.contact_response(forces)
        for i, name in enumerate(self.RESPONSES):
            if name in response:
                out[i * m:(i + 1) * m] = response[name]
        return out

    def rail_profile(self, x) -> dict[str, np.ndarray]:
        """Committed rail displacement, velocity, acceleration and slope at any ``x`` in the window."""
        geo = self.locate(x)
        le = self.mesh.element_length
        local = geo.x - self.x0
        e = np.minimum((local / le).astype(int), self.fem.n_elements - 1)
        slope_N = hermite_slope(local - e * le, le)
        return {
            "z": _dot(geo.N, self.u[geo.dofs]),
            "vz": _dot(geo.N, self.v[geo.dofs]),
            "az": _dot(geo.N, self.a[geo.dofs]),
            "slope": _dot(slope_N, self.u[geo.dofs]),
        }

    # -- state -------------------------------------------------------------------------------
    def get_state(self) -> dict:
        """A copy of the committed state (u, v, a, window origin, time, shift count)."""
        return {"u": self.u.copy(), "v": self.v.copy(), "a": self.a.copy(),
                "x0": self.x0, "t": self.t, "shifts": self.shifts,
                "contact_x": self.geometry.x.copy(),
                **dict(zip(("forces", "forces_x"), self._committed_load())),  # the committed load
                # what the next step takes from the committed forces, so that a restored
                # state steps bit for bit as the original did
                "load_response": None if self._load_response is None else self._load_response.copy(),
                "load_response_dt": self._stepper.dt if self._load_response is not None else None,
                "steps_in_equilibrium": self._steps_in_equilibrium}

    def set_state(self, state: dict) -> None:
        """Restore :meth:`get_state`'s copy; any pending step is dropped."""
        parts = [np.array(state[name], dtype=float) for name in ("u", "v", "a")]
        for name, values in zip(("u", "v", "a"), parts):
            if values.shape != (self.n_dof,):
                raise ValueError(f"state {name} has shape {values.shape}, expected ({self.n_dof},)")
        load_response = state.get("load_response")
        if self._stepper is None or state.get("load_response_dt") != self._stepper.dt:
            load_response = None  # K_eff⁻¹ f for another step size: the next step is a full one
        if load_response is not None:
            load_response = np.array(load_response, dtype=float)
            if load_response.shape != (self.n_dof,):
                raise ValueError(f"state load_response has shape {load_response.shape}, expected ({self.n_dof},)")
        self.x0, self.t, self.shifts = float(state["x0"]), float(state["t"]), int(state["shifts"])
        if self._track is not None:
            self._track.struct.x0 = self.x0
        self._geo = self.locate(state["contact_x"])
        forces = _finite_array("state forces", state.get("forces", np.zeros(self._m)), self._m)
        self._set_committed_load(forces, self.locate(state.get("forces_x", state["contact_x"])))
        self.Y[:] = np.concatenate(parts)
        self._pending = None
        if load_response is not None and self._track is not None:  # the compiled step reads it from its buffer
            self._track.load_response[:] = load_response
            load_response = self._track.load_response
        self._load_response = load_response
        self._steps_in_equilibrium = int(state.get("steps_in_equilibrium", 0))


_FLOAT = np.dtype(float)  # (numpy's own float64 descriptor, which the arrays it makes share)


def _dot(N: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Row-wise Σ_q N_jq values_jq."""
    return np.einsum("jq,jq->j", N, values)


def _contiguous(values: np.ndarray, length: int) -> np.ndarray:
    """``values`` as a contiguous float array (what the compiled step reads), of ``length``."""
    array = np.ascontiguousarray(values, dtype=float)
    if array.shape != (length,):
        raise ValueError(f"contact force must be a 1-D sequence of {length} numbers, got shape {array.shape}")
    return array


def _finite_array(name: str, values, length: int | None = None) -> np.ndarray:
    """``values`` as a contiguous 1-D float array (what the compiled step reads) of ``length``
    finite numbers, or a ValueError naming the first bad entry."""
    array = np.ascontiguousarray(values, dtype=float)
    if array.ndim == 1 and (length is None or array.size == length) and math.isfinite(sum(array.tolist())):
        return array  # the stepping's fast path (a Python sum of a few floats beats numpy's)
    if array.ndim == 0:
        array = np.atleast_1d(array)
    if array.ndim != 1 or (length is not None and array.size != length):
        raise ValueError(f"{name} must be a 1-D sequence of {length or 'n'} numbers, got shape {array.shape}")
    bad = np.flatnonzero(~np.isfinite(array))
    if bad.size:  # (a sum can overflow where every entry is finite)
        raise ValueError(f"{name}[{bad[0] + 1}] = {float(array[bad[0]])} is not allowed: must be finite")
    return array
