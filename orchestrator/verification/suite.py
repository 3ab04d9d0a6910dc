"""The verification cases of ``vtim validate``, each against an independent reference.

Every case compares what vtim computes with an independent reference — a closed form, a
second method, a long fixed track, the monolithic scheme, the fixed-point excitation method —
and passes when the error is within the case's stated tolerance. ``--quick`` runs smaller
sizes (for CI, a few minutes); the full sizes reproduce the paper's validation (Xu, Chen & Zhai
2017, Fig. 5: CCM against FPE over 10 km at 350 km/h).

The computations live in :mod:`orchestrator.verification.experiments`; this module holds the
cases: what each computes, checks and draws (their sizes and tolerances are in ``registry.py``).
"""
from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np

from . import experiments as vc
from .report import Check, Context, Outcome, _figure, _finish_axes, _mm, _save


# -- the cases ----------------------------------------------------------------------------------------
def case_boef(sizes: dict, tol: dict, ctx: Context) -> Outcome:
    out = Outcome()
    last = None
    for frac in sizes["offset_fractions"]:
        res = vc.boef_static(frac, load=sizes["load_N"])
        err = abs(res["computed"] / res["exact"] - 1)
        out.checks.append(Check(f"w(0), load {frac:g} spacing past a fastener", f"Pβ/(2k) = {_mm(res['exact'])}",
                                _mm(res["computed"]), err, tol["deflection"]))
        last = (frac, res)
    frac, res = last
    fig, ax = _figure(figsize=(8, 3.6))
    ax.plot(res["x"], res["exact_line"] * 1e3, "k-", lw=1.5, label="BOEF closed form (continuous foundation)")
    ax.plot(res["x"], res["line"] * 1e3, "C1--", lw=1.2, label=f"vtim, discrete pads (load {frac:g} spacing past a fastener)")
    ax.invert_yaxis()
    _finish_axes(ax, "distance from the load [m]", "rail deflection [mm] (down)")
    out.figures.append(_save(fig, ctx, "track_boef"))
    return out


def case_fryba(sizes: dict, tol: dict, ctx: Context) -> Outcome:
    res = vc.fryba_steady_state(sizes["speed_ratio"], spacing=sizes["pad_spacing_m"], element=sizes["element_m"],
                                dt=sizes["dt_s"], run_m=sizes["run_m"], steady_m=sizes["steady_m"])
    exact = res["exact"]
    out = Outcome()
    out.checks.append(Check(f"steady w under the load, v = {sizes['speed_ratio']:g} v_cr = {res['v']:.0f} m/s",
                            f"Fryba integral = {_mm(exact)}", _mm(res["mean"]), abs(res["mean"] / exact - 1),
                            tol["deflection"]))
    out.checks.append(Check(f"ripple over the last {sizes['steady_m']:g} m (pads every {sizes['pad_spacing_m']:g} m)",
                            "steady state: constant", f"{_mm(res['ripple'])} peak-to-peak",
                            res["ripple"] / exact, tol["ripple"]))
    fig, ax = _figure(figsize=(8, 3.6))
    ax.plot(res["x"], res["z"] * 1e3, "C0", lw=1, label="vtim, load starting from the static state")
    ax.axhline(exact * 1e3, color="k", ls="--", lw=1, label="Fryba steady state")
    _finish_axes(ax, "distance run [m]", "rail deflection under the load [mm]")
    out.figures.append(_save(fig, ctx, "track_fryba"))
    return out


def case_vehicle(sizes: dict, tol: dict, ctx: Context) -> Outcome:
    out = Outcome()
    points = []
    for f in sizes["frequencies_Hz"]:
        res = vc.vehicle_harmonic_response(f, dt=sizes["dt_s"], duration=sizes["duration_s"], settle=sizes["settle_s"])
        points.append((f, res["computed"]))
        out.checks.append(Check(f"car-body acceleration amplitude at {f:g} Hz",
                                f"(K − ω²M + iωC)⁻¹: {res['expected']:.4g} m/s²", f"{res['computed']:.4g} m/s²",
                                abs(res["computed"] / res["expected"] - 1), tol["amplitude"]))
    grid = np.geomspace(0.3, 20, 300)
    fig, ax = _figure(figsize=(8, 3.6))
    ax.loglog(grid, vc.vehicle_frf(grid), "k-", lw=1.2, label="frequency domain")
    ax.loglog(*zip(*points), "C3o", label="time stepping (Newmark), steady amplitude")
    _finish_axes(ax, "frequency [Hz]", "car-body acceleration amplitude [m/s²]\nper 1 mm harmonic irregularity", grid="both")
    out.figures.append(_save(fig, ctx, "vehicle_frequency_response"))
    return out


def case_ccm_moving_loads(sizes: dict, tol: dict, ctx: Context) -> Outcome:
    res = vc.ccm_vs_fixed_moving_loads(sizes["distance_m"], sizes["fixed_track_m"], sizes["dt_s"],
                                       reference_rear_m=sizes["reference_rear_m"])
    peak = float(np.max(np.abs(res["fixed"])))
    diff = float(np.max(np.abs(res["cyclic"] - res["fixed"])))
    out = Outcome()
    out.checks.append(Check(f"rail z under 4 loads, {sizes['distance_m']:g} m at 350 km/h ({res['shifts']} shifts)",
                            f"fixed track {res['fixed_range'][0]:g}…{res['fixed_range'][1]:g} m, peak {_mm(peak)}",
                            f"max diff {_mm(diff)}", diff / peak, tol["vs_fixed"]))
    start = res["distance"] > sizes["start_stage_m"]
    conv = float(np.max(np.abs(res["cyclic"] - res["doubled"])[start]))
    out.checks.append(Check(f"buffer L = {res['buffer']:g} m against 2L, after {sizes['start_stage_m']:g} m",
                            "CCM with 2L", f"max diff {_mm(conv)}", conv / peak, tol["buffer"]))
    fig, (a1, a2) = _figure(2, 1, figsize=(9, 5.5), sharex=True)
    d = res["distance"]
    for j, c in ((0, "C0"), (3, "C2")):
        a1.plot(d, res["fixed"][:, j] * 1e3, c, lw=1.6, label=f"fixed track, load {j + 1}")
        a1.plot(d, res["cyclic"][:, j] * 1e3, "k--", lw=0.8, label=f"CCM, load {j + 1}" if j == 0 else None)
        a2.plot(d, (res["cyclic"][:, j] - res["fixed"][:, j]) / peak * 100, c, lw=0.8, label=f"load {j + 1}")
    a1.set_ylabel("rail z under the load [mm]")
    a1.legend(ncol=3, fontsize=8)
    a2.set_ylabel("CCM − fixed [% of peak]")
    a2.set_xlabel("distance run [m]")
    a2.legend(ncol=2, fontsize=8)
    for a in (a1, a2):
        a.grid(alpha=0.3)
    out.figures.append(_save(fig, ctx, "ccm_moving_loads"))
    return out


