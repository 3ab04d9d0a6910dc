"""Independent references for the layered slab track and the car, written without the model's
assembly: the wavenumber (Fourier-integral) solution of rail, slab and CSL on continuous
spring–damper layers; beams on a Winkler foundation with free or spring-coupled ends (the slab
joint); a beam on discrete elastic supports (the load position); and the car's M, C, K typed
from the paper's Table 2. The tests and ``vtim validate`` compare the model with these.

Conventions as in MODEL.md §1: SI units, displacements positive downward, the combined rail
line (rail EI and mass ×2, pads ×2); a pad layer smeared to a continuous one has 2·k_pad/spacing
per metre.
"""
from __future__ import annotations

import math

import numpy as np
from scipy.integrate import quad_vec

from fmu_track.parameters import TrackParams

# -- layered track: the wavenumber solution -----------------------------------------------------------


def layer_constants(track: TrackParams) -> dict:
    """EI and mass per metre of the rail, slab and CSL beams, and the stiffness and damping per
    metre of the pad (smeared: 2 k_pad / spacing), mortar and subgrade layers."""
    s = track.fastener_spacing
    return {
        "EI": np.array([2 * track.rail_E * track.rail_I, track.slab_E * track.slab_I, track.csl_E * track.csl_I]),
        "m": np.array([2 * track.rail_mass, track.slab_mass, track.csl_mass]),
        "k": np.array([2 * track.pad_stiffness / s, track.mortar_stiffness, track.subgrade_stiffness]),
        "c": np.array([2 * track.pad_damping / s, track.mortar_damping, track.subgrade_damping]),
    }


def layered_dynamic_stiffness(layers: dict, q, omega) -> np.ndarray:
    """The 3 × 3 dynamic stiffness of rail, slab and CSL for a wave e^{i(qx + ωt)} (arrays of
    q and ω broadcast; shape (..., 3, 3)): EI q⁴ − mω² on the diagonal, each layer's
    k + iωc between the beams above and below it, the subgrade's to the ground."""
    q, omega = np.broadcast_arrays(np.asarray(q, dtype=float), np.asarray(omega, dtype=float))
    spring = layers["k"] + 1j * omega[..., None] * layers["c"]  # (..., 3): pad, mortar, subgrade
    A = np.zeros(q.shape + (3, 3), dtype=complex)
    for j in range(3):
        A[..., j, j] = layers["EI"][j] * q**4 - layers["m"][j] * omega**2 + spring[..., j]
        if j > 0:
            A[..., j, j] += spring[..., j - 1]
            A[..., j, j - 1] = A[..., j - 1, j] = -spring[..., j - 1]
    return A


def layered_point_response(track: TrackParams, load: float = 1e5, *, speed: float = 0.0,
                           frequency: float = 0.0, x: float = 0.0) -> np.ndarray:
    """Complex amplitudes (rail, slab, CSL) at distance ``x`` ahead of a load P e^{iΩt} on the
    rail that moves at ``speed`` over the continuous layered track, in steady state.

    In the frame of the load (ξ = x − vt) a wave e^{iqξ} is seen at ω = Ω − qv, so
    w(ξ) = (P/2π) ∫ A(q, Ω − qv)⁻¹ e₁ e^{iqξ} dq (Fryba 1972, §§ on beams on foundations,
    generalised to three beams). The integral runs over q ≥ 0 with the q < 0 half folded in
    (A(−q, Ω + qv) for the negative wavenumbers)."""
    layers = layer_constants(track)
    omega = 2 * math.pi * frequency

    def response(q, sign):
        A = layered_dynamic_stiffness(layers, q, omega - sign * q * speed)
        return np.linalg.solve(A, np.array([load, 0.0, 0.0], dtype=complex)) * np.exp(1j * sign * q * x)

    def integrand(q):
        both = response(q, 1.0) + response(q, -1.0)
        return np.concatenate([both.real, both.imag])

    # break points spread over the wavenumbers where the layers' waves live
    scale = (layers["k"].max() / layers["EI"].min()) ** 0.25
    points = np.geomspace(1e-3, 4 * scale, 40)
    if x != 0.0:  # an oscillating integrand: a finite range (its tail < 1e-5 of the rail's w(0))
        points = np.concatenate([points, np.linspace(4 * scale, 60 * scale, 400)[1:]])
    parts = quad_vec(integrand, 0.0, points[-1], points=points[:-1], epsabs=1e-18, epsrel=1e-10, limit=4000)[0]
    if x == 0.0:
        parts += quad_vec(integrand, points[-1], np.inf, epsabs=1e-18, epsrel=1e-10)[0]
    total = parts[:3] + 1j * parts[3:]
    return total / (2 * math.pi)


