"""TIPM report: statistics, cost, plots and the Markdown table of a finished TIPM folder."""
from __future__ import annotations

import json
import shutil
import textwrap
from pathlib import Path

from .common import TipmError
from .plots import plot_pdfs, plot_psds
from .statistics import RESPONSES, compare, read_responses


def analyse(out: Path) -> dict:
    """Statistics, cost, plots and table of a finished TIPM folder (also ``vtim tipm --analyse``).

    Reads out/tipm.json (record, settings, fit), out/jobs.json (times of each run; if it is
    missing, a cost entry already in tipm.json is kept) and runs/*/results.h5, and rewrites
    tipm.json, tipm_pdf.png, tipm_psd.png and tipm_table.md. Lets the statistics be redone
    without running the model again.
    """
    out = Path(out)
    try:
        report = json.loads((out / "tipm.json").read_text())
    except (OSError, ValueError) as exc:
        raise TipmError(f"{out}: not a TIPM output folder (tipm.json: {exc})") from None
    c = report["config"]
    x_from = c["x_start_m"] + c["lead_in_m"]
    runs = out / "runs"
    names = ["long"] + [f"sample-{i + 1:02d}" for i in range(c["samples"])]
    long_resp, fs = read_responses(runs / "long", x_from=x_from)
    sample_resp = [read_responses(runs / name, x_from=x_from)[0] for name in names[1:]]
    band_hz = tuple(c.get("band_hz", (1.0, 200.0)))
    cmp = compare(long_resp, sample_resp, fs, band_hz=band_hz,
                  sample_points=int(round(c["sample_length_m"] / c["speed_m_s"] * fs)), seed=c["seed"])
    sums = [json.loads((runs / name / "summary.json").read_text()) for name in names]
    c["coupling_run"] = sums[0].get("coupling")  # the scheme the runs used ("auto" resolved)
    cost = dict(report.get("cost", {}))
    cost.update({"long_steps": sums[0]["steps"], "tipm_steps": int(sum(s["steps"] for s in sums[1:])),
                 "long_run_wall_s": sums[0]["wall_time_s"],
                 "tipm_run_wall_s": float(sum(s["wall_time_s"] for s in sums[1:]))})
    if (out / "jobs.json").exists():
        jobs = json.loads((out / "jobs.json").read_text())
        by_name = {j["name"]: j for j in jobs["jobs"]}
        cpu = [by_name[n]["cpu_s"] for n in names]
        cost.update({"long_wall_s": by_name["long"]["wall_s"],
                     "tipm_wall_s": float(sum(by_name[n]["wall_s"] for n in names[1:])),
                     "long_cpu_s": cpu[0],
                     "tipm_cpu_s": None if None in cpu[1:] else float(sum(cpu[1:])),
                     "elapsed_s": jobs["elapsed_s"], "workers": jobs["workers"]})
    cost["ratio_steps"] = cost["tipm_steps"] / cost["long_steps"]
    if cost.get("long_wall_s"):
        cost["ratio_wall"] = cost["tipm_wall_s"] / cost["long_wall_s"]
    cost["ratio_cpu"] = (cost["tipm_cpu_s"] / cost["long_cpu_s"]
                         if cost.get("tipm_cpu_s") is not None and cost.get("long_cpu_s") else None)
    report["comparison"] = {k: v for k, v in cmp.items() if k != "curves"}
    report["cost"] = cost
    plot_pdfs(cmp["curves"], out / "tipm_pdf.png")
    plot_psds(cmp["curves"], out / "tipm_psd.png", band_hz)
    (out / "tipm.json").write_text(json.dumps(report, indent=2))
    (out / "tipm_table.md").write_text(markdown_table(report))
    return report