def _force_diff(a: np.ndarray, ref: np.ndarray) -> tuple[float, float, float]:
    """(max |a − ref|, peak |ref|, peak |ref − its static value|)."""
    diff = float(np.max(np.abs(a - ref)))
    return diff, float(np.max(np.abs(ref))), float(np.max(np.abs(ref - ref[0])))


def case_ccm_coupled(sizes: dict, tol: dict, ctx: Context) -> Outcome:
    base = vc.coupled_scenario(distance_m=sizes["distance_m"], coupling="monolithic", dt_s=sizes["dt_s"])
    fixed_params = {"cyclic": False, "fixed_track_length": sizes["fixed_track_m"],
                    "buffer_length": sizes["reference_rear_m"], **vc.PLAIN_ENDS}
    folder = ctx.runs / "ccm-coupled"
    fixed = vc.run_scenario(replace(base, track_parameters=fixed_params), folder / "fixed")
    windows = {"default": vc.run_scenario(base, folder / "ccm")}
    for longer in sizes["longer_buffers_m"]:
        windows[f"L = {longer:g} m"] = vc.run_scenario(replace(base, track_parameters={"buffer_length": longer}),
                                                       folder / f"ccm-buffer-{longer:g}")
    out = Outcome()
    from fmu_track.parameters import WindowParams

    default_l = WindowParams().buffer_length
    x = fixed["x"][:, 0]
    lo = x[0] - 20.0 - sizes["reference_rear_m"]
    fig, (a1, a2) = _figure(2, 1, figsize=(9, 5.5), sharex=True)
    a1.plot(x, fixed["force"][:, 0] / 1e3, "C0", lw=1.4, label="long fixed track")
    for (name, run), (colour, dash) in zip(windows.items(), (("k", "--"), ("C3", ":"), ("C2", "-."))):
        diff, peak, dyn = _force_diff(run["force"], fixed["force"])
        label = f"CCM, default buffer L = {default_l:g} m" if name == "default" else f"CCM, buffer {name}"
        out.checks.append(Check(f"{label}: wheel–rail force, car over {sizes['distance_m']:g} m",
                                f"fixed track of {sizes['fixed_track_m']:g} m, peak {peak / 1e3:.1f} kN",
                                f"max diff {diff:.1f} N", diff / peak, tol["force"]))
        az_diff = float(np.max(np.abs(run["carbody_az"] - fixed["carbody_az"])))
        out.notes.append(f"{label}: largest force difference {diff:.1f} N = {100 * diff / dyn:.3g} % of the largest "
                         f"dynamic force |F − F(0)| = {dyn / 1e3:.1f} kN, first above 0.1 % of the peak at "
                         f"x = {_first_above(x, run['force'], fixed['force'], 1e-3 * peak)}; car-body acceleration "
                         f"differs by at most {az_diff:.2e} m/s² (peak {np.max(np.abs(fixed['carbody_az'])):.3f} m/s²).")
        a1.plot(x, run["force"][:, 0] / 1e3, color=colour, ls=dash, lw=0.7, label=label)
        a2.plot(x, np.max(np.abs(run["force"] - fixed["force"]), axis=1) / peak * 100, color=colour, lw=0.7, label=label)
    out.notes.append(f"The fixed track starts {sizes['reference_rear_m']:g} m behind the rear wheelset "
                     f"(x = {lo:.1f} m or before, at a slab joint) and is {sizes['fixed_track_m']:g} m long; all runs use the "
                     "monolithic scheme and the same irregularity sample, so the comparison isolates the window.")
    a2.axhline(100 * tol["force"], color="grey", lw=0.8, ls="-.", label="tolerance")
    a1.set_ylabel("force, wheelset 1 [kN]")
    a1.legend(fontsize=8)
    a2.set_ylabel("max over wheelsets\n|CCM − fixed| [% of peak]")
    a2.set_xlabel("position of wheelset 1 [m]")
    a2.legend(fontsize=8)
    for a in (a1, a2):
        a.grid(alpha=0.3)
    out.figures.append(_save(fig, ctx, "ccm_coupled"))
    return out


def _first_above(x, a, ref, threshold) -> str:
    over = np.max(np.abs(a - ref), axis=1) > threshold
    return f"{x[np.argmax(over)]:.1f} m" if over.any() else "never"


def case_cosim(sizes: dict, tol: dict, ctx: Context) -> Outcome:
    base = vc.coupled_scenario(distance_m=sizes["distance_m"], dt_s=sizes["dt_s"])
    folder = ctx.runs / "cosim"
    # "native-<scheme>": the scheme on the native FMUs (docs/native-fmus.md)
    runs = {c: vc.run_scenario(replace(base, coupling=c.removeprefix("native-"),
                                       fmus="native" if c.startswith("native-") else "python"), folder / c)
            for c in ("monolithic", *sizes["schemes"])}
    ref = runs["monolithic"]["force"]
    out = Outcome()
    fig, ax = _figure(figsize=(9, 3.6))
    x = runs["monolithic"]["x"][:, 0]
    for c in sizes["schemes"]:
        diff, peak, _ = _force_diff(runs[c]["force"], ref)
        out.checks.append(Check(f"{c.removeprefix('native-')} ({'native ' if c.startswith('native-') else ''}FMUs): wheel–rail force over {sizes['distance_m']:g} m",
                                f"monolithic, peak {peak / 1e3:.1f} kN", f"max diff {diff:.3g} N", diff / peak,
                                tol["force"]))
        ax.semilogy(x, np.max(np.abs(runs[c]["force"] - ref), axis=1) / peak * 100 + 1e-12, lw=0.7, label=c)
        it = runs[c]["summary"].get("contact_iterations_per_step")
        out.notes.append(f"{c}: {runs[c]['summary']['wall_time_s']:.1f} s wall time, "
                         f"{it:.2f} contact iterations per step." if it is not None else f"{c}: ran.")
    out.notes.append(f"monolithic: {runs['monolithic']['summary']['wall_time_s']:.1f} s wall time.")
    _finish_axes(ax, "position of wheelset 1 [m]", "max over wheelsets |F − F_mono|\n[% of peak]", grid="both")
    out.figures.append(_save(fig, ctx, "cosim_vs_monolithic"))
    return out


