"""Slab-track parameters in SI units (paper Table 1, Xu, Chen & Zhai 2017), validated.

Per-rail values are given as in the paper; "two rails treated as one" (paper §2.2.1) is done
in assembly: rail EI and mass, pad stiffness and damping are doubled there. Slab, CA mortar,
CSL and subgrade values are for the whole cross-section.

Assumptions not in the paper (documented in docs/model.md): slab pitch 6.5 m = 10 fastener
spacings, including the slab's share of the joint gap; joint gap 0.07 m; joint shear spring
k_ss = 1.0e7 N/m and damper c_ss = 1.0e4 N·s/m; first fastener half a spacing after a joint.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, fields


class ParameterError(ValueError):
    """A parameter is out of its allowed range; the message names it, its value and the range."""


def _check(name: str, value, allowed: str, ok: bool) -> None:
    if not ok:
        raise ParameterError(f"{name} = {value!r} is not allowed: {allowed}")


def _positive(obj, names: list[str]) -> None:
    for name in names:
        value = getattr(obj, name)
        _check(name, value, "must be a finite number > 0", _finite(value) and value > 0)


def _non_negative(obj, names: list[str]) -> None:
    for name in names:
        value = getattr(obj, name)
        _check(name, value, "must be a finite number >= 0", _finite(value) and value >= 0)


def _finite(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _is_multiple(length: float, unit: float, rel: float = 1e-9) -> bool:
    ratio = length / unit
    return abs(ratio - round(ratio)) <= rel * max(1.0, ratio) and round(ratio) >= 1


def _p(default, unit: str, basis: str, allowed: str, description: str):
    """A parameter field: its default, and in its metadata the unit ("" for true/false, "1" for
    a pure number), the basis (per rail, per fastener, ...), the allowed values and a
    description. docs/scenario.md's table and the FMU's unit attributes come from these
    (:func:`parameter_table`)."""
    return field(default=default, metadata={"unit": unit, "basis": basis, "allowed": allowed,
                                            "description": description})


@dataclass(frozen=True)
class TrackParams:
    """Physical slab-track parameters (defaults: paper Table 1 plus the assumptions above)."""

    rail_E: float = _p(2.1e11, "N/m2", "per rail", "> 0",
                "Young's modulus of the rail")
    rail_I: float = _p(3.09e-5, "m4", "per rail", "> 0",
                "second moment of area of the rail")
    rail_mass: float = _p(60.8, "kg/m", "per rail", "> 0",
                "rail mass per metre")
    fastener_spacing: float = _p(0.65, "m", "along the track", "> 0",
                "distance between fasteners")
    pad_stiffness: float = _p(60e6, "N/m", "per rail per fastener", "> 0",
                "rail pad stiffness")
    pad_damping: float = _p(75e3, "N.s/m", "per rail per fastener", ">= 0",
                "rail pad damping")
    slab_pitch: float = _p(6.5, "m", "along the track", "a whole number of fastener_spacing",
                "slab length including its share of the joint gap")
    slab_E: float = _p(3.5e10, "N/m2", "whole slab", "> 0",
                "Young's modulus of the slab")
    slab_I: float = _p(6.69e-4, "m4", "whole slab", "> 0",
                "second moment of area of the slab")
    slab_mass: float = _p(2500.0, "kg/m", "whole slab", "> 0",
                "slab mass per metre")
    mortar_stiffness: float = _p(1250e6, "N/m2", "per metre of track", "> 0",
                "CA mortar stiffness")
    mortar_damping: float = _p(83e3, "N.s/m2", "per metre of track", ">= 0",
                "CA mortar damping")
    csl_E: float = _p(4.2e10, "N/m2", "whole layer", "> 0",
                "Young's modulus of the concrete support layer (CSL)")
    csl_I: float = _p(3.2e-3, "m4", "whole layer", "> 0",
                "second moment of area of the CSL")
    csl_mass: float = _p(2500.0, "kg/m", "whole layer", "> 0",
                "CSL mass per metre")
    subgrade_stiffness: float = _p(60e6, "N/m2", "per metre of track", "> 0",
                "subgrade stiffness under the CSL")
    subgrade_damping: float = _p(90e3, "N.s/m2", "per metre of track", ">= 0",
                "subgrade damping under the CSL")
    joint_gap: float = _p(0.07, "m", "per joint", ">= 0, < 2 fastener_offset",
                "gap between two slabs")
    joint_stiffness: float = _p(1.0e7, "N/m", "per joint", ">= 0",
                "shear spring k_ss across a slab joint")
    joint_damping: float = _p(1.0e4, "N.s/m", "per joint", ">= 0",
                "shear damper c_ss across a slab joint")
    joint_bending_stiffness: float = _p(0.0, "N.m/rad", "per joint", ">= 0",
                "rotational spring across a slab joint (0: shear only, the paper's)")
    fastener_offset: float = _p(0.325, "m", "from a slab joint", "> 0, < fastener_spacing",
                "position of the first fastener after a slab joint")
    continuous_slab: bool = _p(False, "", "", "true or false",
                "true: one continuous slab beam (the traditional model)")
    rigid_slab: bool = _p(False, "", "", "true or false",
                "true: rail on pads fixed to rigid ground (verification)")

    def __post_init__(self):
        _positive(
            self,
            [
                "rail_E", "rail_I", "rail_mass", "fastener_spacing", "pad_stiffness",
                "slab_pitch", "slab_E", "slab_I", "slab_mass", "mortar_stiffness",
                "csl_E", "csl_I", "csl_mass", "subgrade_stiffness",
            ],
        )
        _non_negative(
            self,
            ["pad_damping", "mortar_damping", "subgrade_damping", "joint_gap",
             "joint_stiffness", "joint_damping", "joint_bending_stiffness", "fastener_offset"],
        )
        _check(
            "slab_pitch", self.slab_pitch,
            f"must be a whole number of fastener spacings ({self.fastener_spacing} m)",
            _is_multiple(self.slab_pitch, self.fastener_spacing),
        )
        _check(
            "fastener_offset", self.fastener_offset,
            f"must lie strictly inside a fastener spacing, 0 < offset < {self.fastener_spacing} m",
            0 < self.fastener_offset < self.fastener_spacing,
        )
        _check(
            "joint_gap", self.joint_gap,
            f"must be shorter than twice the fastener offset ({2 * self.fastener_offset} m)",
            self.joint_gap < 2 * self.fastener_offset,
        )


@dataclass(frozen=True)
class MeshParams:
    """Discretisation in space and time: the beam element length (default half the fastener
    spacing) and the time integrator's spectral radius at infinite frequency ``rho_infinity``:
    1 is the paper's Newmark average acceleration (no numerical damping), below 1 the
    generalised-α scheme of Chung & Hulbert (1993) with that ρ∞ (fmu_track.newmark)."""

    element_length: float = _p(0.325, "m", "along the track", "divides fastener_spacing and fastener_offset",
                "beam element length")
    rho_infinity: float = _p(0.8, "1", "", "[0, 1]",
                "spectral radius at infinite frequency of the time integrator (1: Newmark average acceleration)")

    @property
    def newmark(self) -> bool:
        """Whether the time integrator is the paper's Newmark average acceleration."""
        return self.rho_infinity == 1.0

    def check_against(self, track: TrackParams) -> None:
        rho = self.rho_infinity
        _check("rho_infinity", rho, "must be a number in [0, 1] (1: the paper's Newmark average acceleration; "
               "below 1: generalised-α with that spectral radius at infinite frequency)", _finite(rho) and 0 <= rho <= 1)
        le = self.element_length
        _check("element_length", le, "must be a finite number > 0", _finite(le) and le > 0)
        _check(
            "element_length", le,
            f"must divide the fastener spacing ({track.fastener_spacing} m) a whole number of times",
            _is_multiple(track.fastener_spacing, le),
        )
        _check(
            "element_length", le,
            f"must divide the fastener offset ({track.fastener_offset} m) a whole number of times, "
            "so that every fastener sits on a node",
            _is_multiple(track.fastener_offset, le),
        )


