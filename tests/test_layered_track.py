"""The layered slab track (rail, pads, slab, CA mortar, CSL, subgrade), its slab joints and the
position of the load, against references that do not use the model's assembly
(orchestrator.verification.references): the wavenumber solution on continuous layers, semi-infinite
slabs on a Winkler foundation, a beam on discrete elastic supports.

Each tolerance is a few times the error achieved (stated beside it), so that a value of Table 1
off by a few per cent fails at least one test here (see
test_every_track_value_moves_a_checked_figure_beyond_its_tolerance and benchmarks/mutation.py).
"""
from dataclasses import replace

import numpy as np
import pytest

from orchestrator.verification import experiments as vc, references as tr

# Error achieved (commit of this file) -> tolerance; one line of reason each.
STATIC_TOL = 5e-6  # achieved 9e-7: pads every 0.1 m instead of a continuous layer
MORTAR_TOL = 5e-5  # achieved 1e-5 on slab − CSL (the mortar's compression, 9 % of the CSL deflection)
HARMONIC_TOL = 2e-4  # achieved 5e-5: waves reflected from the ends of the 160 m track, discrete pads
MOVING_TOL = 3e-4  # achieved 7e-5: the start transient left in the 20 m average, window shifts, pads
JOINT_TOL = 3e-5  # achieved 1.1e-5: 0.08 m elements, the P-STE's partial mortar cover
POSITION_TOL = 1e-8  # achieved 6e-10 (3.8e-9 at 0.08 m elements): both exact on nodes; round-off

HARMONIC_HZ = (17.0, 40.0, 112.0, 200.0)  # CSL-on-subgrade bounce, between, slab on mortar, rail on pads


def _worst(computed, exact):
    return float(np.max(np.abs(np.asarray(computed) / np.asarray(exact) - 1)))


# -- continuous layers: the wavenumber solution ----------------------------------------------------
def test_wavenumber_solution_reduces_to_the_beam_on_elastic_foundation():
    """With slab and CSL made rigid and fixed, the layered integral is Hetényi's Pβ/(2k)."""
    track = vc.layered_track_with_dense_pads(slab_E=3.5e20, csl_E=4.2e20, mortar_stiffness=1e16,
                                             subgrade_stiffness=1e16)
    fc = tr.layer_constants(track)
    k, EI = fc["k"][0], fc["EI"][0]
    beta = (k / (4 * EI)) ** 0.25
    w = tr.layered_point_response(track, 1e5)
    assert w[0].real == pytest.approx(1e5 * beta / (2 * k), rel=1e-7)


def test_layered_static_deflection_matches_the_wavenumber_solution():
    res = vc.layered_static()
    assert _worst(res["computed"], res["exact"]) < STATIC_TOL
    assert res["mortar"][0] == pytest.approx(res["mortar"][1], rel=MORTAR_TOL)


def test_layered_receptance_matches_the_wavenumber_solution():
    """A standing harmonic load on the rail: the assembled M, C, K in the frequency domain
    against the integral, rail, slab and CSL, amplitude and phase (complex ratio)."""
    res = vc.layered_harmonic(HARMONIC_HZ)
    for f, computed, exact in zip(res["frequencies"], res["computed"], res["exact"]):
        assert _worst(computed, exact) < HARMONIC_TOL, f"{f} Hz"


def test_layered_moving_load_matches_the_wavenumber_steady_state():
    """A constant load at 350 km/h stepped by Newmark over the cyclic window (9 shifts)."""
    res = vc.layered_moving_load()
    assert res["shifts"] >= 5
    assert _worst(res["mean"], res["exact"]) < MOVING_TOL


def _layer_figures(track):
    """What the tests above compare, from the reference alone (for the sensitivity check)."""
    static = tr.layered_point_response(track)
    harmonic = [tr.layered_point_response(track, frequency=f) for f in HARMONIC_HZ]
    moving = tr.layered_point_response(track, speed=vc.SPEED)
    return static, harmonic, moving


LAYER_VALUES = ["rail_E", "rail_mass", "pad_stiffness", "pad_damping", "slab_E", "slab_mass",
                "mortar_stiffness", "mortar_damping", "csl_E", "csl_mass", "subgrade_stiffness",
                "subgrade_damping"]


@pytest.fixture(scope="module")
def table1_figures():
    return _layer_figures(vc.layered_track_with_dense_pads())


@pytest.mark.parametrize("name", LAYER_VALUES)
def test_every_track_value_moves_a_checked_figure_beyond_its_tolerance(name, table1_figures):
    """A layer's stiffness, mass or damping 3 % off moves at least one figure that the tests
    above check by more than three times that test's tolerance: none can be wrong unseen."""
    track, base = vc.layered_track_with_dense_pads(), table1_figures
    off = _layer_figures(replace(track, **{name: 1.03 * getattr(track, name)}))
    margins = [_worst(off[0], base[0]) / STATIC_TOL,
               max(_worst(a, b) for a, b in zip(off[1], base[1])) / HARMONIC_TOL,
               _worst(off[2].real, base[2].real) / MOVING_TOL]
    assert max(margins) > 3, margins


# -- slab joints ---------------------------------------------------------------------------------------
def test_open_joint_slab_end_is_a_semi_infinite_beam():
    """k_ss = 0: the loaded slab is a semi-infinite beam on the mortar with a free end (and an
    unsupported overhang of half the gap); the slab across the joint carries nothing."""
    res = vc.slab_joint(vc.joint_track(joint_stiffness=0.0, joint_damping=0.0))
    assert _worst(res["computed"][:2], res["exact"][:2]) < JOINT_TOL
    assert abs(res["computed"][2]) < 1e-5 * abs(res["computed"][0])  # 5e-7: the rail's residual bending


