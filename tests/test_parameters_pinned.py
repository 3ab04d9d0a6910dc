"""The defaults are the paper's values (Xu, Chen & Zhai 2017, Appendix Tables 1 and 2, quoted
below as the extracted text reads), and the choices MODEL.md documents as assumptions are the
ones the code makes. A changed default fails here, with its source beside it."""
import pytest

from fmu_track.contact import Hertz
from fmu_track.parameters import MeshParams, TrackParams, WindowParams
from fmu_vehicle import CarParams
from fmu_vehicle.parameters import PAPER_SPEED
from orchestrator.scenario import Scenario
from orchestrator.verification.references import TABLE2

# Appendix Table 1, "Discontinuous slab track properties" (per rail where the paper means a rail)
TABLE1 = {
    "rail_E": 2.1e11,  # "Rail Elastic modulus 2.1×10^11 N/m2 Er"
    "rail_I": 3.09e-5,  # "Sectional moment of inertia 3.09×10^-5 m4 Ir"
    "rail_mass": 60.8,  # "Mass per unit length 60.8 kg/m mr"
    "fastener_spacing": 0.65,  # "Fastening system Fastening space 0.65 m LF"
    "pad_stiffness": 60e6,  # "Railpad stiffness 60 MN/m krs"
    "pad_damping": 75e3,  # "Railpad damping 75 kN·s/m crs"
    "slab_pitch": 6.5,  # "Track slabs Slab length 6.5 m Ls"
    "slab_E": 3.5e10,  # "Elastic modulus 3.5×10^10 N/m2 Es"
    "slab_I": 6.69e-4,  # "Sectional moment of inertia 6.69×10^-4 m4 Is"
    "slab_mass": 2500.0,  # "Mass per unit length 2500 kg/m ms"
    "mortar_stiffness": 1250e6,  # "CA stiffness 1250 MN/m ksc" (per metre of track: N/m²)
    "mortar_damping": 83e3,  # "CA damping 83 kN·s/m csc"
    "csl_E": 4.2e10,  # "Concrete supporting layer Elastic modulus 4.2×10^10 N/m2 Ec"
    "csl_I": 3.2e-3,  # "Sectional moment of inertia 3.2×10^-3 m4 Ic"
    "csl_mass": 2500.0,  # "Mass per unit length 2500 kg/m mc"
    "subgrade_stiffness": 60e6,  # "Subgrade Stiffness 60 MN/m kcs"
    "subgrade_damping": 90e3,  # "Damping 90 kN·s/m ccs"
}

# Appendix Table 2, "Vehicle properties"
PAPER_TABLE2 = {
    "M_c": 31994.0,  # "Car body mass/kg 31.994×10^3 Mc"
    "M_t": 3333.0,  # "Bogie mass/kg 3.333×10^3 Mt"
    "M_w": 1650.0,  # "Wheelset mass/kg 1.65×10^3 Mw"
    "J_c": 2.1e6,  # "Mass moment of inertia of the car body/(kg·m2) 2.1×10^6 Jc"
    "J_t": 3.2e3,  # "Mass moment of inertia of the bogie/(kg·m2) 3.2×10^3 Jt"
    "k_p": 2.36e6,  # "Primary suspension stiffness/(MN/m) 2.36 kp"
    "c_p": 80e3,  # "Primary suspension damping/(kN·s/m) 80 cp"
    "k_s": 0.8e6,  # "Secondary suspension stiffness/(MN/m) 0.8 ks"
    "c_s": 100e3,  # "Secondary suspension damping/(kN·s/m) 100 cs"
    "l_c": 8.75,  # "Distance between bogies center/m 8.75 Lc" (half of it, MODEL.md §3)
    "l_t": 1.25,  # "Distance between wheelsets center in a bogie/m 1.25 Lt" (half, MODEL.md §3)
}


@pytest.mark.parametrize("name", sorted(TABLE1))
def test_track_defaults_are_table_1(name):
    assert getattr(TrackParams(), name) == TABLE1[name]


@pytest.mark.parametrize("name", sorted(PAPER_TABLE2))
def test_car_defaults_and_the_reference_values_are_table_2(name):
    assert getattr(CarParams(), name) == PAPER_TABLE2[name]
    assert TABLE2[name] == PAPER_TABLE2[name]  # what the independent references are built from


def test_static_wheelset_load_from_table_2():
    """MODEL.md §3: P₀ = (M_c/4 + M_t/2 + M_w)·g ≈ 111 kN."""
    t = PAPER_TABLE2
    assert (t["M_c"] / 4 + t["M_t"] / 2 + t["M_w"]) * 9.81 == pytest.approx(111.0e3, rel=1e-3)
    assert CarParams().g == 9.81


def test_documented_assumptions_are_the_code_defaults():
    """Values not in the paper, chosen in MODEL.md §2–§5 (and docs/model.md) and exposed as
    parameters: pinned with the place that states them."""
    track = TrackParams()
    # MODEL.md §2: "slab pitch 6.5 m = 10 fastener spacings (slab length includes its share of
    # the gap), joint gap 0.07 m, k_ss = 1.0e7 N/m, c_ss = 1.0e4 N·s/m"
    assert track.slab_pitch == 10 * track.fastener_spacing
    assert (track.joint_gap, track.joint_stiffness, track.joint_damping) == (0.07, 1.0e7, 1.0e4)
    # fmu_track/parameters.py: "first fastener half a spacing after a joint"; the joint carries
    # shear only (the paper's joint), and the jointed model is the default (paper §2.3)
    assert track.fastener_offset == track.fastener_spacing / 2
    assert track.joint_bending_stiffness == 0.0
    assert not track.continuous_slab and not track.rigid_slab
    # MODEL.md §3: "Wheel radius (not in the paper): 0.43 m. Speed in the paper: 350 km/h."
    assert CarParams().wheel_radius == 0.43 == Hertz().wheel_radius == Scenario().wheel_radius_m
    assert PAPER_SPEED == Scenario().speed_m_s == 350 / 3.6
    # MODEL.md §4: G = 4.57e-8·R^−0.149 m/N^{2/3}, per wheelset two wheels; δ₀ ≈ 0.09 mm and a
    # linearised stiffness ≈ 1.2e9 N/m per wheel at the static load
    hertz = Hertz()
    assert hertz.G == pytest.approx(4.57e-8 * 0.43**-0.149, rel=1e-14) and hertz.wheels == 2
    p0 = 111.0e3
    delta0 = float(hertz.compression(p0))
    # by hand: δ₀ = G (P₀/2)^{2/3} = 0.0754 mm per wheel; MODEL.md rounds it loosely to "≈ 0.09 mm"
    assert delta0 == pytest.approx(4.57e-8 * 0.43**-0.149 * (p0 / 2) ** (2 / 3), rel=1e-12)
    assert 0.07e-3 < delta0 < 0.09e-3
    assert float(hertz.stiffness(delta0)) / 2 == pytest.approx(1.2e9, rel=0.1)
    # MODEL.md §5: default Δt = 1e-4 s
    assert Scenario().dt_s == 1e-4
    # docs/model.md: element length half a fastener spacing; the CCM cycle one slab pitch and the
    # buffer L = 26 m (converged: tests/test_track.py)
    assert MeshParams().element_length == track.fastener_spacing / 2
    assert WindowParams().cycle_length == track.slab_pitch and WindowParams().buffer_length == 26.0