# -- a beam on a Winkler foundation with a free end (the slab at a joint) ----------------------------


def winkler_beta(k: complex, EI: float) -> complex:
    """β = (k/4EI)^¼ (principal root; k may be a complex dynamic stiffness k + iωc − mω²)."""
    return (complex(k) / (4 * EI)) ** 0.25


def infinite_beam(P: float, k: complex, EI: float, s) -> np.ndarray:
    """Deflection and its first three derivatives at ``s`` (from the load) of an infinite beam
    on a Winkler foundation under a point load P (Hetényi 1946): w = Pβ/(2k) e^{−β|s|}
    (cos βs + sin β|s|). Rows: w, w', w'', w'''."""
    beta = winkler_beta(k, EI)
    s = np.asarray(s, dtype=float)
    a = np.abs(s)
    sign = np.sign(s)
    b = beta * a
    e, cs, sn = np.exp(-b), np.cos(b), np.sin(b)
    c0 = P * beta / (2 * k)
    return np.array([
        c0 * e * (cs + sn),
        sign * c0 * (-2 * beta) * e * sn,
        c0 * (-2 * beta**2) * e * (cs - sn),
        sign * c0 * (4 * beta**3) * e * cs,
    ])


def free_end_beam(P: float, a: float, k: complex, EI: float, h: float = 0.0, tip_force: complex = 0.0):
    """A semi-infinite beam on a Winkler foundation (covered for s ≥ 0) with an unsupported,
    massless overhang of length ``h`` beyond its end (s ∈ [−h, 0], a slab's share of a joint
    gap), a point load P at s = a and a downward ``tip_force`` at the overhang's tip.

    The overhang carries a constant shear, so at s = 0 the covered beam has EI w'' = F h and
    EI w''' = F (F the tip force); the infinite-beam solution (:func:`infinite_beam`) plus the
    decaying homogeneous one e^{−βs}(A cos βs + B sin βs) meets those two conditions. Returns
    (w(s) for s ≥ 0, the tip deflection w(−h) from the overhang's cubic)."""
    beta = winkler_beta(k, EI)
    particular = infinite_beam(P, k, EI, -a)  # w, w', w'', w''' of the load's part at s = 0
    # w, w', w'', w''' of e^{−βs}cos βs and e^{−βs}sin βs at s = 0
    homogeneous_at_0 = np.array([[1.0, 0.0], [-beta, beta], [0.0, -2 * beta**2], [2 * beta**3, 2 * beta**3]])
    target = np.array([tip_force * h, tip_force]) / EI
    A, B = np.linalg.solve(homogeneous_at_0[2:], target - particular[2:])
    at_0 = particular + homogeneous_at_0 @ np.array([A, B])
    tip = at_0[0] - h * at_0[1] + h**2 / 2 * at_0[2] - h**3 / 6 * at_0[3]

    def w(s):
        s = np.asarray(s, dtype=float)
        return infinite_beam(P, k, EI, s - a)[0] + np.exp(-beta * s) * (A * np.cos(beta * s) + B * np.sin(beta * s))

    return w, complex(tip)


