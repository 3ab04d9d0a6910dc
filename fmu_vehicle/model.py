"""Vehicle models for the direct-feedthrough coupling: a car, a train of cars, moving loads.

Conventions (MODEL.md §1, §3): SI units; vertical displacements positive **downward**,
measured from the static equilibrium; rotations positive clockwise in a side view with the
vehicle running to the right (+x), i.e. a positive pitch lowers the front end. Wheelsets are
numbered from the front; the front bogie sits at +l_c ahead of the car centre, so wheelset
positions relative to the car centre are +l_c+l_t, +l_c−l_t, −l_c+l_t, −l_c−l_t.

Contact forces F (one per wheelset, compression positive: the rail pushes the wheel up) enter
as the generalised force f = Sᵀ(P₀ − F): at F = P₀ (the static loads) the vehicle stays at rest.

All models implement :class:`VehicleModel`, the step protocol that the FMU slaves and the
master's monolithic reference both call (MODEL.md §5, "Implicit by direct feedthrough"):

    model.predict(dt)              # free response over [t, t+dt] with zero contact force at t+dt
    z = model.wheelset_z(F)        # z(t+dt) for end-of-step forces F: z_free + compliance @ F
    model.commit(F)                # accept the step with F; t += dt

Newmark's state after a step is affine in the end-of-step load, so the gains G = K_eff⁻¹ Sᵀ
(computed once per step size) give every output at t+dt for any F without another solve.
"""
from __future__ import annotations

from typing import Protocol, runtime_checkable

import math
import os

import numpy as np
from scipy.linalg import block_diag

from .newmark import Newmark, same_step
from .parameters import CarParams, Motion, MovingLoadParams, TrainParams

try:  # the compiled step (fmu_vehicle/_kernels.c, built by pip install .); absent where not built
    from . import _kernels
except ImportError:
    _kernels = None


def compiled_affine():
    """_kernels.c's ``affine`` (out = M x + c + s r), or None for the numpy path: where it was not
    built, or with ``VTIM_KERNELS=numpy`` (the variable the track reads, fmu_track/kernels.py)."""
    return _kernels.affine if _kernels is not None and os.environ.get("VTIM_KERNELS") != "numpy" else None


NEGLIGIBLE = 1e-20
"""An operator entry below this part of its row's largest magnitude is dropped (set to zero):
far below a sum's round-off (1.1e-16), as the track's K_eff⁻¹ rows (fmu_track/kernels.py
numerical_support). A train's cars interact only through couplers, so its operators' rows
decay from car to car; without couplers they are zero beyond a car exactly."""


def row_ranges(M: np.ndarray, segments: int = 1) -> np.ndarray:
    """[first, last + 1) of each row's non-zero entries in each of ``segments`` equal blocks of
    columns (rows × segments × 2, intp, columns of M; an empty range where a block is zero):
    what affine.h ``affine_c`` sums over. A state Y = [u; v; a] has 3 blocks."""
    width = M.shape[1] // segments
    out = np.zeros((M.shape[0], segments, 2), dtype=np.intp)
    for g in range(segments):
        nonzero = M[:, g * width:(g + 1) * width] != 0.0
        any_ = nonzero.any(axis=1)
        out[:, g, 0] = np.where(any_, g * width + np.argmax(nonzero, axis=1), g * width)
        out[:, g, 1] = np.where(any_, (g + 1) * width - np.argmax(nonzero[:, ::-1], axis=1), g * width)
    return np.ascontiguousarray(out)


def negligible_dropped(M: np.ndarray) -> np.ndarray:
    """``M`` with the entries below :data:`NEGLIGIBLE` of their row's largest magnitude set to zero."""
    M = np.array(M, dtype=float)
    peak = np.max(np.abs(M), axis=1, keepdims=True)
    M[np.abs(M) <= NEGLIGIBLE * peak] = 0.0
    return M