def markdown_table(report: dict) -> str:
    """The agreement and cost tables of a :func:`run_tipm` report, as Markdown."""
    cmp = report["comparison"]
    f_lo, f_hi = cmp["band_hz"]
    n_smp = report["config"]["samples"]
    lines = [
        f"| response | KS long–TIPM | KS, {n_smp} stretches of the long run: median [10–90 %] "
        f"| PSD ratio TIPM/long {f_lo:g}–{f_hi:g} Hz: min / median / max | median PSD ratio, stretches: "
        "median [10–90 %] | RMS long | RMS TIPM (ratio) | RMS ratio, stretches [10–90 %] |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for key, row in cmp["responses"].items():
        _, _, label, unit, factor = RESPONSES[key]
        r = row["psd_ratio"]
        ref = row["reference"]
        if ref and "ks_p10_p90" in ref:
            ks_ref = f"{ref['ks']:.3f} [{ref['ks_p10_p90'][0]:.3f}–{ref['ks_p10_p90'][1]:.3f}]"
            ratio_ref = (f"{ref['psd_ratio_median']:.2f} [{ref['psd_ratio_median_p10_p90'][0]:.2f}–"
                         f"{ref['psd_ratio_median_p10_p90'][1]:.2f}]")
            rms_ref = f"[{ref['rms_ratio_p10_p90'][0]:.2f}–{ref['rms_ratio_p10_p90'][1]:.2f}]"
        else:
            ks_ref = ratio_ref = rms_ref = "–"
        lines.append(
            f"| {label} | {row['ks']:.3f} | {ks_ref} | {r['min']:.2f} / {r['median']:.2f} / {r['max']:.2f} "
            f"({r['lines']} lines) | {ratio_ref} | {row['rms_long'] * factor:.4g} {unit} "
            f"| {row['rms_tipm'] * factor:.4g} {unit} ({row['rms_tipm'] / row['rms_long']:.2f}) | {rms_ref} |")
    c = report["cost"]

    def fmt(v, spec):
        return "–" if v is None else format(v, spec)

    lines += [
        "",
        "| cost | long run | TIPM (all samples) | ratio TIPM/long |",
        "|---|---|---|---|",
        f"| wall time per run process, summed (s) | {fmt(c.get('long_wall_s'), '.1f')} | "
        f"{fmt(c.get('tipm_wall_s'), '.1f')} | {fmt(c.get('ratio_wall'), '.3f')} |",
        f"| CPU time per run process, summed (s) | {fmt(c.get('long_cpu_s'), '.1f')} | "
        f"{fmt(c.get('tipm_cpu_s'), '.1f')} | {fmt(c.get('ratio_cpu'), '.3f')} |",
        f"| time steps | {c['long_steps']} | {c['tipm_steps']} | {c['ratio_steps']:.3f} |",
        "",
        f"Elapsed for all runs: {fmt(c.get('elapsed_s'), '.1f')} s with {c.get('workers')} workers. "
        f"\"Stretches\": the same statistics for {n_smp} random windows of the long run itself, each as "
        "long as a TIPM sample (what as many genuine stretches of the record give).",
        "",
    ]
    return "\n".join(lines)


DEMO_BEGIN, DEMO_END = "<!-- tipm:demo -->", "<!-- end tipm:demo -->"
"""The markers of the demo section in docs/tipm.md, which :func:`write_demo_section` rewrites."""
FIGURES = ("tipm_pdf.png", "tipm_psd.png", "tipm_irregularity.png")
_CAPTIONS = ("PDFs, long run vs TIPM (paper Fig. 7 style)", "PSDs, long run vs TIPM ensemble average (paper Fig. 8 style)",
             "Segment PSDs, fitted distribution, drawn PSDs; per-frequency KS and coefficient of variation")


def demo_section(report: dict, *, command: str, vtim_command: str, commit: str, machine: dict, load: tuple,
                 seconds: float, figures: str) -> str:
    """The Markdown of a TIPM run's report for docs/tipm.md: how it was made (``command``, the
    same as ``vtim_command``, at ``commit`` on ``machine``, the load average before and after
    (``load``, two triples) and the ``seconds`` it took), the settings, the agreement and cost
    tables, the fit, and the figures (paths under ``figures``, relative to the document)."""
    c, rec, fit, cost = report["config"], report["record"], report["fit"], report["cost"]
    (a1, a5, a15), (b1, b5, b15) = load
    lines = [
        f"Generated by `{command}` (the same as `{vtim_command}`) at commit {commit}, on {machine['cores']} cores ({machine['cpu']}; "
        f"{machine['system']}, {machine['python']}); load average (1, 5, 15 min) {a1:.1f}, {a5:.1f}, {a15:.1f} "
        f"at the start and {b1:.1f}, {b5:.1f}, {b15:.1f} at the end (other jobs on the machine slow the runs: "
        f"the times are not an idle machine's); {seconds:.0f} s in all.",
        "",
        f"{rec['length_m'] / 1e3:.3g} km record ({rec['source']}, dx = {rec['dx_m']:g} m), band "
        f"{rec['band_m'][0]:g}–{rec['band_m'][1]:g} m, {c['segments']} segments of {c['segment_length_m']:g} m "
        f"(Welch nperseg = {c['nperseg']} points, {_fraction(c['smoothing_octave'])}-octave smoothing → "
        f"{c['frequencies']} grid frequencies), {c['family']} fit, {c['correlation']} correlation, "
        f"{c['samples']} samples of {c['sample_length_m']:g} m (+ {c['lead_in_m']:g} m lead-in each), long run "
        f"{c['long_length_m']:.0f} m, dt {c['dt_s']:g} s, {c['speed_m_s'] * 3.6:.0f} km/h, vehicle {c['vehicle']}, "
        f"{c.get('coupling_run') or c['coupling']} coupling, all runs on a Dask cluster of {cost.get('workers')} "
        "workers (the study engine).",
        "",
        markdown_table(report).rstrip(),
        "",
        f"Per-frequency fit: {fit['family']} median KS {fit['ks_median']:.3f}, "
        f"{100 * fit['fraction_below_critical']:.0f} % of the {c['frequencies']} frequencies below the ≈ 5 % "
        f"critical value {fit['ks_critical_5pc']:.3f}; {fit['other_family']} median KS {fit['other_ks_median']:.3f}, "
        f"{100 * fit['other_fraction_below_critical']:.0f} % below. The mean of the segment PSDs integrates to "
        f"{fit['mean_psd_variance_m2']:.3g} m² against the record's variance {fit['record_variance_m2']:.3g} m² "
        f"({100 * (fit['mean_psd_variance_m2'] / fit['record_variance_m2'] - 1):+.0f} %).",
        "",
    ]
    for name, caption in zip(FIGURES, _CAPTIONS):
        lines += [f"![{caption}]({figures}/{name})", ""]
    return "\n".join(line if line.startswith(("|", "!")) or "\n" in line
                     else textwrap.fill(line, 100, break_on_hyphens=False) for line in lines)


def _fraction(value: float) -> str:
    """1/6 for 0.1666…; the number itself where it is no unit fraction."""
    inverse = 1 / value if value else 0
    return f"1/{round(inverse)}" if inverse and abs(inverse - round(inverse)) < 1e-9 else f"{value:g}"


def write_demo_section(document: Path, out: Path, body_for) -> None:
    """Rewrite the demo section of ``document`` (between :data:`DEMO_BEGIN` and
    :data:`DEMO_END`) with ``body_for(figures)`` and copy the run's figures from ``out`` to
    ``figures/tipm/`` beside it; ``figures`` is that folder relative to the document. Nothing
    is changed if the document lacks the markers or ``out`` a figure (a ValueError says so)."""
    document = Path(document)
    text = document.read_text()
    if text.count(DEMO_BEGIN) != 1 or text.count(DEMO_END) != 1 or text.index(DEMO_BEGIN) > text.index(DEMO_END):
        raise ValueError(f"{document} has no section between {DEMO_BEGIN} and {DEMO_END} (one of each) to rewrite")
    head, rest = text.split(DEMO_BEGIN)
    _, tail = rest.split(DEMO_END)
    missing = [name for name in FIGURES if not (Path(out) / name).is_file()]
    if missing:
        raise ValueError(f"{out} has no {missing[0]}: not a finished TIPM folder")
    body = body_for("figures/tipm")
    target = document.parent / "figures" / "tipm"
    target.mkdir(parents=True, exist_ok=True)
    for name in FIGURES:
        shutil.copyfile(Path(out) / name, target / name)
    document.write_text(f"{head}{DEMO_BEGIN}\n{body.strip()}\n{DEMO_END}{tail}")
