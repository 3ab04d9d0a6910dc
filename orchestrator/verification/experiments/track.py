"""The track against independent references: closed forms (beam on an elastic foundation, Frýba's
moving load), the layered track, slab joints and the load's position between fasteners."""
from __future__ import annotations

import math

import numpy as np

from fmu_track.model import SlabTrack
from fmu_track.parameters import MeshParams, TrackParams, WindowParams

from .common import PLAIN_ENDS, SPEED, foundation_constants, moving_loads_history, rail_on_dense_pads


# -- track closed forms -------------------------------------------------------------------------
def boef_static(offset_fraction: float, load: float = 1e5, track: TrackParams | None = None) -> dict:
    """Static rail deflection under a point load on the rail-on-pads track (rigid slab) against
    the beam on elastic foundation, w(0) = Pβ/(2k), β = (k/4EI)^¼ (Hetényi). The load stands
    ``offset_fraction`` of a fastener spacing past a fastener. Also the deflection line."""
    track = track or TrackParams(rigid_slab=True)
    fc = foundation_constants(track)
    k, EI = fc["k"], fc["EI"]
    beta = (k / (4 * EI)) ** 0.25
    x_load = 39.0 + track.fastener_offset + offset_fraction * track.fastener_spacing
    model = SlabTrack([x_load], track)
    model.static([load])
    computed = float(model.contact_response()["z"][0])
    xs = x_load + np.linspace(-8.0, 8.0, 321)
    line = model.rail_profile(xs)["z"]
    s = beta * np.abs(xs - x_load)
    exact_line = load * beta / (2 * k) * np.exp(-s) * (np.cos(s) + np.sin(s))
    return {"computed": computed, "exact": load * beta / (2 * k), "x": xs - x_load,
            "line": line, "exact_line": exact_line}


def fryba_steady_state(speed_ratio: float = 0.5, *, spacing: float = 0.1, element: float = 0.05,
                       dt: float = 2e-5, run_m: float = 25.0, steady_m: float = 5.0,
                       load: float = 1e5) -> dict:
    """A constant load at ``speed_ratio``·v_cr on the rail over densely spaced pads (rigid slab)
    against the steady state of a beam on a viscoelastic Winkler foundation (Fryba 1972),
    w(0) = (P/π) ∫₀^∞ Re[1/(EIq⁴ − mv²q² + k + icvq)] dq, evaluated by quadrature. The model's
    answer is the mean over the last ``steady_m`` of the run (its ripple is reported too)."""
    from scipy.integrate import quad

    track = rail_on_dense_pads(spacing)
    fc = foundation_constants(track)
    k, c, EI, m = fc["k"], fc["c"], fc["EI"], fc["m"]
    v_cr = (4 * k * EI / m**2) ** 0.25
    v = speed_ratio * v_cr

    def integrand(q):
        re = EI * q**4 - m * v * v * q * q + k
        return re / (re**2 + (c * v * q) ** 2)

    exact = load / math.pi * quad(integrand, 0, np.inf, limit=400, epsabs=0, epsrel=1e-10)[0]
    model = SlabTrack([20.0], track, MeshParams(element), WindowParams(cycle_length=10 * spacing, buffer_length=12.0))
    steps = int(run_m / (v * dt))
    z = moving_loads_history(model, [20.0], [load], v, dt, steps)[:, 0]
    steady = z[-int(steady_m / (v * dt)):]
    return {"mean": float(steady.mean()), "ripple": float(np.ptp(steady)), "exact": exact,
            "v": v, "v_cr": v_cr, "x": v * dt * np.arange(1, steps + 1), "z": z}


# -- layered track, slab joints and load position against independent references ------------------
# (orchestrator.verification.references: the wavenumber solution, semi-infinite slabs, discrete supports)
def layered_track_with_dense_pads(spacing: float = 0.1, **changes) -> TrackParams:
    """The traditional continuous-slab model (one slab beam, no joints) with pads every
    ``spacing`` m carrying Table 1's stiffness and damping per metre of track: a discrete
    approximation of the continuous pad layer of the wavenumber solution."""
    scale = spacing / 0.65
    base = {"continuous_slab": True, "fastener_spacing": spacing, "fastener_offset": spacing / 2,
            "joint_gap": 0.0, "pad_stiffness": 60e6 * scale, "pad_damping": 75e3 * scale}
    return TrackParams(**{**base, **changes})


def fixed_track(track: TrackParams, x_load: float, half_length: float, element: float) -> SlabTrack:
    """A fixed (non-cyclic) track of 2·``half_length`` with plain ends, the load near its middle."""
    window = WindowParams(cyclic=False, fixed_track_length=2 * half_length, buffer_length=half_length, **PLAIN_ENDS)
    return SlabTrack([x_load], track, MeshParams(element), window)


def _layer_values(model: SlabTrack, u: np.ndarray) -> np.ndarray:
    """Rail, slab and CSL displacement of ``u`` at the (single) contact, interpolated."""
    geo = model.geometry
    return np.array([geo.N[0] @ u[geo.dofs[0]], geo.N[0] @ u[geo.slab_dofs[0]], geo.N[0] @ u[geo.csl_dofs[0]]])