def slab_joint_response(P: float, a: float, k: complex, EI: float, k_joint: complex, h: float = 0.0) -> dict:
    """Two semi-infinite slabs on a Winkler foundation whose ends face each other across a
    joint, each with an overhang ``h`` (half the gap) to the joint, their tips coupled by a
    shear spring ``k_joint`` (complex for k_ss + iΩc_ss); the load P stands on the loaded slab
    at ``a`` from the end of its covered part. The spring carries S = k_joint (w_R − w_L) with
    w_R = δ₀ − dS and w_L = dS (d the tip compliance, δ₀ the loaded tip's deflection with the
    joint open), so S = k_joint δ₀ / (1 + 2 d k_joint). Returns the deflection under the load
    and at both tips (complex amplitudes; real for a static load)."""
    _, delta0 = free_end_beam(P, a, k, EI, h)
    _, d = free_end_beam(0.0, a, k, EI, h, tip_force=1.0)
    S = k_joint * delta0 / (1 + 2 * d * k_joint)
    w_loaded, tip = free_end_beam(P, a, k, EI, h, tip_force=-S)
    return {"under_load": complex(w_loaded(a)), "loaded_tip": tip, "unloaded_tip": d * S, "joint_force": S}


# -- a beam on discrete elastic supports (the load position) ------------------------------------------


def simply_supported_green(length: float, EI: float, x, s) -> np.ndarray:
    """Deflection at ``x`` of a simply supported beam of ``length`` under a unit load at ``s``
    (Euler–Bernoulli, closed form): for x ≤ s, w = b x (L² − b² − x²)/(6 EI L) with b = L − s;
    mirrored for x > s."""
    x, s = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(s, dtype=float))
    lo, hi = np.minimum(x, s), np.maximum(x, s)
    b = length - hi
    return b * lo * (length**2 - b**2 - lo**2) / (6 * EI * length)


def beam_on_discrete_supports(EI: float, k_support: float, supports, x_load: float, x, length: float,
                              load: float = 1.0) -> np.ndarray:
    """Static deflection at ``x`` of a beam on elastic supports (stiffness ``k_support`` at
    ``supports``) under ``load`` at ``x_load``, by the flexibility method on a simply supported
    beam of ``length`` (its ends far from the load): the support reactions R solve
    (I/k + G) R = load·g, with G and g from :func:`simply_supported_green`."""
    supports = np.asarray(supports, dtype=float)
    G = simply_supported_green(length, EI, supports[:, None], supports[None, :])
    g = simply_supported_green(length, EI, supports, x_load)
    R = np.linalg.solve(np.eye(supports.size) / k_support + G, load * g)
    x = np.asarray(x, dtype=float)
    return load * simply_supported_green(length, EI, x, x_load) - simply_supported_green(
        length, EI, x[..., None], supports) @ R


# -- the car, typed from Table 2 ---------------------------------------------------------------------

TABLE2 = {"M_c": 31994.0, "M_t": 3333.0, "M_w": 1650.0, "J_c": 2.1e6, "J_t": 3.2e3, "k_p": 2.36e6,
          "c_p": 80e3, "k_s": 0.8e6, "c_s": 100e3, "l_c": 8.75, "l_t": 1.25}
"""Paper Table 2 (Xu, Chen & Zhai 2017, appendix; MODEL.md §3), typed here from the paper."""


