"""Shared constants and helpers of the verification computations: the paper's car and speed, the
Chinese spectrum written out from the standard, loads moving over a track, a rail on dense pads."""
from __future__ import annotations

import numpy as np

from fmu_track.model import SlabTrack
from fmu_track.parameters import TrackParams

from ..references import TABLE2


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