def case_static_start(sizes: dict, tol: dict, ctx: Context) -> Outcome:
    base = vc.coupled_scenario(speed_m_s=0.0, duration_s=sizes["duration_s"], dt_s=sizes["dt_s"],
                               irregularity={"type": "none"})
    out = Outcome()
    for c in sizes["schemes"]:
        res = vc.run_scenario(replace(base, coupling=c), ctx.runs / "static-start" / c)
        dev = float(np.max(np.abs(res["force"] / vc.P0 - 1)))
        out.checks.append(Check(f"standing car, perfect rail, {c}, {sizes['duration_s']:g} s",
                                f"P₀ = (M_c/4 + M_t/2 + M_w) g = {vc.P0 / 1e3:.3f} kN",
                                f"max |F/P₀ − 1| = {dev:.1e}", dev, tol["force"]))
    return out


def case_sleeper_passing(sizes: dict, tol: dict, ctx: Context) -> Outcome:
    base_le, base_n = sizes["element_m"], sizes["steps_per_pitch"]
    variants = {"default": (base_le, base_n), "Δt / 2": (base_le, 2 * base_n)}
    variants.update({f"element / {r}": (base_le / r, base_n) for r in sizes["element_refinements"]})
    common = {"duration": sizes["duration_s"], "settle": sizes["settle_s"]}
    runs = {name: vc.perfect_rail_at_speed(ctx.runs / "sleeper-passing" / f"le{le:g}-n{n}", element_length=le,
                                           steps_per_pitch=n, **common)
            for name, (le, n) in variants.items()}
    ref = runs["default"]
    k = ref["fastener_harmonic"] - 1  # index of v/spacing in the amplitude arrays
    f_fastener = ref["frequency"][k]
    out = Outcome()
    out.checks.append(Check(f"mean force over {ref['pitches']} slab pitches after {sizes['settle_s']:g} s",
                            f"static load P₀ = {vc.P0 / 1e3:.3f} kN", f"max |mean F/P₀ − 1| = {np.max(np.abs(ref['mean'])):.1e}",
                            float(np.max(np.abs(ref["mean"]))), tol["mean"]))
    amplitude = ref["amplitude"][k]
    for name, run in runs.items():
        if name != "default":
            other = run["amplitude"][k]
            out.checks.append(Check(f"fastener-passing amplitude ({f_fastener:.1f} Hz), element {base_le:g} m, "
                                    f"Δt {ref['dt'] * 1e3:.4f} ms", f"{name}: {100 * np.max(other):.4f} % of P₀",
                                    f"{100 * np.max(amplitude):.4f} % of P₀",
                                    float(np.max(np.abs(amplitude / other - 1))), tol["amplitude"]))
    shown = [1, 10, 20, 30, 40]
    header = "| run | element | Δt | " + " | ".join(f"{ref['frequency'][h - 1]:.0f} Hz" for h in shown) + \
             " | peak after settle | peak in the start |"
    rows = [header, "|" + "---|" * (len(shown) + 5)]
    for name, run in runs.items():
        le, n = variants[name]
        amps = " | ".join(f"{100 * np.max(run['amplitude'][h - 1]):.3f} %" for h in shown)
        rows.append(f"| {name} | {le:g} m | {run['dt'] * 1e3:.4f} ms | {amps} | {100 * run['steady_peak']:.2f} % "
                    f"| {100 * run['start_peak']:.2f} % |")
    out.notes.append("Amplitudes of F/P₀ − 1 at harmonics of the slab-pitch passing frequency (largest over the "
                     "wheelsets), and the largest |F/P₀ − 1|:\n\n" + "\n".join(rows))
    out.notes.append(f"A perfect rail on discrete fasteners is not a constant support: the wheels see the rail "
                     f"stiffer over each fastener and softer between them (parametric excitation at v/spacing = "
                     f"{f_fastener:.0f} Hz, and at v/pitch = {ref['frequency'][0]:.0f} Hz from the slab joints). "
                     f"That variation is a converged property of the model, not a numerical error: it does not "
                     f"change when the mesh or the step is refined. A component at v/element length "
                     f"(wheels crossing element nodes, where the cubic rail's curvature jumps) is the mesh's "
                     f"own, and it falls as the elements shrink: compare the {ref['frequency'][19]:.0f} Hz column "
                     f"for {base_le:g} m elements, and the {ref['frequency'][39]:.0f} Hz column for {base_le / 2:g} m.")
    fig, (a1, a2) = _figure(2, 1, figsize=(9, 6.5))
    for (name, run), colour, size in zip(runs.items(), ("k", "C3", "C0", "C2"), (6, 4.5, 3, 2)):
        last = run["t"] >= run["t"][-1] - 2 * ref["frequency"][0] ** -1
        a1.plot(run["x"][last], 100 * run["deviation"][last, 0], color=colour, lw=0.9, label=name)
        a2.semilogy(run["frequency"], 100 * np.max(run["amplitude"], axis=1), "o", color=colour, ms=size, label=name)
    a1.set_title("perfect rail at 350 km/h, wheelset 1, last two slab pitches", fontsize=10)
    _finish_axes(a1, "position of wheelset 1 [m]", "F / P₀ − 1 [%]")
    a2.set_xlim(0, 1.05 * ref["frequency"][min(44, ref["frequency"].size - 1)])
    a2.set_ylim(1e-4, 3)
    _finish_axes(a2, "frequency [Hz] (harmonics of the slab-pitch passing)", "amplitude [% of P₀]", grid="both")
    out.figures.append(_save(fig, ctx, "sleeper_passing"))
    return out