@runtime_checkable
class VehicleModel(Protocol):
    """The step protocol shared by every vehicle model (see the module docstring).

    ``compliance`` is ∂z_i/∂F_k of the last :meth:`predict` (m/N; negative for a vehicle:
    pushing a wheel up lifts it); zeros when no step is pending (z(t) is then already fixed).
    ``wheelset_z``, ``wheelset_vz``, ``outputs`` and ``output_vector`` do not mutate; without a
    pending step they return the values at the current time ``t``, independent of F.
    ``output_vector(F)`` is ``outputs(F)`` as an array in the order of ``output_names``.
    ``get_state`` returns copies, including the step size of a pending prediction
    (``pending_dt``, or None), which ``set_state`` re-predicts bit-identically.
    ``commit_and_predict(F, t, dt)`` is ``commit(F)``, the clock set to ``t``, then
    ``predict(dt)``: a vehicle FMU's doStep with a step pending.
    """

    n_wheelsets: int
    static_loads: np.ndarray
    compliance: np.ndarray
    output_names: list[str]
    t: float

    def wheelset_x(self, t: float) -> np.ndarray: ...
    def predict(self, dt: float) -> None: ...
    def commit_and_predict(self, F, t: float, dt: float) -> None: ...
    def wheelset_z(self, F) -> np.ndarray: ...
    def wheelset_vz(self, F) -> np.ndarray: ...
    def outputs(self, F) -> dict[str, float]: ...
    def output_vector(self, F) -> np.ndarray: ...
    def commit(self, F) -> None: ...
    def get_state(self) -> dict: ...
    def set_state(self, state: dict) -> None: ...


_FLOAT = np.dtype(float)  # (numpy's own float64 descriptor, which the arrays it makes share)


def force_problem(F, n: int) -> str | None:
    """A message naming the first bad contact force in ``F`` (shape (n,), finite), else None."""
    F = np.asarray(F, dtype=float)
    if F.shape == (n,) and math.isfinite(sum(F.tolist())):
        return None  # the stepping's fast path (a Python sum of a few floats beats numpy's)
    if F.shape != (n,):
        return f"contact forces have shape {F.shape}; ({n},) are required (one per wheelset)"
    bad = np.flatnonzero(~np.isfinite(F))
    if bad.size:
        i = int(bad[0])
        return f"wheelset[{i + 1}].force = {float(F[i])!r} N is not allowed; a finite force is required"
    return None


def _checked_forces(F, n: int) -> np.ndarray:
    F = np.asarray(F, dtype=float)
    if F.shape == (n,) and math.isfinite(sum(F.tolist())):  # the stepping's fast path
        return F
    problem = force_problem(F, n)
    if problem:
        raise ValueError(problem)
    return F


# ---------------------------------------------------------------------------------------------
# Car matrices
# ---------------------------------------------------------------------------------------------
CAR_DOFS = ("Z_c", "beta_c", "Z_t1", "beta_t1", "Z_t2", "beta_t2", "Z_w1", "Z_w2", "Z_w3", "Z_w4")
CAR_WHEELSET_DOFS = (6, 7, 8, 9)


def car_incidence(p: CarParams) -> np.ndarray:
    """Suspension elongations e = B q (6 × 10): secondary 1, 2, then primary 1..4.

    Each row is (lower end) − (upper end) at the suspension's position: a bogie's connection
    to the car body at ±l_c moves by Z_c ± l_c β_c, a wheelset's connection to its bogie at
    ±l_t by Z_t ± l_t β_t.
    """
    lc, lt = p.l_c, p.l_t
    return np.array([
        #  Z_c  β_c  Z_t1 β_t1 Z_t2 β_t2 Z_w1 Z_w2 Z_w3 Z_w4
        [-1.0, -lc, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],  # secondary, front bogie
        [-1.0, +lc, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0],  # secondary, rear bogie
        [0.0, 0.0, -1.0, -lt, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0],  # primary, wheelset 1
        [0.0, 0.0, -1.0, +lt, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0],  # primary, wheelset 2
        [0.0, 0.0, 0.0, 0.0, -1.0, -lt, 0.0, 0.0, 1.0, 0.0],  # primary, wheelset 3
        [0.0, 0.0, 0.0, 0.0, -1.0, +lt, 0.0, 0.0, 0.0, 1.0],  # primary, wheelset 4
    ])


