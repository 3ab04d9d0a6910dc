"""The whole coupled system in the frequency domain: the car, the track and the linearised Hertz
contact against the time-domain steady state under a harmonic irregularity."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .common import P0, SPEED
from .runs import coupled_scenario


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
    from ...run import _monolithic_cores
    from ..references import car_matrices_by_hand, zhai_linear_contact_stiffness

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

    from ...coupling.driver import Coupler
    from ..references import coupled_receptance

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
    from ..references import coupled_receptance

    _, vehicle, _, model = _standing_car_on_track(1e-4)
    x = vehicle.wheelset_x(0.0)
    return np.array([np.abs(coupled_receptance(r_hat=amplitude * np.exp(2j * math.pi * x * f / speed), frequency=f,
                                               **model)) for f in np.atleast_1d(frequencies)])