def case_energy(sizes: dict, tol: dict, ctx: Context) -> Outcome:
    steps = [sizes["dt_s"] / 2**k for k in range(sizes["halvings"] + 1)]
    runs = [vc.undamped_energy_history(dt, sizes["duration_s"], sizes["wheelset_velocity_m_s"]) for dt in steps]
    peak = [float(np.max(np.abs(h["drift"]))) for h in runs]
    rms = [float(np.sqrt(np.mean(h["drift"] ** 2))) for h in runs]
    order = float(np.polyfit(np.log(steps), np.log(rms), 1)[0])  # least squares over all the step sizes
    out = Outcome()
    out.checks.append(Check(f"energy drift over {sizes['duration_s']:g} s, Δt = {steps[-1] * 1e3:g} ms",
                            f"conserved: E(0) ({1e3 * runs[0]['initial_kinetic']:.3g} mJ kinetic)",
                            f"max |E − E(0)| = {peak[-1]:.2e} of it", peak[-1], tol["drift"]))
    out.checks.append(Check(f"order of the RMS drift, Δt = {steps[0] * 1e3:g} … {steps[-1] * 1e3:g} ms",
                            "2 (trapezoidal work)", f"{order:.2f}", abs(order - 2.0) / 2.0, tol["order"]))
    rows = ["| Δt | max drift | RMS drift |", "|---|---|---|"]
    rows += [f"| {dt * 1e3:g} ms | {a:.2e} | {b:.2e} |" for dt, a, b in zip(steps, peak, rms)]
    out.notes.append("|E − E(0)| as a part of the initial kinetic energy:\n\n" + "\n".join(rows))
    out.notes.append("Scaled by (Δt₀/Δt)², the drift curves fall on each other: the energy error is second "
                     "order in Δt. It comes from the contact's non-linear spring, whose work over a step the "
                     "scheme takes as the trapezoid (F_n + F_{n+1})/2 · Δδ; the linear car and track conserve "
                     "their own energy exactly under Newmark's average acceleration. Most of it appears in the "
                     "first steps, where the sudden start excites the stiff contact resonance.")
    fig, (a1, a2) = _figure(2, 1, figsize=(9, 6.5), sharex=True)
    for dt, h, colour in zip(steps, runs, ("C3", "C0", "C2", "k")):
        a1.plot(h["t"], h["force"][:, 0], color=colour, lw=0.8, label=f"Δt = {dt * 1e3:g} ms")
        scale = (steps[0] / dt) ** 2
        a2.plot(h["t"], scale * h["drift"], color=colour, lw=0.8, label=f"Δt = {dt * 1e3:g} ms, × {scale:g}")
    a1.set_title("undamped car and track, standing, perfect rail, wheelset 1 started at "
                 f"{sizes['wheelset_velocity_m_s']:g} m/s", fontsize=10)
    _finish_axes(a1, "", "F / P₀, wheelset 1")
    _finish_axes(a2, "time [s]", "(E − E(0)) / kinetic E(0), × (Δt₀/Δt)²")
    out.figures.append(_save(fig, ctx, "energy"))
    return out


def case_psd(sizes: dict, tol: dict, ctx: Context) -> Outcome:
    generator = sizes.get("generator", "cosine-sum")
    res = vc.psd_ensemble(range(sizes["seeds"]), sizes["length_m"], sizes["dx_m"], sizes["segment_m"], generator)
    bands = vc.octaves(0.005, 0.5)
    target = vc.chinese_octave_targets(bands)
    est = vc.octave_powers(res["n"], res["G"], bands)
    each = np.array([vc.octave_powers(res["n"], g, bands) for g in res["G_each"]])
    standard_error = each.std(axis=0, ddof=1) / math.sqrt(len(each)) / target
    out = Outcome()
    for (lo, hi), t, e, se in zip(bands, target, est, standard_error):
        out.checks.append(Check(f"octave {1 / hi:.3g}–{1 / lo:.3g} m (standard error {100 * se:.2g} %)",
                                f"∫G dn = {t * 1e6:.4g} mm²", f"{e * 1e6:.4g} mm²", abs(e / t - 1),
                                tol["octave_standard_errors"] * se + tol["octave_leakage"]))
    rms_target = math.sqrt(vc.chinese_octave_targets([(0.005, 0.5)])[0])
    rms = math.sqrt(res["mean_square"])
    out.checks.append(Check("RMS over 2–200 m", f"√∫G dn = {rms_target * 1e3:.4f} mm", f"{rms * 1e3:.4f} mm",
                            abs(rms / rms_target - 1), tol["rms"]))
    out.notes.append(f"Ensemble: {sizes['seeds']} samples of {sizes['length_m'] / 1e3:g} km at dx = {sizes['dx_m']:g} m "
                     f"from {'`BlockProfile` (the rail of `vtim run`)' if generator == 'blocks' else '`generate_profile`'}, Welch segments of {sizes['segment_m'] / 1e3:g} km; the target is the "
                     "TB/T 3352-2014 power law integrated in closed form per octave.")
    n = res["n"][1:]
    sel = (n >= 0.003) & (n <= 0.6)
    grid = np.geomspace(0.005, 0.5, 400)
    g_ref = np.zeros_like(grid)
    for a, b, A, k in vc.CHINA_PIECES:
        m = (grid >= a) & (grid <= b)
        g_ref[m] = A / grid[m] ** k
    fig, ax = _figure(figsize=(8, 4))
    ax.loglog(n[sel], res["G"][1:][sel] * 1e6, "C0", lw=0.6, label=f"ensemble of {sizes['seeds']} samples")
    ax.loglog(grid, g_ref, "k-", lw=1.4, label="TB/T 3352-2014")
    _finish_axes(ax, "spatial frequency [1/m]", "PSD [mm²/(1/m)]", grid="both")
    out.figures.append(_save(fig, ctx, "irregularity_psd" + ("_blocks" if generator == "blocks" else "")))
    return out