def _harmonic_solve(model: SlabTrack, frequency: float, load: float) -> np.ndarray:
    """Steady displacement amplitudes of the model's M, C, K under load·e^{iΩt} at the contact:
    (K − Ω²M + iΩC) u = f."""
    import scipy.sparse.linalg as spla

    fem, geo, w = model.fem, model.geometry, 2 * math.pi * frequency
    f = np.zeros(fem.n_dof, dtype=complex)
    np.add.at(f, geo.dofs[0], load * geo.N[0])
    return spla.spsolve((fem.K - w * w * fem.M + 1j * w * fem.C).tocsc(), f)


def layered_static(track: TrackParams | None = None, *, element: float = 0.05, half_length: float = 60.0,
                   load: float = 1e5, line_points: int = 0) -> dict:
    """Static rail, slab and CSL deflection under a point load on the rail (continuous slab,
    dense pads) against the wavenumber solution on continuous layers; optionally the rail's
    deflection line at ``line_points`` distances (for a plot)."""
    from ..references import layered_point_response

    track = track or layered_track_with_dense_pads()
    x_load = half_length + track.fastener_offset
    model = fixed_track(track, x_load, half_length, element)
    model.static([load])
    out = {"computed": _layer_values(model, model.u), "exact": layered_point_response(track, load).real}
    out["mortar"] = (out["computed"][1] - out["computed"][2], out["exact"][1] - out["exact"][2])
    if line_points:
        xs = np.linspace(-12.0, 12.0, line_points)
        out["x"], out["line"] = xs, model.rail_profile(x_load + xs)["z"]
        out["exact_line"] = np.array([layered_point_response(track, load, x=x)[0].real for x in xs])
    return out


def layered_harmonic(frequencies, track: TrackParams | None = None, *, element: float = 0.05,
                     half_length: float = 80.0, load: float = 1e5) -> dict:
    """Receptance of rail, slab and CSL under a standing harmonic load on the rail: the model's
    M, C, K in the frequency domain (a fixed track with absorbing ends) against the wavenumber
    solution. Rows: frequencies; columns: rail, slab, CSL (complex amplitudes, m)."""
    from ..references import layered_point_response

    track = track or layered_track_with_dense_pads()
    x_load = half_length + track.fastener_offset
    window = WindowParams(cyclic=False, fixed_track_length=2 * half_length, buffer_length=half_length)
    model = SlabTrack([x_load], track, MeshParams(element), window)
    freqs = np.atleast_1d(np.asarray(frequencies, dtype=float))
    computed = np.array([_layer_values(model, _harmonic_solve(model, f, load)) for f in freqs])
    exact = np.array([layered_point_response(track, load, frequency=f) for f in freqs])
    return {"frequencies": freqs, "computed": computed, "exact": exact}


def layered_moving_load(track: TrackParams | None = None, *, speed: float = SPEED, element: float = 0.05,
                        dt: float = 2e-4, run_m: float = 60.0, steady_m: float = 20.0, load: float = 1e5) -> dict:
    """A constant load moving at ``speed`` over the continuous-slab track with dense pads (the
    default cyclic window, Newmark stepping from the static start) against the wavenumber
    steady state: the mean rail, slab and CSL deflection under the load over the last
    ``steady_m`` of the run, and their ripple."""
    from ..references import layered_point_response

    track = track or layered_track_with_dense_pads()
    x_start = 40.0
    model = SlabTrack([x_start], track, MeshParams(element))
    steps = int(run_m / (speed * dt))
    model.static([load])
    history = np.empty((steps, 3))
    for n in range(steps):
        model.step(np.array([x_start + speed * dt * (n + 1)]), np.array([load]), dt)
        r = model.contact_response()
        history[n] = r["z"][0], r["slab_z"][0], r["csl_z"][0]
    steady = history[-int(steady_m / (speed * dt)):]
    return {"mean": steady.mean(axis=0), "ripple": np.ptp(steady, axis=0),
            "exact": layered_point_response(track, load, speed=speed).real,
            "x": speed * dt * np.arange(1, steps + 1), "history": history, "shifts": model.shifts}


def joint_track(**changes) -> TrackParams:
    """Table 1's slab on its CA mortar at a joint, the rest reduced so that a closed form holds:
    the CSL held still (stiff beam on a stiff subgrade: the mortar is a Winkler foundation), the
    rail nearly without bending stiffness and mass (a load on it at a fastener reaches the slab
    there, whole)."""
    base = {"rail_E": 2.1e3, "rail_mass": 1e-3, "csl_E": 4.2e15, "subgrade_stiffness": 1e15}
    return TrackParams(**{**base, **changes})


