"""Plausibility warnings: input that runs, but likely not as meant (docs/scenario.md).

Before the first step (:func:`before_run`): a parameter more than :data:`FACTOR` times from its
default (a unit slip: kN/mm read as N/m), an irregularity RMS above :data:`IRREGULARITY_RMS_M`
(a record in mm read as m), an explicit coupling scheme at a time step where it diverges.
During the run (:class:`Watch`): a force above :data:`OVERLOAD` times the static load, a
wheel that loses contact. Each warning is one :class:`~orchestrator.errors.PlausibilityWarning`
(``vtim: warning: …`` on the command line); the run goes on.
"""
from __future__ import annotations

import math
import warnings

import numpy as np

from .errors import PlausibilityWarning

FACTOR = 100.0
"""A parameter this many times above or below its default is reported."""

IRREGULARITY_RMS_M = 0.010
"""An irregularity RMS above 10 mm is reported: measured high-speed rails are below 2 mm."""

OVERLOAD = 5.0
"""A wheelset force above this many static loads is reported (a diverging run, or a unit slip)."""

EXPLICIT_UNSTABLE_DT_S = {"jacobi": 1e-4, "gauss-seidel": 1e-4}
"""The time step from which the explicit schemes diverge with the built-in car and track at
their default parameters (Hertz stiffness 2.2 GN/m per wheelset at the static load), measured
by ``benchmarks/explicit_limit.py`` over 20 m at 350 km/h: at Δt = 0.1 ms jacobi's peak force is
9.0 and gauss-seidel's 6.7 times feedthrough's, and both lose contact; at 80 µs they stay within
0.3 % and 1.7 % of it (tests/test_plausibility.py runs jacobi at both)."""

RMS_SPAN_M = 200.0
"""The irregularity RMS is taken over the first 200 m of the run (or the whole run if shorter),
sampled every 5 cm: a random rail's RMS is steady over that length, and a block profile then
makes only the blocks it needs."""


def warn(message: str) -> str:
    """Issue one plausibility warning; returns the message."""
    warnings.warn(message, PlausibilityWarning, stacklevel=3)
    return message


def far_from_default(section: str, values: dict, defaults: dict, units: dict | None = None) -> list[str]:
    """Warnings for the parameters in ``values`` more than :data:`FACTOR` times from their
    ``defaults`` (name → number; defaults of 0 and non-numbers are skipped)."""
    out = []
    for name, value in values.items():
        default = defaults.get(name)
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not isinstance(default, (int, float)):
            continue
        if default == 0 or value == 0 or not math.isfinite(value):
            continue
        ratio = abs(value / default)
        if ratio > FACTOR or ratio < 1 / FACTOR:
            unit = f" {units[name]}" if units and units.get(name) else ""
            out.append(warn(f"{section}.parameters.{name} = {value:g}{unit} is {ratio:.3g} times its default "
                            f"{default:g}{unit}; check the unit (SI: N, m, s, kg)"))
    return out


def irregularity_rms(irregularity, x_start: float, distance: float) -> float:
    """RMS of the rail irregularity over the first :data:`RMS_SPAN_M` of the run (m)."""
    span = min(distance, RMS_SPAN_M)
    x = x_start + np.linspace(0.0, span, max(2, int(span / 0.05) + 1))
    r = np.asarray(irregularity.at(x), dtype=float)
    return float(np.sqrt(np.mean(r * r)))


def rough_rail(irregularity, x_start: float, distance: float) -> list[str]:
    """A warning if the irregularity's RMS exceeds :data:`IRREGULARITY_RMS_M` (none if the rail
    cannot be sampled there: the run then fails at the step that reaches it, and says so)."""
    try:
        rms = irregularity_rms(irregularity, x_start, distance)
    except Exception:
        return []
    if rms <= IRREGULARITY_RMS_M:
        return []
    return [warn(f"the rail irregularity has an RMS of {rms * 1e3:.4g} mm over the first {min(distance, RMS_SPAN_M):g} m, "
                 f"more than {IRREGULARITY_RMS_M * 1e3:g} mm; check irregularity.r_unit (a record in mm read as m?) "
                 "or the amplitude")]


def unstable_scheme(scheme: str, dt_s: float, would: list[str]) -> list[str]:
    """A warning if explicit ``scheme`` runs at a Δt from which it diverges; ``would``: the
    implicit schemes that run the same FMUs."""
    limit = EXPLICIT_UNSTABLE_DT_S.get(scheme)
    if limit is None or dt_s < limit * (1 - 1e-9):
        return []
    instead = (f"{' or '.join(would)} would run these FMUs (implicit, stable)" if would
               else f"reduce dt_s below {limit:g} s")
    return [warn(f"run.coupling = \"{scheme}\" is explicit and diverges with the built-in models at dt_s >= "
                 f"{limit:g} s (dt_s = {dt_s:g} s); {instead}")]


def before_run(scenario, irregularity, *, defaults: tuple[dict, dict], units: tuple[dict, dict],
               would: list[str]) -> list[str]:
    """Every warning that can be decided before the first step (module doc); ``defaults`` and
    ``units``: the vehicle's and the track's parameters, by name."""
    out = far_from_default("vehicle", scenario.vehicle_parameters, defaults[0], units[0])
    out += far_from_default("track", scenario.track_parameters, defaults[1], units[1])
    out += rough_rail(irregularity, scenario.x_start_m, scenario.run_distance)
    out += unstable_scheme(scenario.coupling, scenario.dt_s, would)
    return out


class Watch:
    """Warnings while the run goes: :meth:`check` the running statistics after each stretch;
    each kind of warning is given once."""

    def __init__(self, static_loads, speed_m_s: float):
        self.static = float(np.max(static_loads))
        self.speed = speed_m_s
        self.given: set[str] = set()

    def check(self, stats) -> list[str]:
        out = []
        if "overload" not in self.given and stats.f_peak_all > OVERLOAD * self.static:
            self.given.add("overload")
            out.append(warn(f"a wheel-rail force reached {stats.f_peak_all / 1e3:,.0f} kN per wheelset, more than "
                            f"{OVERLOAD:g} times the static load {self.static / 1e3:.4g} kN: the coupling may diverge "
                            "(an explicit scheme at too large a dt_s?) or a parameter has the wrong unit"))
        first = stats.first_loss
        if "contact" not in self.given and first is not None:
            self.given.add("contact")
            out.append(warn(f"wheelset {first['wheelset']} lost contact with the rail at x = {first['x_m']:.2f} m "
                            f"(t = {first['t_s']:.4g} s); summary.json gives contact_loss_fraction per wheelset"))
        return out