def case_ccm_fpe(sizes: dict, tol: dict, ctx: Context) -> Outcome:
    base = vc.coupled_scenario(distance_m=sizes["distance_m"], coupling=sizes["coupling"], dt_s=sizes["dt_s"],
                               output_every=sizes["output_every"])
    folder = ctx.runs / "ccm-fpe"
    if sizes["reuse_runs"]:  # evaluate runs made before (complete or interrupted) instead of running
        ccm, fpe = (vc.read_run(Path(sizes["reuse_runs"]) / name) for name in ("ccm", "fpe"))
        rows = min(len(ccm["t"]), len(fpe["t"]))
        for run in (ccm, fpe):
            for name in ("t", "x", "force", "rail_z", "carbody_az"):
                run[name] = run[name][:rows]
        covered = rows * sizes["output_every"] * sizes["dt_s"] * base.speed_m_s
        out_notes = [f"Evaluated from the runs in `{sizes['reuse_runs']}` "
                     f"({'complete' if ccm['complete'] and fpe['complete'] else 'interrupted'}): the first "
                     f"{covered / 1e3:.2f} km of the {sizes['distance_m'] / 1e3:g} km asked for."]
    else:
        # two processes: the runs are independent and long
        ccm, fpe = vc.run_scenarios_in_parallel([(base, folder / "ccm"),
                                                 (replace(base, mode="fixed-point"), folder / "fpe")])
        covered = sizes["distance_m"]
        out_notes = []
    rms_c = float(np.sqrt(np.mean(ccm["carbody_az"] ** 2)))
    rms_f = float(np.sqrt(np.mean(fpe["carbody_az"] ** 2)))
    out = Outcome(notes=out_notes)
    out.checks.append(Check(f"car-body acceleration RMS, {covered / 1e3:.3g} km at 350 km/h",
                            f"FPE: {rms_f:.4f} m/s²", f"CCM: {rms_c:.4f} m/s²", abs(rms_c / rms_f - 1), tol["rms"]))
    d = ccm["x"][:, 0] - ccm["x"][0, 0]
    diff = ccm["carbody_az"] - fpe["carbody_az"]
    corr = float(np.corrcoef(ccm["carbody_az"], fpe["carbody_az"])[0, 1])
    out.notes.append(f"Peak |a|: CCM {np.max(np.abs(ccm['carbody_az'])):.4f} m/s², FPE "
                     f"{np.max(np.abs(fpe['carbody_az'])):.4f} m/s²; RMS of the difference "
                     f"{np.sqrt(np.mean(diff ** 2)):.2e} m/s²; correlation {corr:.5f}. Both runs use the "
                     f"`{sizes['coupling']}` scheme and the same irregularity sample (seed 1); the CCM run moves the "
                     "car over the track, the FPE run holds it still and moves the irregularity under it, so "
                     "the difference is what the moving track adds (fastener and slab passing, the moving "
                     "load on the track)." + (f" Wall time: CCM {ccm['summary']['wall_time_s']:.0f} s, FPE "
                                              f"{fpe['summary']['wall_time_s']:.0f} s (run at the same time)."
                                              if ccm["summary"] and fpe["summary"] else ""))
    fig, axes = _figure(3, 1, figsize=(10, 8.5))
    a1, a2, a3 = axes
    a1.plot(d, ccm["carbody_az"], "C3", lw=0.5, label="CCM")
    a1.plot(d, fpe["carbody_az"], "k", lw=0.4, alpha=0.7, label="FPE")
    a1.set_xlabel("distance [m]")
    a1.set_ylabel("car-body acc. [m/s²]")
    a1.legend(loc="upper right")
    zoom = (d >= d[-1] / 2) & (d <= d[-1] / 2 + min(300.0, d[-1] / 4))
    a2.plot(d[zoom], ccm["carbody_az"][zoom], "C3", lw=1.0, label="CCM")
    a2.plot(d[zoom], fpe["carbody_az"][zoom], "k--", lw=0.9, label="FPE")
    a2.set_xlabel("distance [m] (detail)")
    a2.set_ylabel("car-body acc. [m/s²]")
    a2.legend(loc="upper right")
    dt_rec = sizes["dt_s"] * sizes["output_every"]
    from ..results.statistics import welch_psd

    nper = min(len(d), int(2 ** math.floor(math.log2(max(16, 10.0 / dt_rec)))))
    for series, style, label in ((ccm, "C3", "CCM"), (fpe, "k", "FPE")):
        f, p = welch_psd(series["carbody_az"], 1 / dt_rec, nperseg=nper)
        a3.loglog(f[1:], p[1:], style, lw=0.8, label=label)
    a3.set_xlabel("frequency [Hz]")
    a3.set_ylabel("PSD [(m/s²)²/Hz]")
    a3.legend()
    for a in axes:
        a.grid(alpha=0.3, which="both")
    out.figures.append(_save(fig, ctx, "ccm_vs_fpe"))
    return out


def _worst(computed, exact) -> float:
    """Largest |computed/exact − 1| over arrays of (complex) values."""
    return float(np.max(np.abs(np.asarray(computed) / np.asarray(exact) - 1)))


LAYERS = ("rail", "slab", "CSL")