def car_matrices(p: CarParams) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """M, C, K (10 × 10) of one car: M diagonal, C = Bᵀ diag(c) B, K = Bᵀ diag(k) B."""
    B = car_incidence(p)
    k = np.array([p.k_s, p.k_s, p.k_p, p.k_p, p.k_p, p.k_p])
    c = np.array([p.c_s, p.c_s, p.c_p, p.c_p, p.c_p, p.c_p])
    M = np.diag([p.M_c, p.J_c, p.M_t, p.J_t, p.M_t, p.J_t, p.M_w, p.M_w, p.M_w, p.M_w])
    return M, B.T @ (c[:, None] * B), B.T @ (k[:, None] * B)


# ---------------------------------------------------------------------------------------------
# Linear vehicles (car, train)
# ---------------------------------------------------------------------------------------------
class LinearVehicle:
    """A linear multibody vehicle stepped by Newmark; the base of :class:`Car` and :class:`Train`.

    ``S`` (n_wheelsets × n_dof) selects the wheelset DOFs; ``named_dofs`` lists the
    model-specific outputs as (name, kind, dof) with kind "u" (displacement), "v" or "a".
    The state is Y = [u; v; a]. Per step size the Newmark step is precomputed as the affine map
    Y₁ = A Y + B f₁ (:meth:`Newmark.propagator`, from the one factorisation of K_eff), with
    f₁ = Sᵀ(P₀ − F): the free response is Y_free = A Y + B Sᵀ P₀ and Y₁ = Y_free + D F with
    D = −B Sᵀ (whose displacement rows are −G = −K_eff⁻¹ Sᵀ). Every output is an entry of
    Y or known beforehand, so outputs(F) = base + (Q D) F with a selection matrix Q.
    """

    def __init__(self, M, C, K, S, static_loads, offsets, motion: Motion, named_dofs, reach: int | None = None):
        self._newmark = Newmark(M, C, K)
        self.S = np.ascontiguousarray(S, dtype=float)
        self.n_wheelsets, self.n_dof = self.S.shape
        self.reach = self.n_wheelsets - 1 if reach is None else min(int(reach), self.n_wheelsets - 1)
        self._no_offset = np.zeros(self.n_wheelsets)
        self.static_loads = np.asarray(static_loads, dtype=float)
        self.offsets = np.asarray(offsets, dtype=float)
        self.speed, self.x_start = motion.speed, motion.x_start
        self._f_static = self.S.T @ self.static_loads
        self._build_output_map(named_dofs)
        self.t = 0.0
        self.Y = np.zeros(3 * self.n_dof)
        self._affine = compiled_affine()
        self._step = _kernels.vehicle_step if self._affine is not None else None  # commit_and_predict in one call
        self._force_shape = (self.n_wheelsets,)
        self._ranges = {"Q": row_ranges(self._Q), "S": row_ranges(self.S)}  # (the step's: _operators)
        self._pending = None  # (dt, Y_free, output base vector, step operators) of a predicted step
        self._ops: dict[float, dict] = {}

    @property
    def u(self) -> np.ndarray:
        return self.Y[: self.n_dof]

    def energy(self) -> float:
        """Kinetic plus suspension strain energy about static equilibrium, ½u̇ᵀMu̇ + ½uᵀKu (J)
        (the committed state; the static loads' work is the importer's to add)."""
        M, K = self._newmark.M, self._newmark.K
        return float(0.5 * self.v @ M @ self.v + 0.5 * self.u @ K @ self.u)

    @property
    def v(self) -> np.ndarray:
        return self.Y[self.n_dof: 2 * self.n_dof]

    @property
    def a(self) -> np.ndarray:
        return self.Y[2 * self.n_dof:]

    # -- output map ---------------------------------------------------------------------------
    def _build_output_map(self, named_dofs):
        n, nd = self.n_wheelsets, self.n_dof
        names, rows = [], []  # rows: index into Y = [u; v; a], or None for non-state outputs
        kinds = {"u": 0, "v": nd, "a": 2 * nd}
        ws_dofs = np.argmax(self.S, axis=1)
        wheelsets = [f"wheelset[{i + 1}]" for i in range(n)]
        # by quantity, wheelsets in order: x, z, the compliance (what the master reads after a
        # step, one slice of the vector), then vz, az and the static loads
        x_pos = list(range(n))
        names += [f"{w}.x" for w in wheelsets]; rows += [None] * n
        names += [f"{w}.z" for w in wheelsets]; rows += [kinds["u"] + dof for dof in ws_dofs]
        # the compliance entries |i − k| <= reach (all by default; docs/model.md "Sparse compliance")
        self._comp_entries = [(i, k) for i in range(n) for k in range(max(0, i - self.reach), min(n, i + self.reach + 1))]
        comp_pos = list(range(len(names), len(names) + len(self._comp_entries)))
        names += [f"{wheelsets[i]}.compliance[{k + 1}]" for i, k in self._comp_entries]; rows += [None] * len(comp_pos)
        for suffix, kind in ((".vz", "v"), (".az", "a")):
            names += [w + suffix for w in wheelsets]; rows += [kinds[kind] + dof for dof in ws_dofs]
        load_pos = list(range(len(names), len(names) + n))
        names += [f"{w}.static_load" for w in wheelsets]; rows += [None] * n
        for name, kind, dof in named_dofs:
            names.append(name); rows.append(kinds[kind] + dof)
        self.output_names = names
        self._comp_pos = np.array(comp_pos)
        self._Q = np.zeros((len(names), 3 * nd))  # outputs that are state entries
        for j, r in enumerate(rows):
            if r is not None:
                self._Q[j, r] = 1.0
        self._x_rate = np.zeros(len(names))  # x outputs = x_start − offset + speed·t
        self._x_rate[x_pos] = self.speed
        self._const = np.zeros(len(names))
        self._const[x_pos] = self.x_start - self.offsets
        self._const[load_pos] = self.static_loads

    def _operators(self, dt: float) -> dict:
        """The step operators for ``dt`` (cached; ``ops["dt"]`` is the step size they were
        built for, which a size within 1e-9 of it shares, see :func:`same_step`)."""
        ops = self._ops.get(dt) or next((ops for key, ops in self._ops.items() if same_step(dt, key)), None)
        if ops is None:
            if len(self._ops) >= 4:
                self._ops.pop(next(iter(self._ops)))
            A, B = self._newmark.propagator(dt)
            A, D = negligible_dropped(A), negligible_dropped(-B @ self.S.T)
            compliance = self.S @ D[: self.n_dof]
            const = self._const.copy()
            const[self._comp_pos] = [compliance[i, k] for i, k in self._comp_entries]
            ops = self._ops[dt] = {name: np.ascontiguousarray(value) for name, value in (
                ("A", A), ("b", self._plus(np.zeros(B.shape[0]), B, self._f_static)), ("D", D), ("compliance", compliance), ("const", const),
                ("gain", self._Q @ D))}
            ops["dt"] = dt
            ops["packed"] = np.concatenate([ops[name].ravel() for name in ("A", "b", "D")]
                                           + [self._Q.ravel(), const, self._x_rate])  # (affine.h vehicle_step_c)
            ops["ranges"] = {name: row_ranges(ops[name]) for name in ("D", "compliance", "gain")}
            ops["ranges"]["A"] = row_ranges(ops["A"], 3)  # (columns of u, v, a)
            ops["ranges"]["packed"] = np.concatenate([ops["ranges"][name].ravel() for name in ("A", "D")]
                                                     + [self._ranges["Q"].ravel()])
        return ops

    # -- protocol -----------------------------------------------------------------------------
    def wheelset_x(self, t: float) -> np.ndarray:
        return self.x_start - self.offsets + self.speed * t

    def predict(self, dt: float) -> None:
        ops = self._ops.get(dt) or self._operators(dt)
        dt = ops["dt"]
        if self._affine is not None:  # the same sums, one call each
            Y, base = np.empty(self.Y.size), np.empty(self._Q.shape[0])
            self._affine(ops["A"], self.Y, ops["b"], 0.0, None, Y, ops["ranges"]["A"])
            self._affine(self._Q, Y, ops["const"], self.t + dt, self._x_rate, base, self._ranges["Q"])
        else:
            Y = ops["A"].dot(self.Y)  # (ndarray.dot: half the call cost of @ on arrays this small)
            Y += ops["b"]
            base = self._Q.dot(Y)
            base += ops["const"] + (self.t + dt) * self._x_rate
        self._pending = (dt, Y, base, ops)

    def commit_and_predict(self, F, t: float, dt: float) -> None:
        """:meth:`commit` with ``F``, the clock set to ``t``, then :meth:`predict` over ``dt``: in
        one compiled call (affine.h ``vehicle_step_c``, the same sums) where built, ``dt`` is
        the pending step's size and ``F`` a float array of the wheelsets' forces."""
        pending = self._pending
        if (self._step is not None and pending is not None and dt == pending[0]
                and getattr(F, "dtype", None) is _FLOAT and F.shape == self._force_shape):
            _, Y1, _, ops = pending
            Y, Y1_next, base = np.empty(Y1.size), np.empty(Y1.size), np.empty(self._Q.shape[0])
            if self._step(ops["packed"], F, Y1, t + dt, Y, Y1_next, base, ops["ranges"]["packed"]):
                self.Y, self.t, self._pending = Y, float(t), (dt, Y1_next, base, ops)
                return
        self.commit(F)
        self.t = float(t)
        self.predict(dt)

    @property
    def compliance(self) -> np.ndarray:
        if self._pending is None:
            return np.zeros((self.n_wheelsets, self.n_wheelsets))
        return self._pending[3]["compliance"].copy()

    def _state_at_end(self, F) -> np.ndarray:
        if self._pending is None:
            return self.Y.copy()
        _, Y, _, ops = self._pending
        return self._plus(Y, ops["D"], F, ops["ranges"]["D"])

    def _plus(self, c: np.ndarray, M: np.ndarray, x, ranges: np.ndarray | None = None) -> np.ndarray:
        """c + M x: one call of the compiled affine map (over the rows' ``ranges``,
        :func:`row_ranges`, if given), or numpy's product and sum."""
        if self._affine is None:
            return c + M.dot(np.asarray(x, dtype=float))
        out = np.empty(c.size)
        if getattr(x, "dtype", None) is not _FLOAT:  # (a float array is passed as it is, if contiguous)
            x = np.asarray(x, dtype=float)
        try:
            self._affine(M, x, c, 0.0, None, out, ranges)
        except ValueError:  # not contiguous (or not of the size: then raised again)
            self._affine(M, np.ascontiguousarray(x), c, 0.0, None, out, ranges)
        return out

    def wheelset_z(self, F) -> np.ndarray:
        if self._pending is None:
            return self.S @ self.u
        _, Y, _, ops = self._pending
        ranges = ops["ranges"]
        return self._plus(self._plus(self._no_offset, ops["compliance"], F, ranges["compliance"]), self.S,
                          Y[: self.n_dof], self._ranges["S"])  # S Y + C F

    def wheelset_vz(self, F) -> np.ndarray:
        return self.S @ self._state_at_end(F)[self.n_dof: 2 * self.n_dof]

    def output_vector(self, F) -> np.ndarray:
        if self._pending is None:
            return self._const + self.t * self._x_rate + self._Q @ self.Y
        _, _, base, ops = self._pending
        return self._plus(base, ops["gain"], F, ops["ranges"]["gain"])

    def outputs(self, F) -> dict[str, float]:
        return dict(zip(self.output_names, self.output_vector(F).tolist()))

    def commit(self, F) -> None:
        if self._pending is None:
            raise RuntimeError("commit() without a pending step; call predict(dt) first")
        F = _checked_forces(F, self.n_wheelsets)
        self.Y = self._state_at_end(F)
        self.t += self._pending[0]
        self._pending = None

    def get_state(self) -> dict:
        return {
            "t": self.t, "u": self.u.copy(), "v": self.v.copy(), "a": self.a.copy(),
            "pending_dt": None if self._pending is None else self._pending[0],
        }

    def set_state(self, state: dict) -> None:
        parts = []
        for key in ("u", "v", "a"):
            value = np.array(state[key], dtype=float)
            if value.shape != (self.n_dof,):
                raise ValueError(f"state[{key!r}] has shape {value.shape}; ({self.n_dof},) is required")
            parts.append(value)
        self.t = float(state["t"])
        self.Y = np.concatenate(parts)
        self._pending = None
        if state.get("pending_dt") is not None:
            self.predict(float(state["pending_dt"]))


