"""The registry of ``vtim validate``: each case with its title, its description for the report,
the function that runs it (orchestrator/verification/suite.py), its tolerances, and its sizes at
``--quick`` and at full size."""
from __future__ import annotations

from .report import Case
from .suite import (case_boef, case_ccm_coupled, case_coupled_frequency, case_ccm_fpe, case_ccm_moving_loads, case_cosim, case_energy,
                    case_fryba, case_layered_track, case_load_position, case_psd, case_rail_acceleration,
                    case_slab_joint, case_sleeper_passing, case_static_start, case_vehicle)

CASES: list[Case] = [
    Case("track-boef", "Track: static deflection against a beam on elastic foundation", """
Rail on pads over a rigid slab under a static 100 kN point load, against the beam on a continuous
elastic foundation, w(0) = Pβ/(2k) with k = 2k_pad/spacing and β = (k/4EI)^¼ (Hetényi). The pads
are discrete (every 0.65 m, about 1/7 of the 4.6 m deflection wavelength), so the model and the
continuous foundation differ by the discreteness itself: the tolerance is 2 %, at three load positions
within a fastener spacing.""", case_boef, {"deflection": 0.02},
         {"offset_fractions": (0.0, 0.25, 0.5), "load_N": 1e5}, {"offset_fractions": (0.0, 0.25, 0.5), "load_N": 1e5}),
    Case("track-fryba", "Track: moving load against Fryba's steady state", """
A constant 100 kN load at half the critical speed of the rail on a viscoelastic Winkler foundation
(pads every 0.1 m approximate the foundation; Table 1 stiffness and damping per metre), started from
the static state, against the exact steady-state Fourier integral (Fryba 1972). Tolerance 3e-5 on the
steady deflection under the load (achieved 5.8e-6: pads every 0.1 m, Δt), and the ripple left from
discrete pads and the start below 1e-4 (achieved 1.7e-5).""",
         case_fryba, {"deflection": 3e-5, "ripple": 1e-4},
         {"speed_ratio": 0.5, "pad_spacing_m": 0.1, "element_m": 0.05, "dt_s": 2e-5, "run_m": 25.0, "steady_m": 5.0},
         {"speed_ratio": 0.5, "pad_spacing_m": 0.1, "element_m": 0.05, "dt_s": 2e-5, "run_m": 25.0, "steady_m": 5.0}),
    Case("layered-track", "Layered track: rail, slab and CSL against the wavenumber solution", """
The traditional continuous-slab model with pads every 0.1 m (Table 1 stiffness and damping per metre)
against the Fourier-integral (wavenumber) solution of rail, slab and CSL on continuous pad, CA-mortar
and subgrade layers (Fryba's method for three beams): static deflection of every layer under a point
load (tolerance 5e-6, achieved 9e-7: the pads are discrete) and the mortar's compression (5e-5, achieved
1e-5); the receptance of every layer under a standing harmonic load from the assembled M, C, K (2e-4,
achieved 5e-5: waves reflected by the ends of the 160 m track); and a constant load at 350 km/h stepped
over the cyclic window (3e-4, achieved 7e-5: the start transient left in the average). Every layer's
stiffness, mass and damping moves one of these by more than three tolerances when 3 % off.""",
         case_layered_track, {"static": 5e-6, "mortar": 5e-5, "harmonic": 2e-4, "moving": 3e-4},
         {"pad_spacing_m": 0.1, "element_m": 0.05, "frequencies_Hz": (17.0, 112.0), "dt_s": 2e-4, "run_m": 60.0,
          "steady_m": 20.0, "line_points": 13, "curve_points": 30},
         {"pad_spacing_m": 0.1, "element_m": 0.05, "frequencies_Hz": (5.0, 17.0, 40.0, 112.0, 200.0), "dt_s": 1e-4,
          "run_m": 80.0, "steady_m": 30.0, "line_points": 41, "curve_points": 80}),
    Case("slab-joint", "Slab joints against semi-infinite slabs on the CA mortar", """
The slab next to a joint (CSL held still, the load reaching the slab at the first fastener) against
semi-infinite beams on a Winkler foundation (Hetényi), their ends joined by the shear spring and damper:
an open joint (k_ss = 0: a free end), Table 1's joint static and at 80 Hz (where slab mass, mortar
damping and c_ss count), under the load and at both slab ends (tolerance 3e-5, achieved 1.1e-5: 0.08 m
elements and the P-STE's partial mortar cover); and a gap-free joint whose springs grow towards the
continuous slab (within 2e-5 at 1e13).""", case_slab_joint, {"joint": 3e-5, "continuous": 2e-5},
         {"element_m": 0.08125, "frequencies_Hz": (0.0, 80.0), "stiff_joints": (1e9, 1e11, 1e13)},
         {"element_m": 0.08125, "frequencies_Hz": (0.0, 40.0, 80.0), "stiff_joints": (1e9, 1e11, 1e13)}),
    Case("load-position", "Load position: rail on discrete pads against a beam on discrete supports", """
The static rail deflection under a load on a fastener, a quarter and half a spacing past it (rigid
slab), under the load and at every node within ±3 m read from the nodal DOFs, against a beam on
discrete elastic supports solved by the flexibility method with supports placed from the parameters
alone. Both are exact for a beam between point supports with the load on a node: tolerance 1e-8
(achieved 3.8e-9, round-off), so a load applied anywhere but where the contact is fails.""",
         case_load_position, {"position": 1e-8},
         {"offset_fractions": (0.0, 0.25, 0.5), "element_m": 0.1625},
         {"offset_fractions": (0.0, 0.125, 0.25, 0.375, 0.5), "element_m": 0.08125}),
    Case("vehicle-frequency", "Vehicle: harmonic response against the frequency domain", """
The 10-DOF car on a rigid rail with a linear contact spring (k_H = 1.2e9 N/m) over a 1 mm harmonic
irregularity: the steady car-body acceleration amplitude from Newmark time stepping (a sine fitted
after 5 s) against |ω²U_c| with U = (K + k_H SᵀS − ω²M + iωC)⁻¹ k_H Sᵀ r̂, with M, C, K typed entry
by entry from Table 2 (`references.car_matrices_by_hand`, not the model's `car_matrices`, so a wrong
damping entry or Table 2 value shows). Tolerance 1e-4: achieved 2.5e-5 at 8 Hz, Newmark's period error
(ω·Δt)²/12 = 5e-5 there.""", case_vehicle, {"amplitude": 1e-4},
         {"frequencies_Hz": (1.0, 3.0, 8.0), "dt_s": 5e-4, "duration_s": 8.0, "settle_s": 5.0},
         {"frequencies_Hz": (1.0, 3.0, 8.0), "dt_s": 5e-4, "duration_s": 8.0, "settle_s": 5.0}),
    Case("coupled-frequency", "The whole coupled system: time stepping against the frequency domain", """
The paper car standing on the paper track (fixed point: a harmonic irregularity moves under it at
350 km/h), Hertz contact, monolithic (Newton on the contact, the default integrators), against a
second method for the whole system: car (M, C, K typed from Table 2), track (its assembled M, C, K,
absorbing ends included) and Zhai's contact law linearised at the static load, solved in the frequency
domain for the steady contact forces of all four wheelsets (`references.coupled_receptance`). From the
car-body range through the P2 resonance (about 60–80 Hz) to the contact resonance (about 1 kHz).
The tolerances come from the case's own convergence study (full sizes: 32, 64 and 128 steps per
period): the error falls as (steps per period)⁻², the fitted order within 0.3 % of 2 up to 300 Hz and
4.9 % at 800 Hz (tolerance 8 %); the Richardson limit of the last two step sizes lies within 5.5e-5 of
the frequency domain at every frequency (tolerance 5e-4, 9× that: what is left is the Hertz law's
non-linearity and the start's transient, both far below the step's error); at 64 steps per period
(the checked runs) the largest error is 4.9e-3, at 60 Hz (tolerance 1e-2, 2× that).""", case_coupled_frequency,
         {"force": 1e-2, "order": 0.08, "limit": 5e-4},
         {"frequencies_Hz": (10.0, 60.0, 300.0), "steps_per_period": (32, 64), "checked_steps_per_period": 64,
          "amplitude_m": 1e-6, "ramp_s": 0.2, "settle_s": 0.2, "fit_periods": 20, "curve_points": 60},
         {"frequencies_Hz": (10.0, 30.0, 60.0, 80.0, 150.0, 300.0, 800.0), "steps_per_period": (32, 64, 128),
          "checked_steps_per_period": 64, "amplitude_m": 1e-6, "ramp_s": 0.2, "settle_s": 0.2, "fit_periods": 20,
          "curve_points": 120}),
    Case("ccm-moving-loads", "CCM against a long fixed track: moving loads", """
The paper car's four static wheelset loads at 350 km/h on the default slab track, from the static
state: rail displacement under every load with the cyclic window (CCM) against one fixed track that
covers the whole run (no shifts; it starts 100 m behind the rear load), within 0.5 % of the peak
displacement at every step. And the buffer L (26 m) is converged for this load case: doubling it
changes the answer by less than 0.1 % of the peak once the
start-up stage (the paper's M, 50 m) is over.""", case_ccm_moving_loads, {"vs_fixed": 0.005, "buffer": 0.001},
         {"distance_m": 100.0, "fixed_track_m": 280.0, "reference_rear_m": 100.0, "dt_s": 5e-4, "start_stage_m": 50.0},
         {"distance_m": 300.0, "fixed_track_m": 480.0, "reference_rear_m": 100.0, "dt_s": 5e-4, "start_stage_m": 50.0}),
    Case("ccm-coupled", "CCM against a long fixed track: the coupled car", """
The paper car at 350 km/h over the Chinese spectrum (seed 1), Hertz contact, Δt = 1e-4 s, monolithic
scheme: wheel–rail forces with the cyclic window against a fixed track covering the whole run (it
starts 100 m behind the rear wheelset, so that its own rear end is out of reach). CCM is a
computational device and must not change the answer: within 0.5 % of the peak force, every step,
every wheelset. Checked with the default buffer L (what users run) and with a longer one (does the
method converge to the fixed track as L grows?).""", case_ccm_coupled, {"force": 0.005},
         {"distance_m": 60.0, "fixed_track_m": 250.0, "reference_rear_m": 100.0, "longer_buffers_m": (52.0,), "dt_s": 1e-4},
         {"distance_m": 300.0, "fixed_track_m": 500.0, "reference_rear_m": 100.0, "longer_buffers_m": (52.0, 78.0), "dt_s": 1e-4}),
    Case("rail-acceleration", "Rail acceleration under the wheels: the window adds no noise", """
The default coupled case (paper car, 350 km/h, Chinese spectrum, monolithic, Δt = 1e-4 s): rail
acceleration under wheelset 1 after the start stage with the cyclic window against a long fixed track
(no shifts, plain ends 100 m behind the rear wheelset), with the default integrator (generalised-α) and
with the paper's Newmark. σ within 10 %; the variance above 0.8 × Nyquist beyond what the fixed track
has there below 5 % of its variance (the band where window noise sits: before issue 14 most of the
window's variance was there); with the default, σ changes by less than 5 % when Δt is halved or the
buffer L doubled, and below 0.8 × Nyquist it lies within 10 % of the fixed Newmark track's (above,
Newmark's σ depends on Δt: docs/model.md); forces and rail displacements within 0.5 % of the fixed
Newmark track's peak, as in `ccm-coupled`.""", case_rail_acceleration,
         {"sigma": 0.10, "high_band": 0.05, "refinement": 0.05, "vs_fixed": 0.005},
         {"distance_m": 60.0, "fixed_track_m": 250.0, "reference_rear_m": 100.0, "start_stage_m": 20.0, "dt_s": 1e-4},
         {"distance_m": 300.0, "fixed_track_m": 500.0, "reference_rear_m": 100.0, "start_stage_m": 50.0, "dt_s": 1e-4}),
    Case("cosim", "Co-simulation against the monolithic scheme", """
The default scenario (paper car and track as FMUs, 350 km/h, Chinese spectrum) co-simulated with
direct feedthrough (one doStep per FMU per step) and with rollback iteration, against the monolithic
reference that couples the same cores in one process with Newton on the contact: wheel–rail force
within 1e-7 of the peak at every step (achieved 0 and 1.2e-8: feedthrough solves the same Newton;
rollback stops iterating at a residual of 1e-8 of the force). Feedthrough runs on both kinds of FMU,
pythonfmu and native C (docs/native-fmus.md; achieved 0 on both).""", case_cosim, {"force": 1e-7},
         {"distance_m": 30.0, "dt_s": 1e-4, "schemes": ("feedthrough", "native-feedthrough", "rollback")},
         {"distance_m": 300.0, "dt_s": 1e-4, "schemes": ("feedthrough", "native-feedthrough", "rollback")}),
    Case("static-start", "Perfect rail, standing car: the static start is an equilibrium", """
A standing car on a perfect rail, started from static equilibrium (docs/model.md, the static start), must keep its static
wheelset loads: the force stays at P₀ computed by hand from Table 2, to round-off (1e-9), both through
the FMUs (feedthrough) and monolithic.""", case_static_start, {"force": 1e-9},
         {"duration_s": 1.0, "dt_s": 1e-3, "schemes": ("feedthrough", "monolithic")},
         {"duration_s": 1.0, "dt_s": 1e-3, "schemes": ("feedthrough", "monolithic")}),
    Case("sleeper-passing", "Perfect rail at speed: the force variation is the track's, and converged", """
The paper car at 350 km/h on a perfect rail from the static start (monolithic). Only a standing car
keeps the static loads exactly (`static-start`); a moving one is excited by the discrete fasteners and
the slab joints, periodically with the slab pitch (6.5 m). Checked: over whole pitches after the start
the forces average to the static load P₀ (vertical equilibrium of the car: within 0.05 %), and the
fastener-passing amplitude does not change, within 1 %, when the element length or Δt is halved: it is
the model's physics, not a discretisation error. Δt is a whole fraction of the pitch passing time, so
the harmonics fall on exact Fourier bins.""", case_sleeper_passing, {"mean": 5e-4, "amplitude": 0.01},
         {"element_m": 0.325, "steps_per_pitch": 670, "element_refinements": (2,), "duration_s": 0.5, "settle_s": 0.2},
         {"element_m": 0.325, "steps_per_pitch": 670, "element_refinements": (2, 4), "duration_s": 1.0, "settle_s": 0.3}),
    Case("energy", "Undamped coupled system: energy is conserved to second order in Δt", """
The standing paper car on the paper track with every damper set to zero (suspensions, pads, mortar,
subgrade, joints, absorbing zones), on a perfect rail, started from static equilibrium with wheelset 1
moving down (monolithic: Newmark on both, Newton on the Hertz contact). The total energy — kinetic and
strain energy of car and track, the contact's elastic energy (2/5)·c·δ^{5/2}, and the static loads'
potential — is a constant of the continuous motion. Checked: its largest change over the run, as a
part of the initial kinetic energy, at the finest Δt (below 1e-5), and that its RMS falls as Δt²
(order fitted over Δt, Δt/2, … within 10 % of 2). The contact force swings by ±15 % of P₀, so the
Hertz spring's non-linearity is exercised; a force applied a step late, or with work that does not
match the two sides, would show as first-order drift.""", case_energy, {"drift": 1e-5, "order": 0.1},
         {"dt_s": 1e-4, "halvings": 2, "duration_s": 0.05, "wheelset_velocity_m_s": 0.03},
         {"dt_s": 1e-4, "halvings": 3, "duration_s": 0.2, "wheelset_velocity_m_s": 0.03}),
    Case("irregularity-psd", "Irregularity samples reproduce the Chinese spectrum", """
An ensemble of random-phase samples of the TB/T 3352-2014 ballastless-track spectrum from the
generator: the ensemble-average Welch PSD integrated over each octave of 2–200 m against the closed-form
integral of the standard's power law, within three standard errors of the ensemble mean (from the spread
of the samples' own octave powers: 0.1–3 %) plus 1 % for the Hann window's leakage at the band edges; and
the samples' RMS against √∫G dn (±2 %).""", case_psd,
         {"octave_standard_errors": 3.0, "octave_leakage": 0.01, "rms": 0.02},
         {"seeds": 10, "length_m": 10_000.0, "dx_m": 0.25, "segment_m": 5_000.0},
         {"seeds": 20, "length_m": 20_000.0, "dx_m": 0.25, "segment_m": 10_000.0}),
    Case("irregularity-psd-blocks", "The rail of `vtim run` (in blocks) reproduces the Chinese spectrum", """
The same check for the rail `vtim run` uses: white noise per block shaped by the spectrum's square root
(`BlockProfile`, docs/cli.md, "Long runs"), read every 0.25 m; each sample spans several 13 km blocks, so
block joins are inside the ensemble. Tolerances as for irregularity-psd.""", case_psd,
         {"octave_standard_errors": 3.0, "octave_leakage": 0.01, "rms": 0.02},
         {"seeds": 10, "length_m": 30_000.0, "dx_m": 0.25, "segment_m": 5_000.0, "generator": "blocks"},
         {"seeds": 20, "length_m": 60_000.0, "dx_m": 0.25, "segment_m": 10_000.0, "generator": "blocks"}),
    Case("ccm-fpe", "CCM against the fixed-point excitation method (paper Fig. 5)", """
The paper's validation: the car at 350 km/h over the Chinese spectrum with the cyclic window (the car
moves over the track) against the fixed-point excitation method (FPE: the car stands on a short track
and the irregularity moves under it at the running speed): car-body vertical acceleration RMS within
5 %, and the two histories over each other. Both use the monolithic scheme (this case is about CCM, not
the coupling; the co-simulation case shows the schemes agree).""", case_ccm_fpe, {"rms": 0.05},
         {"distance_m": 500.0, "dt_s": 1e-4, "coupling": "monolithic", "output_every": 10, "reuse_runs": ""},
         {"distance_m": 10_000.0, "dt_s": 1e-4, "coupling": "monolithic", "output_every": 10, "reuse_runs": ""}),
]