def case_layered_track(sizes: dict, tol: dict, ctx: Context) -> Outcome:
    from .references import layered_point_response

    track = vc.layered_track_with_dense_pads(sizes["pad_spacing_m"])
    out = Outcome()
    static = vc.layered_static(track, element=sizes["element_m"], line_points=sizes["line_points"])
    out.checks.append(Check("static w under a 100 kN load: rail, slab, CSL", "wavenumber integral " + ", ".join(
        _mm(w) for w in static["exact"]), ", ".join(_mm(w) for w in static["computed"]),
        _worst(static["computed"], static["exact"]), tol["static"]))
    out.checks.append(Check("static mortar compression (slab − CSL)", _mm(static["mortar"][1]), _mm(static["mortar"][0]),
                            _worst(static["mortar"][0], static["mortar"][1]), tol["mortar"]))
    harmonic = vc.layered_harmonic(sizes["frequencies_Hz"], track, element=sizes["element_m"])
    for f, computed, exact in zip(harmonic["frequencies"], harmonic["computed"], harmonic["exact"]):
        out.checks.append(Check(f"receptance at {f:g} Hz (complex): rail, slab, CSL",
                                "|w| = " + ", ".join(f"{abs(w) * 1e6:.4g}" for w in exact) + " µm",
                                "|w| = " + ", ".join(f"{abs(w) * 1e6:.4g}" for w in computed) + " µm",
                                _worst(computed, exact), tol["harmonic"]))
    moving = vc.layered_moving_load(track, element=sizes["element_m"], dt=sizes["dt_s"], run_m=sizes["run_m"],
                                    steady_m=sizes["steady_m"])
    out.checks.append(Check(f"moving load at 350 km/h, mean of the last {sizes['steady_m']:g} m: rail, slab, CSL",
                            "wavenumber steady state " + ", ".join(_mm(w) for w in moving["exact"]),
                            ", ".join(_mm(w) for w in moving["mean"]), _worst(moving["mean"], moving["exact"]),
                            tol["moving"]))
    out.notes.append(f"Continuous slab (the traditional model), pads every {sizes['pad_spacing_m']:g} m with Table 1's "
                     f"stiffness and damping per metre, elements of {sizes['element_m']:g} m; the reference smears the "
                     "pads to a layer of 2k_pad/spacing per metre and solves rail, slab and CSL in the wavenumber domain "
                     f"(`orchestrator/verification/references.py`). The moving load ran with the default cyclic window ({moving['shifts']} "
                     "shifts). A Table 1 value 3 % off moves one of these figures by more than three tolerances "
                     "(tests/test_layered_track.py).")
    grid = np.geomspace(3.0, 300.0, sizes["curve_points"])
    curve = np.array([layered_point_response(track, frequency=f) for f in grid])
    fig, (a1, a2) = _figure(1, 2, figsize=(11, 3.8))
    a1.plot(static["x"], static["exact_line"] * 1e3, "k-", lw=1.5, label="wavenumber integral (continuous layers)")
    a1.plot(static["x"], static["line"] * 1e3, "C1--", lw=1.2, label="vtim, continuous slab, dense pads")
    a1.invert_yaxis()
    _finish_axes(a1, "distance from the load [m]", "static rail deflection [mm] (down)")
    for j, colour in enumerate(("C0", "C2", "C3")):
        a2.loglog(grid, np.abs(curve[:, j]) / 1e5 * 1e9, colour, lw=1.0, label=f"{LAYERS[j]}, wavenumber integral")
        a2.loglog(harmonic["frequencies"], np.abs(harmonic["computed"][:, j]) / 1e5 * 1e9, colour + "o", ms=5,
                  label=f"{LAYERS[j]}, vtim M, C, K")
    _finish_axes(a2, "frequency [Hz]", "receptance under the load [m/N × 1e9]", grid="both")
    a2.legend(fontsize=7)
    out.figures.append(_save(fig, ctx, "layered_track"))
    return out


def case_slab_joint(sizes: dict, tol: dict, ctx: Context) -> Outcome:
    from .references import free_end_beam

    out = Outcome()
    element = sizes["element_m"]
    runs = [("open joint (k_ss = 0), static", vc.joint_track(joint_stiffness=0.0, joint_damping=0.0), 0.0, 2)]
    runs += [(f"Table 1 joint, {f:g} Hz" if f else "Table 1 joint, static", vc.joint_track(), f, 3)
             for f in sizes["frequencies_Hz"]]
    for label, track, f, count in runs:
        res = vc.slab_joint(track, frequency=f, element=element)
        out.checks.append(Check(f"{label}: slab w " + ", ".join(res["labels"][:count]),
                                "semi-infinite slabs: " + ", ".join(f"{abs(w) * 1e6:.4g}" for w in res["exact"][:count]) + " µm",
                                ", ".join(f"{abs(w) * 1e6:.4g}" for w in res["computed"][:count]) + " µm",
                                _worst(res["computed"][:count], res["exact"][:count]), tol["joint"]))
    limit = vc.joint_to_continuous(sizes["stiff_joints"], element=element)
    diff = np.abs(limit["jointed"] / limit["continuous"] - 1)
    out.checks.append(Check(f"gap 0, joint springs {sizes['stiff_joints'][-1]:.0e}: slab w under the load",
                            f"continuous slab {limit['continuous'] * 1e6:.4g} µm", f"{limit['jointed'][-1] * 1e6:.4g} µm",
                            float(diff[-1]), tol["continuous"]))
    out.notes.append("The slab of Table 1 on its CA mortar next to a joint, with the CSL held still and the rail nearly "
                     "without bending stiffness and mass, so that the load reaches the slab whole at the first "
                     f"fastener ({vc.joint_track().fastener_offset:g} m after the joint), elements of {element:g} m. "
                     "Reference: semi-infinite beams on a Winkler foundation k + iΩc − mΩ² (Hetényi) whose ends, "
                     "each with a massless overhang of half the 0.07 m gap (the P-STE), are joined by k_ss + iΩc_ss. "
                     "Stiffening a gap-free joint by 100× at a time brings the slab to the continuous one: "
                     + ", ".join(f"{k:.0e} → {d:.1e}" for k, d in zip(sizes["stiff_joints"], diff)) + ".")
    track = vc.joint_track()
    x_joint = 5 * track.slab_pitch
    model = vc.fixed_track(track, x_joint + track.fastener_offset, 3 * track.slab_pitch, element)
    model.static([1e5])
    fem = model.fem
    nodes = model.x0 + element * np.arange(fem.n_nodes)
    near = np.abs(nodes - x_joint) < 2.5
    EI, k, h = track.slab_E * track.slab_I, track.mortar_stiffness, track.joint_gap / 2
    from .references import slab_joint_response

    joint = slab_joint_response(1e5, track.fastener_offset - h, k, EI, track.joint_stiffness, h)
    right, _ = free_end_beam(1e5, track.fastener_offset - h, k, EI, h, tip_force=-joint["joint_force"])
    left, _ = free_end_beam(0.0, 1.0, k, EI, h, tip_force=joint["joint_force"])
    s = np.linspace(0.0, 2.4, 200)
    fig, ax = _figure(figsize=(8, 3.6))
    ax.plot(h + s, right(s).real * 1e6, "k-", lw=1.4, label="semi-infinite slabs joined by k_ss")
    ax.plot(-(h + s), left(s).real * 1e6, "k-", lw=1.4)
    ax.plot([0.0, 0.0], [joint["loaded_tip"].real * 1e6, joint["unloaded_tip"].real * 1e6], "kx", ms=8,
            label="their overhangs' tips at the joint")
    after, before = near & (nodes >= x_joint), near & (nodes <= x_joint)
    ax.plot(nodes[after] - x_joint, model.u[fem.slab_right[after, 0]] * 1e6, "C1o", ms=3, label="vtim slab nodes")
    ax.plot(nodes[before] - x_joint, model.u[fem.slab_left[before, 0]] * 1e6, "C1o", ms=3)
    ax.invert_yaxis()
    _finish_axes(ax, "distance from the joint [m] (load at 0.325 m)", "static slab deflection [µm] (down)")
    out.figures.append(_save(fig, ctx, "slab_joint"))
    return out


