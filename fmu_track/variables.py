"""The unit and description of every variable of the track FMUs (modelDescription.xml).

Parameters: from the field metadata of :mod:`fmu_track.parameters` (one place for units,
bases and defaults). Interface variables: :data:`INTERFACE`, by name, or with ``[i]`` for the
contact or wheelset index and ``[k]`` for the second index. Signs: z positive downward.
"""
from __future__ import annotations

from .parameters import parameter_table

INTERFACE = {
    "n_contacts": ("", "number of contacts the track accepts (build option n_contacts)"),
    "direct_feedthrough": ("", "true: outputs after doStep depend on forces set after it"),
    "window_start": ("m", "track position of the CCM window's rear end"),
    "compliance_reach": ("", "contact[j].compliance[k] (track) or wheelset[j].compliance[k] (track with contact) "
                             "exists for |j - k| <= compliance_reach; an absent entry is zero (build option "
                             "compliance_reach)"),
    "contact[i].x": ("m", "track position of contact i"),
    "contact[i].force": ("N", "contact force on the rails at contact i, per wheelset (two wheels), pressing down"),
    "contact[i].z": ("m", "rail displacement under contact i, positive downward, from the unloaded track"),
    "contact[i].vz": ("m/s", "rail velocity under the moving contact i, positive downward"),
    "contact[i].az": ("m/s2", "material acceleration of the rail under the moving contact i (includes v² w''), "
                              "positive downward"),
    "contact[i].slab_z": ("m", "slab displacement under contact i, positive downward"),
    "contact[i].csl_z": ("m", "concrete support layer displacement under contact i, positive downward"),
    "contact[i].compliance[k]": ("m/N", "change of contact[i].z per N of contact[k].force over the pending step"),
    "contact[i].irregularity": ("m", "rail irregularity under contact i, positive downward (a dip)"),
    # the track with the Hertz contact inside (track-contact.fmu)
    "wheelset[i].x": ("m", "track position of wheelset i (input from the vehicle)"),
    "wheelset[i].z": ("m", "displacement of wheelset i from static equilibrium, positive downward (input)"),
    "wheelset[i].vz": ("m/s", "velocity of wheelset i, positive downward (input)"),
    "wheelset[i].az": ("m/s2", "acceleration of wheelset i, positive downward (input)"),
    "wheelset[i].static_load": ("N", "static load of wheelset i, per wheelset (two wheels) (input)"),
    "wheelset[i].compliance[k]": ("m/N", "change of wheelset[i].z per N of wheelset[k].force over the step (input)"),
    "wheelset[i].force": ("N", "Hertz contact force on wheelset i, per wheelset (two wheels), pushing it up"),
    "irregularity_speed": ("m/s", "speed the irregularity moves under standing wheels (fixed-point excitation)"),
    "speed": ("m/s", "speed of the vehicle along the track: the wheels are predicted speed x dt ahead at the first "
                     "step (parallel and track-first masters, which have no earlier position); 0: where they stand"),
    "irregularity_file": ("", "rail irregularity record: .npz or text with columns x (m), r (m)"),
    "wheel_radius": ("m", "wheel radius (Hertz constant)"),
    "law": ("", "Hertz law: zhai or paper-eq14"),
    "rail_head_radius": ("m", "rail-head crown radius (law paper-eq14)"),
    "youngs_modulus": ("N/m2", "Young's modulus of wheel and rail steel (law paper-eq14)"),
    "poisson_ratio": ("1", "Poisson's ratio of wheel and rail steel (law paper-eq14)"),
    "master_order": ("", "how the master steps the two FMUs: parallel (both from the same values), vehicle-first "
                         "or track-first (sequential, Gauss-Seidel)"),
}

def table() -> dict[str, tuple[str, str]]:
    """{name or pattern: (unit, description)} of every track FMU variable ("" unit: none)."""
    params = {name: (e["unit"], e["description"] + (f", {e['basis']}" if e["basis"] else ""))
              for name, e in parameter_table().items()}
    return {**INTERFACE, **params}