def test_open_joint_reference_is_hetenyis_end_load():
    """The semi-infinite reference itself: a load at the free end deflects it by 2Pβ/k."""
    k, EI = 1250e6, 3.5e10 * 6.69e-4
    beta = (k / (4 * EI)) ** 0.25
    w, tip = tr.free_end_beam(0.0, 1.0, k, EI, tip_force=1e5)
    assert complex(w(0.0)).real == pytest.approx(2e5 * beta / k, rel=1e-12)
    assert tip == complex(w(0.0))  # no overhang
    s = np.linspace(0.0, 3.0, 7)
    np.testing.assert_allclose(w(s).real, 2e5 * beta / k * np.exp(-beta * s) * np.cos(beta * s), rtol=1e-12, atol=1e-18)


@pytest.mark.parametrize("frequency", [0.0, 80.0])
def test_joint_shear_spring_and_damper_match_two_coupled_semi_infinite_slabs(frequency):
    """Table 1's joint (k_ss, c_ss, 0.07 m gap), static and at 80 Hz (below the slab-on-mortar
    resonance, where slab mass, mortar damping and c_ss all count): under the load and at
    both slab ends, complex amplitudes."""
    res = vc.slab_joint(frequency=frequency)
    assert _worst(res["computed"], res["exact"]) < JOINT_TOL


def test_stiff_joint_approaches_the_continuous_slab():
    """Gap 0, shear and bending springs growing 100× at a time: the difference from the
    continuous slab falls about as 1/k (by more than 50× per step) to below 2e-5."""
    res = vc.joint_to_continuous([1e9, 1e11, 1e13])
    diff = np.abs(res["jointed"] / res["continuous"] - 1)
    assert np.all(diff[1:] < diff[:-1] / 50) and diff[-1] < 2e-5
    assert diff[0] > 1e-2  # a soft joint is not the continuous slab


# -- where the load is applied ----------------------------------------------------------------------
def test_load_position_matches_a_beam_on_discrete_supports():
    """Rail on pads, rigid slab: under the load and at every node within ±3 m, for a load on a
    fastener, a quarter and half a spacing past it; the three differ by about 2 %."""
    res = vc.load_position((0.0, 0.25, 0.5))
    under = []
    for case in res["cases"]:
        assert _worst(case["computed"], case["exact"]) < POSITION_TOL, case["fraction"]
        under.append(case["computed"][0])
    assert under[2] / under[0] - 1 > 0.01  # mid-span is softer than on a fastener


def test_nodal_rail_displacements_are_symmetric_about_a_load_on_a_fastener():
    """Read straight from the nodal DOFs at their positions: equal at equal distances either side."""
    case = vc.load_position((0.0,))["cases"][0]
    x, z = case["x"][1:], case["computed"][1:]
    order = np.argsort(x)
    x, z = x[order], z[order]
    np.testing.assert_allclose(x, -x[::-1], atol=1e-9)
    np.testing.assert_allclose(z, z[::-1], rtol=1e-10)
    assert z[np.argmin(np.abs(x))] == pytest.approx(case["computed"][0], rel=1e-12)  # the load's node


def _joint_figures(track, frequency=80.0):
    """The reference values the joint test checks at 80 Hz (loaded slab, both slab ends)."""
    w = 2 * np.pi * frequency
    foundation = track.mortar_stiffness + 1j * w * track.mortar_damping - track.slab_mass * w * w
    h = track.joint_gap / 2
    res = tr.slab_joint_response(1e5, track.fastener_offset - h, foundation, track.slab_E * track.slab_I,
                                 track.joint_stiffness + 1j * w * track.joint_damping, h)
    return np.array([res["under_load"], res["loaded_tip"], res["unloaded_tip"]])


@pytest.mark.parametrize("name", ["joint_stiffness", "joint_damping", "joint_gap", "slab_mass", "mortar_damping",
                                  "slab_E", "mortar_stiffness"])
def test_every_joint_value_moves_the_joint_check_beyond_its_tolerance(name):
    track = vc.joint_track()
    base = _joint_figures(track)
    off = _joint_figures(replace(track, **{name: 1.03 * getattr(track, name)}))
    assert _worst(off, base) > 3 * JOINT_TOL


def test_a_load_inside_an_element_misses_only_the_local_bending_under_it():
    """Off the nodes, the nodal values stay exact (the rail has no foundation inside an
    element) and the interpolated deflection under the load falls short of the beam's by the
    clamped-beam term P a³b³/(3EIl³) (Euler–Bernoulli, load at a, b from the element ends)."""
    element = 0.1625
    res = vc.load_position((0.125, 0.3), element=element)  # mid-element, and 0.0325 m into one
    EI = 2 * 2.1e11 * 3.09e-5
    for case, a in zip(res["cases"], (0.08125, 0.195 - element)):
        b = element - a
        nodal = slice(1, None)
        assert _worst(case["computed"][nodal], case["exact"][nodal]) < POSITION_TOL
        local = 1e5 * a**3 * b**3 / (3 * EI * element**3)
        assert case["exact"][0] - case["computed"][0] == pytest.approx(local, rel=1e-5)