def case_load_position(sizes: dict, tol: dict, ctx: Context) -> Outcome:
    res = vc.load_position(sizes["offset_fractions"], element=sizes["element_m"])
    out = Outcome()
    for case in res["cases"]:
        out.checks.append(Check(f"load {case['fraction']:g} spacing past a fastener: rail w under it and at "
                                f"{case['x'].size - 1} nodes within ±3 m", f"discrete supports, {_mm(case['exact'][0])}",
                                _mm(case["computed"][0]), _worst(case["computed"], case["exact"]), tol["position"]))
    out.notes.append("Rail on pads over a rigid slab. Reference: a beam on discrete elastic supports by the flexibility "
                     "method on a simply supported beam 30 m long, supports placed from the parameters alone (a "
                     "fastener 0.325 m after each joint, joints every 6.5 m from x = 0); the model's displacements are "
                     "read from its nodal DOFs at their known positions. A load on a fastener deflects the rail "
                     f"{100 * (1 - res['cases'][0]['computed'][0] / res['cases'][-1]['computed'][0]):.2g} % less than "
                     "at mid-span, and a contact placed half an element off is 10⁵ tolerances out.")
    fig, (a1, a2) = _figure(1, 2, figsize=(11, 3.8))
    a1.plot(res["bay"], res["under_load"] * 1e3, "k-", lw=1.2, label="beam on discrete supports")
    a1.plot([c["fraction"] for c in res["cases"]], [c["computed"][0] * 1e3 for c in res["cases"]], "C1o",
            label="vtim, under the load")
    a1.invert_yaxis()
    _finish_axes(a1, "load position past a fastener [fastener spacings]", "static rail deflection\nunder the load [mm]")
    case = res["cases"][0]
    order = np.argsort(case["x"])
    a2.plot(case["x"][order], case["exact"][order] * 1e3, "k-", lw=1.0, label="beam on discrete supports")
    a2.plot(case["x"][order], case["computed"][order] * 1e3, "C1o", ms=3, label="vtim nodal DOFs")
    a2.invert_yaxis()
    _finish_axes(a2, "distance from a load on a fastener [m]", "static rail deflection [mm]")
    out.figures.append(_save(fig, ctx, "load_position"))
    return out


def case_rail_acceleration(sizes: dict, tol: dict, ctx: Context) -> Outcome:
    from fmu_track.parameters import MeshParams

    res = vc.rail_acceleration_runs(ctx.runs / "rail-acceleration", distance=sizes["distance_m"], dt=sizes["dt_s"],
                                    fixed_track_m=sizes["fixed_track_m"], reference_rear_m=sizes["reference_rear_m"],
                                    start_m=sizes["start_stage_m"])
    window, ref, paper = res["window"], res["fixed track"], res["fixed track, Newmark"]
    fraction = lambda run: f"{100 * run['high'] / run['sigma'] ** 2:.1f} %"
    scheme = f"generalised-α ρ∞ = {MeshParams().rho_infinity:g}"
    out = Outcome()
    span = f"wheelset 1, {sizes['distance_m'] - sizes['start_stage_m']:g} m after {sizes['start_stage_m']:g} m"
    for name, reference in (("window", ref), ("window, Newmark", paper)):
        run = res[name]
        label = scheme if name == "window" else "the paper's Newmark"
        out.checks.append(Check(f"{label}: σ of rail acceleration, {span}", f"long fixed track: {reference['sigma']:.3f} m/s²",
                                f"window: {run['sigma']:.3f} m/s²", abs(run["sigma"] / reference["sigma"] - 1), tol["sigma"]))
        out.checks.append(Check(f"{label}: variance above 0.8 × Nyquist beyond the fixed track's, part of its variance",
                                f"fixed track: {fraction(reference)} there", f"window: {fraction(run)}",
                                (run["high"] - reference["high"]) / reference["sigma"] ** 2, tol["high_band"]))
    for name in ("window, Δt/2", "window, L × 2"):
        other = res[name]
        out.checks.append(Check(f"{scheme}: σ of rail acceleration, {name.split(', ')[1]}",
                                f"default window: {window['sigma']:.3f} m/s²", f"{other['sigma']:.3f} m/s²",
                                abs(other["sigma"] / window["sigma"] - 1), tol["refinement"]))
    below = lambda run: math.sqrt(run["sigma"] ** 2 - run["high"])  # σ of the band below 0.8 × Nyquist
    out.checks.append(Check(f"{scheme}: σ of rail acceleration below 0.8 × Nyquist, window",
                            f"fixed track, the paper's Newmark: {below(paper):.3f} m/s²", f"{below(window):.3f} m/s²",
                            abs(below(window) / below(paper) - 1), tol["sigma"]))
    for key, label, show in (("force", "wheel–rail force", lambda v: f"{v / 1e3:.2f} kN"), ("rail_z", "rail displacement", _mm)):
        peak = float(np.max(np.abs(paper[key])))
        diff = float(np.max(np.abs(window[key] - paper[key])))
        out.checks.append(Check(f"{scheme}, window: {label}, every wheelset and step",
                                f"fixed track, the paper's Newmark, peak {show(peak)}", f"max diff {show(diff)}",
                                diff / peak, tol["vs_fixed"]))
    old = res["window, Newmark, equal dashpots"]
    out.notes.append(f"Before issue 14 (the paper's Newmark, absorbing zones with the same dashpots on every layer) the "
                     f"window gave σ = {old['sigma']:.2f} m/s² with {fraction(old)} of its variance above 0.8 × Nyquist: the "
                     f"heavy slab and CSL kept moving at the window's front end, and the DOFs that enter there at rest at "
                     f"every shift fed noise that Newmark's average acceleration does not damp near Nyquist (docs/model.md). "
                     f"Dashpots scaled by each layer's mass remove that source; the fixed track's own {fraction(paper)} "
                     f"above 0.8 × Nyquist with Newmark are harmonics of the node-crossing frequency v/element = "
                     f"{vc.SPEED / 0.325:.0f} Hz, a mesh effect that changes with Δt; the default {scheme} damps that band "
                     f"({fraction(window)}), so σ converges in Δt.")
    from ..results.statistics import welch_psd

    fig, (a1, a2) = _figure(2, 1, figsize=(9, 7))
    styles = {"window, Newmark, equal dashpots": ("C3", 0.7), "fixed track, Newmark": ("C1", 0.9),
              "fixed track": ("C0", 1.4), "window": ("k", 0.8), "window, Δt/2": ("C2", 0.7)}
    for name, (colour, lw) in styles.items():
        run = res[name]
        after = run["x"] - run["x"][0] >= sizes["start_stage_m"]
        f, p = welch_psd(run["az"][after], 1 / run["dt"], nperseg=min(int(after.sum()), int(0.1 / run["dt"])))
        label = name.replace("window", "window" if "Newmark" in name else f"window, {scheme}")
        label = label.replace("fixed track", "fixed track" if "Newmark" in name else f"fixed track, {scheme}")
        a1.loglog(f[1:], p[1:], color=colour, lw=lw, label=f"{label}: σ = {run['sigma']:.2f} m/s²")
        detail = after & (run["x"] - run["x"][0] <= sizes["start_stage_m"] + 1.5)
        a2.plot(run["x"][detail], run["az"][detail], color=colour, lw=lw, label=label)
    a1.axvline(0.4 / sizes["dt_s"], color="grey", ls="--", lw=0.8, label="0.8 × Nyquist (Δt)")
    a1.axvline(vc.SPEED / 0.325, color="grey", ls=":", lw=0.8, label="v / element length")
    a1.set_ylim(bottom=1e-6)
    _finish_axes(a1, "frequency [Hz]", "rail acceleration PSD [(m/s²)²/Hz]", grid="both")
    a1.legend(fontsize=7)
    _finish_axes(a2, "position of wheelset 1 [m]", "rail acceleration under wheelset 1 [m/s²]")
    a2.legend(fontsize=7)
    out.figures.append(_save(fig, ctx, "rail_acceleration"))
    return out