class Car(LinearVehicle):
    """One car with 10 DOFs (MODEL.md §3): Z_c, β_c, Z_t1, β_t1, Z_t2, β_t2, Z_w1..Z_w4.

    Outputs beyond the wheelsets: ``carbody.z``, ``carbody.az``, ``carbody.pitch``,
    ``bogie[j].z``, ``bogie[j].az`` (j = 1 front, 2 rear).
    """

    def __init__(self, params: CarParams = CarParams(), motion: Motion = Motion()):
        self.params = params
        M, C, K = car_matrices(params)
        S = np.eye(10)[list(CAR_WHEELSET_DOFS)]
        named = [("carbody.z", "u", 0), ("carbody.az", "a", 0), ("carbody.pitch", "u", 1),
                 ("bogie[1].z", "u", 2), ("bogie[1].az", "a", 2),
                 ("bogie[2].z", "u", 4), ("bogie[2].az", "a", 4)]
        super().__init__(M, C, K, S, np.full(4, params.static_wheelset_load),
                         params.wheelset_offsets, motion, named)


def coupler_incidence(n_cars: int, car_length: float) -> np.ndarray:
    """Coupler elongations e = B q ((n_cars − 1) × 10 n_cars): coupler c joins car c's body at
    its rear end (car_length/2 behind its centre: Z_c − (L/2) β_c) to car c + 1's at its front
    end (Z_c+1 + (L/2) β_c+1); e = front of c + 1 − rear of c."""
    half = 0.5 * car_length
    B = np.zeros((n_cars - 1, 10 * n_cars))
    for c in range(n_cars - 1):
        B[c, 10 * c: 10 * c + 2] = (-1.0, half)
        B[c, 10 * (c + 1): 10 * (c + 1) + 2] = (1.0, half)
    return B


