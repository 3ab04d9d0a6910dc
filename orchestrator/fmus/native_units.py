"""Units and descriptions of the native FMUs' variables, for their FMI 3.0 descriptions
(``/work/shared/INTERFACE.md``; the parameter dataclasses' fields: fmu_track/parameters.py,
fmu_track/contact.py, fmu_vehicle/parameters.py; paper Table 1 and 2). Keyed by the FMI 3.0
name: an array's name without its indices (``wheelset.compliance``)."""
from __future__ import annotations

import re

BASE_UNITS = {
    "m": {"m": "1"}, "kg": {"kg": "1"}, "s": {"s": "1"}, "rad": {"rad": "1"}, "N": {"kg": "1", "m": "1", "s": "-2"},
    "m/s": {"m": "1", "s": "-1"}, "m/s2": {"m": "1", "s": "-2"}, "m/N": {"kg": "-1", "s": "2"},
    "N/m": {"kg": "1", "s": "-2"}, "N.s/m": {"kg": "1", "s": "-1"}, "N/m2": {"kg": "1", "m": "-1", "s": "-2"},
    "N.s/m2": {"kg": "1", "m": "-1", "s": "-1"}, "N.m/rad": {"kg": "1", "m": "2", "s": "-2", "rad": "-1"},
    "m4": {"m": "4"}, "kg/m": {"kg": "1", "m": "-1"}, "kg.m2": {"kg": "1", "m": "2"},
}
"""Each unit used below as SI base-unit exponents (FMI 3.0 §2.4.3 BaseUnit)."""