def case_coupled_frequency(sizes: dict, tol: dict, ctx: Context) -> Outcome:
    steps, checked = tuple(sizes["steps_per_period"]), sizes["checked_steps_per_period"]
    out = Outcome()
    rows = ["| frequency | " + " | ".join(f"error, {n} steps/period" for n in steps) +
            " | order | Richardson limit's error | max \\|F̂\\| (frequency domain) |", "|" + "---|" * (len(steps) + 4)]
    points = []
    for f in sizes["frequencies_Hz"]:
        runs = {n: vc.coupled_harmonic_response(f, steps_per_period=n, amplitude=sizes["amplitude_m"],
                                                ramp_s=sizes["ramp_s"], settle_s=sizes["settle_s"],
                                                fit_periods=sizes["fit_periods"]) for n in steps}
        expected, run = runs[checked]["expected"], runs[checked]
        scale = float(np.max(np.abs(expected)))
        points.append((f, np.abs(run["computed"])))
        out.checks.append(Check(f"{f:g} Hz: contact force F̂ (complex) of 4 wheelsets, Δt = T/{checked} = "
                                f"{run['dt'] * 1e6:.4g} µs", f"frequency domain, max |F̂| = {scale:.4g} N",
                                f"time stepping, max |F̂| = {np.max(np.abs(run['computed'])):.4g} N", run["error"],
                                tol["force"]))
        errors = [runs[n]["error"] for n in steps]
        order = float(-np.polyfit(np.log(steps), np.log(errors), 1)[0])
        out.checks.append(Check(f"{f:g} Hz: order of the error, {steps[0]} … {steps[-1]} steps per period",
                                "2 (the integrators' period error)", f"{order:.3f}", abs(order - 2.0) / 2.0, tol["order"]))
        fine, coarse = runs[steps[-1]]["computed"], runs[steps[-2]]["computed"]
        limit = float(np.max(np.abs((4 * fine - coarse) / 3 - expected)) / scale)
        out.checks.append(Check(f"{f:g} Hz: Richardson limit (Δt → 0) of the last two", "frequency domain",
                                f"max |ΔF̂| = {limit * scale:.3g} N", limit, tol["limit"]))
        rows.append(f"| {f:g} Hz | " + " | ".join(f"{e:.3g}" for e in errors) + f" | {order:.3f} | {limit:.2g} | "
                    f"{scale:.4g} N |")
    out.notes.append(f"Irregularity amplitude {sizes['amplitude_m'] * 1e6:g} µm (the Hertz law's non-linearity is "
                     "then below 1e-5 of the force amplitude: doubling the amplitude changes the relative error by "
                     "less than that); each wheelset's irregularity rises over "
                     f"{sizes['ramp_s']:g} s, then {sizes['settle_s']:g} s to settle, then the fit over "
                     f"{sizes['fit_periods']} periods. Error: max over the wheelsets of |F̂_time − F̂_freq| / max |F̂_freq| "
                     "(amplitude and phase). Convergence:\n\n" + "\n".join(rows))
    grid = np.geomspace(3.0, 1500.0, sizes["curve_points"])
    curve = vc.coupled_frf(grid, amplitude=sizes["amplitude_m"])
    fig, ax = _figure(figsize=(8, 3.8))
    for j, colour in enumerate(("C0", "C1", "C2", "C3")):
        ax.loglog(grid, curve[:, j] / sizes["amplitude_m"] * 1e-6, colour, lw=1.0,
                  label=f"wheelset {j + 1}, frequency domain")
    for f, amplitudes in points:
        ax.loglog([f] * 4, amplitudes / sizes["amplitude_m"] * 1e-6, "ko", ms=3)
    ax.plot([], [], "ko", ms=3, label=f"time stepping, {checked} steps per period")
    _finish_axes(ax, "frequency [Hz]", "contact force amplitude\nper µm of irregularity [N/µm]", grid="both")
    ax.legend(fontsize=7)
    out.figures.append(_save(fig, ctx, "coupled_frequency"))
    return out