def train_matrices(params: TrainParams) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """M, C, K (10 n_cars square) of a train: one car block per car (its own parameters), DOFs
    car by car, plus the couplers' Bᵀ k B and Bᵀ c B (:func:`coupler_incidence`)."""
    M, C, K = (block_diag(*blocks) for blocks in zip(*(car_matrices(car) for car in params.each_car)))
    if params.n_cars > 1 and (params.coupler_k > 0.0 or params.coupler_c > 0.0):
        B = coupler_incidence(params.n_cars, params.car_length)
        K, C = K + params.coupler_k * B.T @ B, C + params.coupler_c * B.T @ B
    return M, C, K


class Train(LinearVehicle):
    """``n_cars`` cars one behind the other, each with its own parameters, joined by vertical
    couplers or not (:func:`train_matrices`; with coupler_k = coupler_c = 0 the cars do not
    interact and M, C, K are block-diagonal).

    Wheelsets are numbered from the front over the whole train (4 per car), bogies likewise (2
    per car); car c's centre is at x_centre_1 − (c − 1)·car_length. Outputs:
    ``carbody[c].z/.az/.pitch``, ``bogie[j].z/.az``, and ``carbody.z/.az/.pitch`` of the
    leading car. ``reach``: the compliance outputs exposed (:class:`LinearVehicle`; 3, as the
    train FMU: one car's wheelsets; None: all).
    """

    def __init__(self, params: TrainParams = TrainParams(), motion: Motion = Motion(), reach: int | None = 3):
        self.params = params
        n = params.n_cars
        M, C, K = train_matrices(params)
        S = np.eye(10 * n)[[10 * c + d for c in range(n) for d in CAR_WHEELSET_DOFS]]
        named = [("carbody.z", "u", 0), ("carbody.az", "a", 0), ("carbody.pitch", "u", 1)]
        for c in range(n):
            named += [(f"carbody[{c + 1}].z", "u", 10 * c), (f"carbody[{c + 1}].az", "a", 10 * c),
                      (f"carbody[{c + 1}].pitch", "u", 10 * c + 1)]
        for c in range(n):
            for j, dof in ((1, 2), (2, 4)):
                b = 2 * c + j
                named += [(f"bogie[{b}].z", "u", 10 * c + dof), (f"bogie[{b}].az", "a", 10 * c + dof)]
        loads = [car.static_wheelset_load for car in params.each_car for _ in CAR_WHEELSET_DOFS]
        super().__init__(M, C, K, S, loads, params.wheelset_offsets, motion, named, reach)