def car_matrices_by_hand(t: dict = TABLE2) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """M, C, K of the 10-DOF car written out entry by entry from Newton's equations (DOFs Z_c,
    β_c, Z_t1, β_t1, Z_t2, β_t2, Z_w1..4; down and clockwise positive, bogie 1 at +l_c ahead,
    wheelsets at ±l_t about their bogie), independent of :func:`fmu_vehicle.model.car_matrices`.
    The damping matrix has the stiffness matrix's pattern with c in place of k."""
    Mc, Mt, Mw, Jc, Jt, lc, lt = (t[n] for n in ("M_c", "M_t", "M_w", "J_c", "J_t", "l_c", "l_t"))

    def pattern(p, s):
        """Suspension matrix for primary p (per wheelset) and secondary s (per bogie)."""
        A = np.zeros((10, 10))
        A[0, 0] = 2 * s  # car bounce on both secondaries
        A[1, 1] = 2 * s * lc**2  # car pitch
        A[0, 2] = A[2, 0] = A[0, 4] = A[4, 0] = -s
        A[1, 2] = A[2, 1] = -s * lc  # front bogie at +l_c: its secondary stretches by Z_t1 − Z_c − l_c β_c
        A[1, 4] = A[4, 1] = +s * lc
        for bogie, (zt, bt, w1, w2) in enumerate(((2, 3, 6, 7), (4, 5, 8, 9))):
            A[zt, zt] = s + 2 * p
            A[bt, bt] = 2 * p * lt**2
            A[zt, w1] = A[w1, zt] = A[zt, w2] = A[w2, zt] = -p
            A[bt, w1] = A[w1, bt] = -p * lt  # leading wheelset at +l_t
            A[bt, w2] = A[w2, bt] = +p * lt
            A[w1, w1] = A[w2, w2] = p
        return A

    M = np.diag([Mc, Jc, Mt, Jt, Mt, Jt, Mw, Mw, Mw, Mw])
    return M, pattern(t["c_p"], t["c_s"]), pattern(t["k_p"], t["k_s"])


def zhai_linear_contact_stiffness(static_load: float, wheel_radius: float) -> float:
    """dF/dδ of Zhai's Hertz law per wheelset at ``static_load`` (N/m): two wheels, each
    F/2 = (δ/G)^{3/2} with G = 4.57e-8·R^−0.149 m/N^{2/3} (MODEL.md §4), so δ₀ = G (P₀/2)^{2/3}
    and k = dF/dδ = (3/2) P₀/δ₀."""
    G = 4.57e-8 * wheel_radius ** -0.149
    return 1.5 * static_load / (G * (static_load / 2) ** (2.0 / 3.0))


def coupled_receptance(car: tuple, track: tuple, rails, wheels, stiffness, r_hat, frequency: float) -> np.ndarray:
    """Steady contact-force amplitudes F̂ (complex, N) of car and track joined by linear
    contact springs under harmonic irregularities r̂ e^{iωt}: with b_j = e_w(j) − S_jᵀ (the
    gap's row: wheelset DOF minus rail displacement at contact j),

        (K + Σ k_j b_j b_jᵀ − ω²M + iωC) Û = Σ k_j r̂_j b_j,   F̂_j = k_j (b_jᵀ Û − r̂_j),

    where M, C, K hold the car's (``car`` = (M, C, K), dense) and the track's (``track``,
    sparse) on the diagonal. ``rails``: (dofs, N) per contact, the rail DOFs and shape
    functions; ``wheels``: the car DOF of each wheelset."""
    import scipy.sparse as sp
    import scipy.sparse.linalg as spla

    w = 2 * math.pi * frequency
    n_car = car[0].shape[0]
    blocks = [sp.block_diag((sp.csr_matrix(a), b), format="csc") for a, b in zip(car, track)]
    n = blocks[0].shape[0]
    B = sp.lil_matrix((n, len(wheels)))
    for j, ((dofs, N), wheel) in enumerate(zip(rails, wheels)):
        B[wheel, j] = 1.0
        for d, s in zip(dofs, N):
            B[n_car + d, j] -= s
    B = B.tocsc()
    k = sp.diags(np.asarray(stiffness, dtype=float))
    M, C, K = blocks
    U = spla.spsolve((K + B @ k @ B.T - w * w * M + 1j * w * C).tocsc(), B @ (k @ np.asarray(r_hat, dtype=complex)))
    return np.asarray(stiffness) * (B.T @ U - r_hat)