@dataclass(frozen=True)
class WindowParams:
    """The cyclic calculation method's track window (paper §3, Fig. 3).

    ``cycle_length`` (N) is how far the vehicle advances between shifts, a whole number of
    slab pitches; ``buffer_length`` (L) is the track kept behind the last and ahead of the
    first contact. With ``cyclic = False`` the window is a fixed track of
    ``fixed_track_length`` that never shifts (the reference CCM is checked against).
    ``absorbing_fraction`` (of L) and ``absorbing_damping`` add dashpots to ground that grow towards
    both window ends (assembly.absorbing_damping), so that waves leaving the window are not
    reflected back to the wheels by its free ends (without them, a coupled car on an
    irregular rail differs from a long track by 1.6 % in force at L = 26 m; with them 0.1 %).
    With ``absorbing_by_mass`` the slab and CSL dashpots are scaled by their mass per metre
    over the rail's, so every layer's end decays at the same rate c/2m: otherwise the heavy
    layers' front end keeps moving, and the DOFs that enter it at rest at every shift feed
    high-frequency noise into the rail acceleration (σ 5× the fixed track's, docs/model.md).
    """

    cycle_length: float = _p(6.5, "m", "along the track", "a whole number of slab_pitch",
                "distance the window shifts by (CCM, N)")
    buffer_length: float = _p(26.0, "m", "along the track", "> 0",
                "track kept behind the last and ahead of the first contact (CCM, L)")
    cyclic: bool = _p(True, "", "", "true or false",
                "true: the CCM moving window; false: a fixed track")
    fixed_track_length: float = _p(0.0, "m", "along the track", "> 0 when cyclic is false",
                "length of the fixed track (cyclic = false)")
    absorbing_fraction: float = _p(0.75, "1", "of buffer_length", "[0, 1)",
                "length of the absorbing zone at each window end")
    absorbing_damping: float = _p(3e5, "N.s/m2", "per metre of rail, at the window ends", ">= 0",
                "damping to ground at the very window ends, ramped inwards")
    absorbing_by_mass: bool = _p(True, "", "", "true or false",
                "true: slab and CSL end dashpots scaled by their mass per metre over the rail's")

    @property
    def absorbing_length(self) -> float:
        return self.absorbing_fraction * self.buffer_length

    def check_against(self, track: TrackParams) -> None:
        _positive(self, ["buffer_length"])
        _non_negative(self, ["absorbing_damping"])
        _check("absorbing_fraction", self.absorbing_fraction,
               "must be in [0, 1): the zone lies inside the buffer, where no contact is",
               _finite(self.absorbing_fraction) and 0 <= self.absorbing_fraction < 1)
        if self.cyclic:
            _check(
                "cycle_length", self.cycle_length,
                f"must be a whole number of slab pitches ({track.slab_pitch} m)",
                _finite(self.cycle_length) and _is_multiple(self.cycle_length, track.slab_pitch),
            )
        else:
            _check(
                "fixed_track_length", self.fixed_track_length,
                "must be a finite number > 0 when cyclic is false",
                _finite(self.fixed_track_length) and self.fixed_track_length > 0,
            )


def field_names(cls) -> list[str]:
    """Names of a parameter dataclass's fields, in declaration order."""
    return [f.name for f in fields(cls)]


PARAMETER_CLASSES = (TrackParams, MeshParams, WindowParams)
"""The classes whose fields are the track FMU's parameters, in the FMU's order."""


def parameter_table(classes=PARAMETER_CLASSES) -> dict[str, dict]:
    """{name: {default, unit, basis, allowed, description}} of every field of ``classes``."""
    return {f.name: {"default": f.default, **f.metadata} for cls in classes for f in fields(cls)}