_TRACK = {
    "rail_E": ("N/m2", "rail Young's modulus"), "rail_I": ("m4", "rail second moment of area, per rail"),
    "rail_mass": ("kg/m", "rail mass per metre, per rail"), "fastener_spacing": ("m", "fastener spacing"),
    "pad_stiffness": ("N/m", "rail pad stiffness, per rail per fastener"),
    "pad_damping": ("N.s/m", "rail pad damping, per rail per fastener"),
    "slab_pitch": ("m", "slab length including its share of the joint gap"), "slab_E": ("N/m2", "slab Young's modulus"),
    "slab_I": ("m4", "slab second moment of area"), "slab_mass": ("kg/m", "slab mass per metre"),
    "mortar_stiffness": ("N/m2", "CA mortar stiffness per metre of track"),
    "mortar_damping": ("N.s/m2", "CA mortar damping per metre of track"),
    "csl_E": ("N/m2", "concrete support layer Young's modulus"),
    "csl_I": ("m4", "concrete support layer second moment of area"),
    "csl_mass": ("kg/m", "concrete support layer mass per metre"),
    "subgrade_stiffness": ("N/m2", "subgrade stiffness per metre of track"),
    "subgrade_damping": ("N.s/m2", "subgrade damping per metre of track"), "joint_gap": ("m", "slab joint gap"),
    "joint_stiffness": ("N/m", "shear spring across a slab joint"),
    "joint_damping": ("N.s/m", "shear damper across a slab joint"),
    "joint_bending_stiffness": ("N.m/rad", "bending spring across a slab joint (0: shear only)"),
    "fastener_offset": ("m", "first fastener after a slab joint"), "element_length": ("m", "finite element length"),
    "rho_infinity": ("", "spectral radius of the time integrator at infinite frequency, in [0, 1]"),
    "cycle_length": ("m", "cyclic window shift N"), "buffer_length": ("m", "window length L"),
    "fixed_track_length": ("m", "track length when cyclic is false"),
    "absorbing_fraction": ("", "damping zone at each window end, as a part of L"),
    "absorbing_damping": ("N.s/m2", "rail damping at the very window ends"),
    "window_start": ("m", "position of the window's start"),
    "continuous_slab": ("", "one continuous slab (no joints)"), "rigid_slab": ("", "slab as a rigid body"),
    "cyclic": ("", "the cyclic calculation method (moving window)"),
    "absorbing_by_mass": ("", "slab and CSL dashpots scaled by their mass per metre"),
    "n_contacts": ("", "number of contact points the FMU accepts"),
    "contact.x": ("m", "position of contact point j along the track"),
    "contact.force": ("N", "downward force on the rail at contact j"),
    "contact.z": ("m", "rail displacement at contact j, downward positive"),
    "contact.vz": ("m/s", "rail velocity at contact j"), "contact.az": ("m/s2", "rail acceleration at contact j"),
    "contact.compliance": ("m/N", "d contact[j].z / d contact[k].force at the communication point"),
    "contact.slab_z": ("m", "slab displacement under contact j"),
    "contact.csl_z": ("m", "concrete support layer displacement under contact j"),
    "contact.irregularity": ("m", "rail irregularity under wheelset i"),
    "law": ("", "contact law (zhai: Hertz with G = 4.57 R^-0.149 1e-8)"),
    "rail_head_radius": ("m", "rail head crown radius"), "youngs_modulus": ("N/m2", "wheel and rail Young's modulus"),
    "poisson_ratio": ("", "wheel and rail Poisson's ratio"),
    "irregularity_file": ("", "rail irregularity record r(x) (a file in the resources; empty: a perfect rail)"),
    "irregularity_speed": ("m/s", "speed of the rail under fixed wheels (fixed-point runs)"),
}
_VEHICLE = {
    "M_c": ("kg", "car body mass"), "M_t": ("kg", "bogie mass"), "M_w": ("kg", "wheelset mass"),
    "J_c": ("kg.m2", "car body pitch inertia"), "J_t": ("kg.m2", "bogie pitch inertia"),
    "k_p": ("N/m", "primary suspension stiffness"), "c_p": ("N.s/m", "primary suspension damping"),
    "k_s": ("N/m", "secondary suspension stiffness"), "c_s": ("N.s/m", "secondary suspension damping"),
    "l_c": ("m", "half distance between bogie centres"), "l_t": ("m", "half wheelbase"),
    "wheel_radius": ("m", "wheel radius"), "g": ("m/s2", "gravitational acceleration"),
    "speed": ("m/s", "running speed"), "x_start": ("m", "position of the first wheelset at t = 0"),
    "direct_feedthrough": ("", "outputs follow the forces within the step (compliance outputs)"),
    "n_wheelsets": ("", "number of wheelsets"), "n_cars": ("", "number of cars"), "n_loads": ("", "number of loads"),
    "car_length": ("m", "car length over couplers"), "load": ("N", "static load of each moving load"),
    "spacing": ("m", "spacing of the moving loads"), "c_soft": ("m/N", "compliance of each moving load's spring"),
    "wheelset.force": ("N", "wheel-rail contact force on wheelset i, compression positive"),
    "wheelset.x": ("m", "position of wheelset i along the track"),
    "wheelset.z": ("m", "vertical displacement of wheelset i, downward positive"),
    "wheelset.vz": ("m/s", "vertical velocity of wheelset i"), "wheelset.az": ("m/s2", "vertical acceleration of wheelset i"),
    "wheelset.static_load": ("N", "static load wheelset i carries"),
    "wheelset.compliance": ("m/N", "d wheelset[i].z / d wheelset[k].force at the communication point"),
    "carbody.z": ("m", "car body displacement, downward positive"), "carbody.az": ("m/s2", "car body acceleration"),
    "carbody.pitch": ("rad", "car body pitch"), "bogie.z": ("m", "bogie displacement, downward positive"),
    "bogie.az": ("m/s2", "bogie acceleration"), "bogie.pitch": ("rad", "bogie pitch"),
}
UNITS = {**_TRACK, **_VEHICLE}
"""FMI 3.0 name -> (unit, "" for none; description)."""


def unit_and_description(name: str) -> tuple[str, str]:
    """The unit and description of FMI 3.0 variable ``name``; a scalar kept with its FMI 2.0
    indices (the train's ``carbody[2].z``) has its array's; ("", "") for a name not listed."""
    return UNITS.get(name) or UNITS.get(re.sub(r"\[\d+\]", "", name), ("", ""))