def slab_joint(track: TrackParams | None = None, *, frequency: float = 0.0, element: float = 0.08125,
               load: float = 1e5) -> dict:
    """A load on the first fastener after a slab joint (:func:`joint_track`): slab deflection
    under the load and at both slab ends at the joint, the model (static, or its M, C, K in the
    frequency domain at ``frequency``) against two semi-infinite slabs on a Winkler foundation
    k + iΩc − mΩ² joined at their overhangs (half the gap each) by k_ss + iΩc_ss
    (:func:`references.slab_joint_response`)."""
    from ..references import slab_joint_response

    track = track or joint_track()
    x_joint = 5 * track.slab_pitch
    model = fixed_track(track, x_joint + track.fastener_offset, 3 * track.slab_pitch, element)
    node = round((x_joint - model.x0) / element)
    assert model.fem.is_joint[node] and model.fem.slab_left[node, 0] != model.fem.slab_right[node, 0]
    u = _harmonic_solve(model, frequency, load)
    fem = model.fem
    computed = np.array([_layer_values(model, u)[1], u[fem.slab_right[node, 0]], u[fem.slab_left[node, 0]]])
    w = 2 * math.pi * frequency
    foundation = track.mortar_stiffness + 1j * w * track.mortar_damping - track.slab_mass * w * w
    ref = slab_joint_response(load, track.fastener_offset - track.joint_gap / 2, foundation,
                              track.slab_E * track.slab_I, track.joint_stiffness + 1j * w * track.joint_damping,
                              track.joint_gap / 2)
    exact = np.array([ref["under_load"], ref["loaded_tip"], ref["unloaded_tip"]])
    return {"computed": computed, "exact": exact, "labels": ("under the load", "loaded slab end", "unloaded slab end")}


def joint_to_continuous(stiffnesses, *, element: float = 0.08125, load: float = 1e5) -> dict:
    """Slab deflection under the load next to a joint without a gap whose shear and bending
    springs grow (``stiffnesses``, N/m and N·m/rad alike) against the continuous slab: the
    jointed model must approach the traditional one (paper §2.3)."""
    def under_load(track):
        x_joint = 5 * track.slab_pitch
        model = fixed_track(track, x_joint + track.fastener_offset, 3 * track.slab_pitch, element)
        model.static([load])
        return float(model.contact_response()["slab_z"][0])

    continuous = under_load(joint_track(continuous_slab=True))
    jointed = np.array([under_load(joint_track(joint_gap=0.0, joint_stiffness=k, joint_bending_stiffness=k))
                        for k in stiffnesses])
    return {"stiffnesses": np.asarray(stiffnesses, dtype=float), "jointed": jointed, "continuous": continuous}


def load_position(offset_fractions=(0.0, 0.25, 0.5), *, element: float = 0.1625, load: float = 1e5,
                  half_length: float = 15.0) -> dict:
    """The rail on pads over a rigid slab, a static load ``offset_fractions`` of a spacing past a
    fastener: rail displacement under the load and at every node within ±3 m, read from the
    nodal DOFs at their known positions, against a beam on discrete elastic supports (the
    flexibility method, :func:`references.beam_on_discrete_supports`), whose supports
    are placed from the parameters alone: joints every pitch from x = 0, fasteners at the
    offset after each joint and every spacing after it. The loads stand on nodes: inside an
    element the model's cubic interpolation misses the beam's local bending under the load,
    P a³b³/(3EIl³) (4.6e-4 of w with 0.1625 m elements, about 0.4 % at the default 0.325 m).
    ``half_length`` 15 m: the deflection has decayed to 1e-9 there, and the flexibility
    matrix (entries ~ L³/EI against 1/k) loses less to round-off than over a longer beam."""
    from ..references import beam_on_discrete_supports

    track = TrackParams(rigid_slab=True)
    fc = foundation_constants(track)
    pitch, spacing = track.slab_pitch, track.fastener_spacing
    x_fastener = 10 * pitch + track.fastener_offset + 4 * spacing
    out = []
    for frac in offset_fractions:
        x_load = x_fastener + frac * spacing
        model = fixed_track(track, x_load, half_length, element)
        model.static([load])
        nodes = model.x0 + element * np.arange(model.fem.n_nodes)
        near = np.abs(nodes - x_load) <= 3.0 + 1e-9
        lo, hi = x_load - half_length, x_load + half_length
        supports = np.arange(track.fastener_offset, hi, spacing)
        supports = supports[supports > lo]
        points = np.concatenate([[x_load], nodes[near]])
        # the flexibility method's beam runs from lo to hi: in its coordinates
        exact = beam_on_discrete_supports(fc["EI"], 2 * track.pad_stiffness, supports - lo, x_load - lo,
                                          points - lo, hi - lo, load)
        computed = np.concatenate([model.contact_response()["z"], model.u[model.fem.rail[near, 0]]])
        out.append({"fraction": frac, "x": points - x_load, "computed": computed, "exact": exact})
    fractions = np.linspace(0.0, 1.0, 41)  # the reference alone, under the load across a bay (plots)
    under = []
    for frac in fractions:
        lo = x_fastener + frac * spacing - half_length
        supports = np.arange(track.fastener_offset, lo + 2 * half_length, spacing)
        supports = supports[supports > lo]
        under.append(float(beam_on_discrete_supports(fc["EI"], 2 * track.pad_stiffness, supports - lo, half_length,
                                                     half_length, 2 * half_length, load)))
    return {"cases": out, "element": element, "bay": fractions, "under_load": np.array(under)}