# ---------------------------------------------------------------------------------------------
# Moving loads
# ---------------------------------------------------------------------------------------------
class MovingLoads:
    """Constant point loads at fixed spacing, without vehicle dynamics.

    Each load rides on a massless point that follows the rail. Its vertical position after a
    step is z_i(F) = z_i,prev − c_soft·(F_i − P_i) with a large artificial compliance c_soft
    (default 1e-3 m/N, ``MovingLoadParams.c_soft``). In the master's implicit Newton the
    contact then settles where F_i ≈ P_i while z follows the rail: a rail offset Δ changes the
    force by only Δ·k_H/(1 + k_H c_soft) ≈ Δ/c_soft (≈ 1 N per mm for the default), and that
    residual is removed at the next step. Static start: z = 0. ``vz`` is the finite difference
    (z(F) − z_prev)/dt. Outputs: ``wheelset[i].x/.z/.vz/.static_load`` and the diagonal
    ``wheelset[i].compliance[i]`` (the others are zero and absent: docs/model.md "Sparse
    compliance").
    """

    def __init__(self, params: MovingLoadParams = MovingLoadParams(), motion: Motion = Motion()):
        self.params = params
        self.static_loads = np.array(params.loads, dtype=float)
        self.n_wheelsets = n = len(self.static_loads)
        self.offsets = np.array(params.offsets)
        self.speed, self.x_start = motion.speed, motion.x_start
        self._c = params.c_soft
        self.reach = 0  # the compliance is diagonal: only wheelset[i].compliance[i] is exposed
        names = []
        for i in range(n):
            w = f"wheelset[{i + 1}]"
            names += [f"{w}.x", f"{w}.z", f"{w}.vz", f"{w}.static_load", f"{w}.compliance[{i + 1}]"]
        self.output_names = names
        stride = 5
        self._pos = {key: np.arange(n) * stride + j for j, key in enumerate(("x", "z", "vz", "load"))}
        self._comp_pos = np.arange(n) * stride + 4
        self.t = 0.0
        self.z = np.zeros(n)
        self.vz = np.zeros(n)
        self._dt = None  # step size of the pending prediction

    def wheelset_x(self, t: float) -> np.ndarray:
        return self.x_start - self.offsets + self.speed * t

    def predict(self, dt: float) -> None:
        if not (dt > 0.0 and np.isfinite(dt)):
            raise ValueError(f"step size dt = {dt!r} s is not allowed; it must be finite and > 0")
        self._dt = dt

    @property
    def compliance(self) -> np.ndarray:
        n = self.n_wheelsets
        return np.zeros((n, n)) if self._dt is None else -self._c * np.eye(n)

    def wheelset_z(self, F) -> np.ndarray:
        if self._dt is None:
            return self.z.copy()
        return self.z - self._c * (np.asarray(F, dtype=float) - self.static_loads)

    def wheelset_vz(self, F) -> np.ndarray:
        if self._dt is None:
            return self.vz.copy()
        return (self.wheelset_z(F) - self.z) / self._dt

    def output_vector(self, F) -> np.ndarray:
        out = np.empty(len(self.output_names))
        t = self.t if self._dt is None else self.t + self._dt
        out[self._pos["x"]] = self.wheelset_x(t)
        out[self._pos["load"]] = self.static_loads
        out[self._comp_pos] = 0.0 if self._dt is None else -self._c
        out[self._pos["z"]] = self.wheelset_z(F)
        out[self._pos["vz"]] = self.wheelset_vz(F)
        return out

    def outputs(self, F) -> dict[str, float]:
        return dict(zip(self.output_names, self.output_vector(F).tolist()))

    def commit_and_predict(self, F, t: float, dt: float) -> None:
        self.commit(F)
        self.t = float(t)
        self.predict(dt)

    def commit(self, F) -> None:
        if self._dt is None:
            raise RuntimeError("commit() without a pending step; call predict(dt) first")
        F = _checked_forces(F, self.n_wheelsets)
        z = self.wheelset_z(F)
        self.vz = (z - self.z) / self._dt
        self.z = z
        self.t += self._dt
        self._dt = None

    def get_state(self) -> dict:
        return {"t": self.t, "z": self.z.copy(), "vz": self.vz.copy(), "pending_dt": self._dt}

    def set_state(self, state: dict) -> None:
        self.t = float(state["t"])
        self.z = np.array(state["z"], dtype=float)
        self.vz = np.array(state["vz"], dtype=float)
        self._dt = None
        if state.get("pending_dt") is not None:
            self.predict(float(state["pending_dt"]))
