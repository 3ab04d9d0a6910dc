"""Verification computations: each function computes one quantity by the model and its
reference by an independent route (a closed form, a second method, a long fixed track, the
monolithic scheme, the fixed-point excitation method) and returns both, with the histories a
plot needs. No pass/fail here: :mod:`orchestrator.verification.suite` applies the tolerances, and tests
can call these functions with their own.

Units are SI throughout. "Rail" is the combined rail line (two rails as one, MODEL.md §1).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from fmu_track.model import SlabTrack
from fmu_track.parameters import MeshParams, TrackParams, WindowParams

from .references import TABLE2

G_ACC = 9.81
# Paper Table 2 (MODEL.md §3) is typed from the paper in references.TABLE2, so that the static
# load and the car's matrices are checked by hand.
P0 = (TABLE2["M_c"] / 4 + TABLE2["M_t"] / 2 + TABLE2["M_w"]) * G_ACC  # static wheelset load, N
SPEED = 350 / 3.6
CAR_OFFSETS = np.array([0.0, -2.5, -17.5, -20.0])  # paper car: wheelsets behind wheelset 1 (m)

# TB/T 3352-2014 vertical profile of Chinese ballastless track (MODEL.md §6): G(n) = A/n^k in
# mm²/(1/m) on [n_lo, n_hi). Written out here from the standard, independent of the generator.
CHINA_PIECES = ((0.005, 0.0187, 1.0544e-5, 3.3891), (0.0187, 0.0474, 3.5588e-3, 1.9271),
                (0.0474, 0.1533, 1.9784e-2, 1.3643), (0.1533, 0.5, 3.9488e-4, 3.4516))


# The long fixed reference track has plain (free) ends, far from the loads: no absorbing zones,
# whose dashpots would reach the loads on a track that does not move with them.
PLAIN_ENDS = {"absorbing_fraction": 0.0}


# -- helpers ------------------------------------------------------------------------------------
def moving_loads_history(track: SlabTrack, x_start, loads, speed: float, dt: float, steps: int,
                         record: str = "z") -> np.ndarray:
    """Constant ``loads`` moving at ``speed`` from the static start; rail ``record`` under each
    load after every step, shape (steps, loads)."""
    x_start = np.asarray(x_start, dtype=float)
    loads = np.asarray(loads, dtype=float)
    track.static(loads)
    history = np.empty((steps, loads.size))
    for n in range(steps):
        track.step(x_start + speed * dt * (n + 1), loads, dt)
        history[n] = track.contact_response()[record]
    return history


def rail_on_dense_pads(spacing: float) -> TrackParams:
    """Rail on pads over a rigid slab, pads every ``spacing`` m with Table 1's stiffness and
    damping per metre of track: a discrete approximation of a Winkler foundation."""
    scale = spacing / 0.65
    return TrackParams(rigid_slab=True, fastener_spacing=spacing, fastener_offset=spacing / 2,
                       slab_pitch=10 * spacing, pad_stiffness=60e6 * scale, pad_damping=75e3 * scale)


def foundation_constants(track: TrackParams) -> dict:
    """Winkler constants of the rail on pads: k, c per metre, EI, m of the combined rail line."""
    return {"k": 2 * track.pad_stiffness / track.fastener_spacing,
            "c": 2 * track.pad_damping / track.fastener_spacing,
            "EI": 2 * track.rail_E * track.rail_I, "m": 2 * track.rail_mass}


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
    from .references import layered_point_response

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
    from .references import layered_point_response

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
    from .references import layered_point_response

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
    from .references import slab_joint_response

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
    from .references import beam_on_discrete_supports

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


# -- vehicle ------------------------------------------------------------------------------------
def vehicle_harmonic_response(frequency: float, *, k_h: float = 1.2e9, amplitude: float = 1e-3,
                              speed: float = 97.0, dt: float = 5e-4, duration: float = 8.0,
                              settle: float = 5.0) -> dict:
    """The car on a rigid rail with a linear contact spring F = P0 + k_H(z_w − r), over
    r = A cos(2πx/λ) with λ = v/f: car-body acceleration amplitude from time stepping (a
    least-squares sine fit after ``settle`` s) against |ω² U_c| of U = (K + k_H SᵀS − ω²M +
    iωC)⁻¹ k_H Sᵀ r̂, the frequency-domain solution with M, C, K typed from Table 2
    (:func:`references.car_matrices_by_hand`, not the model's)."""
    from fmu_vehicle import Car, CarParams, Motion

    from .references import car_matrices_by_hand

    params = CarParams()
    M, C, K = car_matrices_by_hand()  # the reference's matrices, not the model's car_matrices
    S = np.eye(10)[6:]
    w, wavelength = 2 * np.pi * frequency, speed / frequency
    car = Car(params, Motion(speed=speed, x_start=3.0))
    static = car.static_loads
    phase = 2 * np.pi * car.wheelset_x(0.0) / wavelength
    U = np.linalg.solve(K + k_h * S.T @ S - w**2 * M + 1j * w * C, k_h * S.T @ (amplitude * np.exp(1j * phase)))
    expected = float(w**2 * abs(U[0]))
    n_steps = int(round(duration / dt))
    acc, t_end = np.empty(n_steps), np.arange(1, n_steps + 1) * dt
    j_az = car.output_names.index("carbody.az")
    for n in range(n_steps):
        car.predict(dt)
        z_free = car.wheelset_z(np.zeros(4))
        r = amplitude * np.cos(2 * np.pi * car.wheelset_x(t_end[n]) / wavelength)
        F = np.linalg.solve(np.eye(4) - k_h * car.compliance, static + k_h * (z_free - r))
        acc[n] = car.output_vector(F)[j_az]
        car.commit(F)
    tail = t_end > settle
    basis = np.column_stack([np.ones(tail.sum()), np.cos(w * t_end[tail]), np.sin(w * t_end[tail])])
    coef = np.linalg.lstsq(basis, acc[tail], rcond=None)[0]
    return {"computed": float(np.hypot(coef[1], coef[2])), "expected": expected, "t": t_end, "acc": acc}


def vehicle_frf(frequencies, *, k_h: float = 1.2e9, amplitude: float = 1e-3, speed: float = 97.0) -> np.ndarray:
    """Car-body acceleration amplitude of :func:`vehicle_harmonic_response`'s frequency-domain
    solution over an array of frequencies (for the plot)."""
    from fmu_vehicle import Car, CarParams, Motion

    from .references import car_matrices_by_hand

    params = CarParams()
    M, C, K = car_matrices_by_hand()  # the reference's matrices, not the model's car_matrices
    S = np.eye(10)[6:]
    x = Car(params, Motion(speed=speed, x_start=3.0)).wheelset_x(0.0)
    out = []
    for f in np.atleast_1d(frequencies):
        w = 2 * np.pi * f
        U = np.linalg.solve(K + k_h * S.T @ S - w**2 * M + 1j * w * C,
                            k_h * S.T @ (amplitude * np.exp(2j * np.pi * x * f / speed)))
        out.append(w**2 * abs(U[0]))
    return np.array(out)


# -- CCM against a long fixed track ---------------------------------------------------------------
def ccm_vs_fixed_moving_loads(distance: float = 300.0, fixed_length: float = 480.0, dt: float = 5e-4,
                              x_front: float = 40.0, with_doubled_buffer: bool = True,
                              reference_rear_m: float = 100.0) -> dict:
    """The paper car's four static loads at 350 km/h on the default slab track: CCM window
    against one fixed track covering the whole run, rail displacement under every load; and
    the CCM answer with the buffer L doubled. The fixed track starts ``reference_rear_m``
    behind the rear load (its buffer), so that its own rear end is far from the loads."""
    x = x_front + CAR_OFFSETS
    loads = np.full(4, P0)
    steps = int(distance / (SPEED * dt))
    cyclic = SlabTrack(x)
    z_cyclic = moving_loads_history(cyclic, x, loads, SPEED, dt, steps)
    fixed = SlabTrack(x, window=WindowParams(cyclic=False, fixed_track_length=fixed_length,
                                             buffer_length=reference_rear_m, **PLAIN_ENDS))
    z_fixed = moving_loads_history(fixed, x, loads, SPEED, dt, steps)
    out = {"distance": SPEED * dt * np.arange(1, steps + 1), "cyclic": z_cyclic, "fixed": z_fixed,
           "fixed_range": fixed.window_range,
           "shifts": cyclic.shifts, "buffer": cyclic.window.buffer_length}
    if with_doubled_buffer:
        doubled = SlabTrack(x, window=WindowParams(buffer_length=2 * WindowParams().buffer_length))
        out["doubled"] = moving_loads_history(doubled, x, loads, SPEED, dt, steps)
    return out


# -- coupled runs -------------------------------------------------------------------------------
def run_scenario(scenario, folder: Path) -> dict:
    """Run a scenario into ``folder`` (in this process; FMU schemes need the caller to leave
    with os._exit, as the vtim command does) and return its recorded histories."""
    import h5py

    from ..run import run

    summary = run(scenario, Path(folder), progress=False)
    with h5py.File(Path(folder) / "results.h5", "r") as f:
        if not f.attrs["complete"]:
            raise RuntimeError(f"run in {folder} is incomplete")
        data = {name: f[name][:] for name in ("t", "x", "force", "rail_z", "carbody_az")}
    data["summary"] = summary
    return data


def scenario_toml(scenario) -> str:
    """The scenario as a TOML file for ``vtim run`` (docs/scenario.md)."""
    import tomli_w

    return tomli_w.dumps(scenario.to_dict())


def run_scenarios_in_parallel(jobs: list, timeout: float | None = None) -> list[dict]:
    """Run several (scenario, folder) pairs at once, each with ``vtim run`` in its own process
    (for long runs on a machine with more than one core), and return their histories as
    :func:`run_scenario` does."""
    import subprocess
    import sys

    import h5py

    procs = []
    for scenario, folder in jobs:
        folder = Path(folder)
        folder.parent.mkdir(parents=True, exist_ok=True)
        toml = folder.parent / f"{folder.name}.toml"
        toml.write_text(scenario_toml(scenario))
        log = open(folder.parent / f"{folder.name}.log", "w")
        procs.append((subprocess.Popen([sys.executable, "-m", "orchestrator.cli", "run", str(toml), "--out", str(folder),
                                        "--no-progress"], stdout=log, stderr=subprocess.STDOUT), folder, log))
    out = []
    for proc, folder, log in procs:
        status = proc.wait(timeout=timeout)
        log.close()
        if status != 0:
            tail = (folder.parent / f"{folder.name}.log").read_text()[-2000:]
            raise RuntimeError(f"vtim run into {folder} exited with {status}: {tail}")
        import json

        with h5py.File(folder / "results.h5", "r") as f:
            data = {name: f[name][:] for name in ("t", "x", "force", "rail_z", "carbody_az")}
        data["summary"] = json.loads((folder / "summary.json").read_text())
        out.append(data)
    return out


def read_run(folder: Path) -> dict:
    """The histories of a run folder, complete or not (an interrupted run keeps what it
    recorded); ``complete`` says which, ``summary`` is None when the run did not finish."""
    import json

    import h5py

    folder = Path(folder)
    with h5py.File(folder / "results.h5", "r") as f:
        data = {name: f[name][:] for name in ("t", "x", "force", "rail_z", "carbody_az")}
        data["complete"] = bool(f.attrs["complete"])
    summary = folder / "summary.json"
    data["summary"] = json.loads(summary.read_text()) if summary.exists() else None
    return data


def coupled_scenario(**changes):
    """The default scenario (paper car and track, 350 km/h, Chinese spectrum, seed 1) without
    plots, with ``changes``."""
    from ..scenario import Scenario

    return replace(Scenario(plots=False), **changes)


def harmonic_amplitudes(samples: np.ndarray, periods: int) -> np.ndarray:
    """Amplitudes of harmonics 1, 2, … (rows) of a signal sampled evenly over a whole number of
    its ``periods`` (first axis: time): DFT bin ``periods``·k is harmonic k, with no leakage."""
    spectrum = np.abs(np.fft.rfft(samples, axis=0)) * 2 / samples.shape[0]
    return spectrum[periods::periods]


def perfect_rail_at_speed(folder: Path, *, element_length: float, steps_per_pitch: int, duration: float,
                          settle: float) -> dict:
    """The paper car on a perfect rail at 350 km/h from the static start (monolithic), with
    Δt a whole fraction of the time to pass one slab pitch. Returns the deviation F/P₀ − 1
    per wheelset, and over whole pitches after ``settle`` its mean and the amplitude of each
    harmonic of the slab-pitch passing frequency v/pitch (the fastener passing v/spacing is
    harmonic pitch/spacing): a perfect rail on discrete supports is a periodic excitation."""
    track = TrackParams()
    dt = track.slab_pitch / SPEED / steps_per_pitch
    scenario = coupled_scenario(duration_s=duration, dt_s=dt, irregularity={"type": "none"},
                                track_parameters={"element_length": element_length})
    run = run_scenario(scenario, folder)
    deviation = run["force"] / np.asarray(run["summary"]["static_wheelset_load_N"]) - 1
    steady = np.flatnonzero(run["t"] >= settle - 1e-12)
    pitches = steady.size // steps_per_pitch
    if pitches < 1:
        raise ValueError(f"duration {duration} s leaves less than one slab pitch after settle = {settle} s")
    window = deviation[steady[: pitches * steps_per_pitch]]
    amplitude = harmonic_amplitudes(window, pitches)
    return {"t": run["t"], "x": run["x"][:, 0], "deviation": deviation, "dt": dt, "mean": window.mean(axis=0),
            "frequency": np.arange(1, amplitude.shape[0] + 1) * SPEED / track.slab_pitch, "amplitude": amplitude,
            "fastener_harmonic": round(track.slab_pitch / track.fastener_spacing), "pitches": pitches,
            "steady_peak": float(np.max(np.abs(window))), "start_peak": float(np.max(np.abs(deviation[: steady[0]]))),
            "wall_time_s": run["summary"]["wall_time_s"]}


UNDAMPED_TRACK = {"pad_damping": 0.0, "mortar_damping": 0.0, "subgrade_damping": 0.0, "joint_damping": 0.0,
                  "absorbing_damping": 0.0,
                  "rho_infinity": 1.0}  # the paper's Newmark: no numerical damping either


def undamped_energy_history(dt: float, duration: float, wheelset_velocity: float) -> dict:
    """The standing paper car on the paper track, both without damping, on a perfect rail
    (monolithic Newmark + Newton on the Hertz contact), started from static equilibrium with
    wheelset 1 moving down at ``wheelset_velocity``. Returns the total energy at every step,

        E = E_vehicle + E_track + Σ V_Hertz(δ) − Σ P₀ z_wheel,

    (kinetic and strain energy of each, the contact's elastic energy, the static loads'
    potential; z positive down, from static equilibrium for the car), which the continuous
    system conserves (dE/dt = ż_w(P₀ − F) + ż_r F + F(ż_w − ż_r) − P₀ż_w = 0). Newmark's
    average acceleration conserves a linear system's energy exactly; with the contact force
    taken at the step ends (trapezoidal work on a non-linear spring) the drift, (E − E(0)) as a part
    of the initial kinetic energy, is O(Δt²)."""
    from fmu_track.contact import Hertz

    from ..coupling.driver import Coupler
    from ..excitation import none
    from ..run import _monolithic_cores

    scenario = coupled_scenario(speed_m_s=0.0, duration_s=duration, dt_s=dt, x_start_m=30.0,
                                irregularity={"type": "none"}, vehicle_parameters={"c_p": 0.0, "c_s": 0.0},
                                track_parameters=UNDAMPED_TRACK)
    hertz = Hertz(scenario.wheel_radius_m)
    (vehicle, track), _ = _monolithic_cores(scenario)
    coupler = Coupler("monolithic", hertz, none(), dt, cores=(vehicle, track))
    state = vehicle.get_state()
    state["v"] = wheelset_velocity * vehicle.S[0]
    vehicle.set_state(state)
    kinetic = vehicle.energy()  # at static equilibrium: all of it kinetic
    loads = vehicle.static_loads

    def energy() -> float:
        wheel, rail = vehicle.wheelset_z(loads), track.contact_response()["z"]  # committed states
        delta = coupler.gap(wheel, rail, 0.0)
        return vehicle.energy() + track.energy() + float(np.sum(hertz.potential(delta)) - loads @ wheel)

    steps = round(duration / dt)
    E, force = np.empty(steps + 1), np.empty((steps + 1, loads.size))
    E[0], force[0] = energy(), loads
    for k in range(steps):
        coupler.step(k, record=False)
        E[k + 1], force[k + 1] = energy(), coupler.force
    return {"t": dt * np.arange(steps + 1), "E": E, "initial_kinetic": kinetic, "drift": (E - E[0]) / kinetic,
            "force": force / loads}


def chinese_octave_targets(edges) -> np.ndarray:
    """∫G dn (m²) of the TB/T 3352 spectrum over each [lo, hi) in ``edges`` (cycles/m), in
    closed form: ∫A n^-k dn = A (hi^(1-k) − lo^(1-k))/(1 − k) on each piece."""
    out = []
    for lo, hi in edges:
        total = 0.0
        for a, b, A, k in CHINA_PIECES:
            l, h = max(lo, a), min(hi, b)
            if h > l:
                total += A * (h ** (1 - k) - l ** (1 - k)) / (1 - k)
        out.append(total * 1e-6)  # mm² → m²
    return np.array(out)


def octaves(n_lo: float, n_hi: float) -> list[tuple[float, float]]:
    """Octave bands from ``n_lo`` upwards, the last one cut at ``n_hi``."""
    edges = [n_lo]
    while edges[-1] * 2 < n_hi * 0.999:
        edges.append(edges[-1] * 2)
    return list(zip(edges, edges[1:] + [n_hi]))


def psd_ensemble(seeds, length: float, dx: float, segment: float, generator: str = "cosine-sum") -> dict:
    """Ensemble-average Welch PSD of Chinese-spectrum samples from the generator (and each
    sample's, ``G_each``, for the spread across samples), and the mean square of the samples.
    ``generator``: "cosine-sum" (``generate_profile``) or "blocks" (the :class:`BlockProfile`
    that ``vtim run`` uses, read every ``dx``)."""
    from .. import excitation as irr
    from ..results.statistics import welch_psd

    if generator == "blocks":
        x = np.arange(0.0, length, dx)
        samples = [irr.BlockProfile("china-ballastless", seed=s).at(x) for s in seeds]
    else:
        samples = [irr.generate_profile("china-ballastless", length, dx, seed=s).r for s in seeds]
    each = [welch_psd(r, 1.0 / dx, nperseg=int(round(segment / dx))) for r in samples]
    n, g_each = each[0][0], np.array([g for _, g in each])
    return {"n": n, "G": g_each.mean(axis=0), "G_each": g_each,
            "mean_square": float(np.mean([np.mean(r**2) for r in samples]))}


def octave_powers(n: np.ndarray, g: np.ndarray, bands) -> np.ndarray:
    """Σ G Δn of a PSD estimate over each band [lo, hi)."""
    dn = n[1] - n[0]
    return np.array([g[(n >= lo) & (n < hi)].sum() * dn for lo, hi in bands])


# -- rail acceleration: the moving window against a long fixed track ----------------------------------
def acceleration_spectrum(az: np.ndarray, dt: float) -> dict:
    """σ of a rail-acceleration record (its mean removed) and how its variance splits at
    0.8 × Nyquist: ``high`` = variance above (m²/s⁴), from the periodogram (Parseval)."""
    a = np.asarray(az, dtype=float) - np.mean(az)
    power = np.abs(np.fft.rfft(a)) ** 2
    f = np.fft.rfftfreq(a.size, dt)
    variance = float(np.var(a))
    return {"sigma": math.sqrt(variance), "high": variance * float(power[f >= 0.4 / dt].sum() / power.sum())}


def rail_acceleration_runs(folder: Path, *, distance: float, dt: float, fixed_track_m: float,
                           reference_rear_m: float, start_m: float) -> dict:
    """The default coupled case (monolithic) with the cyclic window against a long fixed track,
    rail acceleration under wheelset 1 after ``start_m``. Runs: window and fixed track with
    the defaults, and with the paper's Newmark (ρ∞ = 1); the window at Δt/2 and with the buffer
    L doubled; and the window as it was before issue 14 (Newmark, the absorbing zones' dashpots
    equal on every layer). Returns per run the records (x, az, force, rail_z of every
    wheelset, dt) and the :func:`acceleration_spectrum` of the acceleration."""
    import h5py

    newmark = {"rho_infinity": 1.0}
    fixed = {"cyclic": False, "fixed_track_length": fixed_track_m, "buffer_length": reference_rear_m, **PLAIN_ENDS}
    variants = {"window": ({}, dt), "fixed track": (fixed, dt), "window, Δt/2": ({}, dt / 2),
                "window, L × 2": ({"buffer_length": 2 * WindowParams().buffer_length}, dt),
                "window, Newmark": (newmark, dt), "fixed track, Newmark": ({**fixed, **newmark}, dt),
                "window, Newmark, equal dashpots": ({**newmark, "absorbing_by_mass": False}, dt)}
    out = {}
    for k, (name, (params, step)) in enumerate(variants.items()):
        run_folder = Path(folder) / f"run{k}"
        run_scenario(coupled_scenario(distance_m=distance, coupling="monolithic", dt_s=step, track_parameters=params),
                     run_folder)
        with h5py.File(run_folder / "results.h5", "r") as f:
            x, az = f["x"][:, 0], f["rail_az"][:, 0]
            record = {"x": x, "az": az, "force": f["force"][:], "rail_z": f["rail_z"][:], "dt": step}
        after = x - x[0] >= start_m
        record.update(acceleration_spectrum(az[after], step))
        out[name] = record
    return out


# -- the whole coupled system in the frequency domain ------------------------------------------------
@dataclass(frozen=True)
class RampedHarmonic:
    """r(s) = amplitude·w(s − start)·cos(2πs/wavelength) (m): a harmonic irregularity that rises
    from 0 at s = ``start`` to its full amplitude over ``ramp`` m (w: raised cosine), so that
    a fixed-point run starts at rest and excites the slow car-body modes only a little."""

    amplitude: float
    wavelength: float
    start: float
    ramp: float

    def at(self, s):
        s = np.asarray(s, dtype=float)
        rise = np.clip((s - self.start) / self.ramp, 0.0, 1.0)
        return self.amplitude * 0.5 * (1 - np.cos(np.pi * rise)) * np.cos(2 * np.pi * s / self.wavelength)


def _standing_car_on_track(dt: float):
    """(scenario, car core, track core, the frequency-domain model (car M, C, K typed from
    Table 2; the track's assembled M, C, K; each contact's rail DOFs and shape functions; the
    linearised Zhai stiffness per wheelset)) of the paper car standing on the paper track."""
    from ..run import _monolithic_cores
    from .references import car_matrices_by_hand, zhai_linear_contact_stiffness

    scenario = coupled_scenario(speed_m_s=0.0, duration_s=1.0, dt_s=dt, x_start_m=30.0, irregularity={"type": "none"})
    (vehicle, track), _ = _monolithic_cores(scenario)
    geo, fem = track.geometry, track.fem
    n = vehicle.n_wheelsets
    model = {"car": car_matrices_by_hand(), "track": (fem.M, fem.C, fem.K),
             "rails": [(geo.dofs[j], geo.N[j]) for j in range(n)], "wheels": np.arange(6, 10),
             "stiffness": [zhai_linear_contact_stiffness(P0, scenario.wheel_radius_m)] * n}
    return scenario, vehicle, track, model


def coupled_harmonic_response(frequency: float, *, steps_per_period: int, amplitude: float = 1e-6,
                              speed: float = SPEED, ramp_s: float = 0.2, settle_s: float = 0.2,
                              fit_periods: int = 20) -> dict:
    """The paper car standing on the paper track (fixed point: the irregularity moves under it
    at ``speed``), Hertz contact, over a harmonic irregularity of ``amplitude`` at
    ``frequency`` (wavelength speed/frequency), Δt = 1/(frequency·steps_per_period): the
    steady contact-force amplitudes (complex, per wheelset) from time stepping (monolithic:
    the default integrators and Newton on the Hertz law; a least-squares fit of a constant
    and the harmonic over ``fit_periods`` whole periods after every wheelset's ramp and
    ``settle_s``), against the frequency-domain solution of the same car (M, C, K typed from
    Table 2, :func:`references.car_matrices_by_hand`) and track (its assembled M, C, K) joined
    by Zhai's contact law linearised at the static load (:func:`references.coupled_receptance`)."""
    from fmu_track.contact import Hertz

    from ..coupling.driver import Coupler
    from .references import coupled_receptance

    dt = 1.0 / (frequency * steps_per_period)
    scenario, vehicle, track, model = _standing_car_on_track(dt)
    x = vehicle.wheelset_x(0.0)
    wavelength = speed / frequency
    irregularity = RampedHarmonic(amplitude, wavelength, float(np.max(x)), ramp_s * speed)
    coupler = Coupler("monolithic", Hertz(scenario.wheel_radius_m), irregularity, dt, cores=(vehicle, track),
                      irregularity_speed=speed)
    start = (float(np.max(x) - np.min(x)) / speed + ramp_s + settle_s)
    first = int(math.ceil(start * frequency)) * steps_per_period  # the fit starts on a whole period
    steps = first + fit_periods * steps_per_period
    force = np.empty((steps - first, x.size))
    for k in range(steps):
        data = coupler.step(k, record=k >= first)
        if data is not None:
            force[k - first] = data.force
    w = 2 * math.pi * frequency
    t = dt * np.arange(first + 1, steps + 1)
    basis = np.column_stack([np.ones(t.size), np.cos(w * t), np.sin(w * t)])
    coef = np.linalg.lstsq(basis, force, rcond=None)[0]
    computed = coef[1] - 1j * coef[2]  # F(t) − F̄ = Re(F̂ e^{iωt})

    expected = coupled_receptance(r_hat=amplitude * np.exp(2j * math.pi * x / wavelength), frequency=frequency,
                                  **model)
    return {"computed": computed, "expected": expected, "dt": dt, "t": t, "force": force,
            "error": float(np.max(np.abs(computed - expected)) / np.max(np.abs(expected)))}


def coupled_frf(frequencies, *, amplitude: float = 1e-6, speed: float = SPEED) -> np.ndarray:
    """Contact-force amplitudes |F̂| per wheelset (rows: frequencies) of
    :func:`coupled_harmonic_response`'s frequency-domain solution (for the plot)."""
    from .references import coupled_receptance

    _, vehicle, _, model = _standing_car_on_track(1e-4)
    x = vehicle.wheelset_x(0.0)
    return np.array([np.abs(coupled_receptance(r_hat=amplitude * np.exp(2j * math.pi * x * f / speed), frequency=f,
                                               **model)) for f in np.atleast_1d(frequencies)])
