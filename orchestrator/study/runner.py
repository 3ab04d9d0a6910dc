"""A study end to end: run its cases on a Dask client, then table.csv, study.json and plots."""
from __future__ import annotations

import json
import threading
import time
from pathlib import Path

from . import table
from .engine import run_cases
from .plots import pyplot, plot_study

STUDY_RECORD = "study.json"


def check_out(out: Path, resume: bool) -> None:
    """``out`` must be new, or a study folder (then finished cases are kept: resume)."""
    from .spec import StudyError

    out = Path(out)
    if out.exists() and not (out / STUDY_RECORD).exists() and not (out / "cases").is_dir() and any(out.iterdir()):
        raise StudyError(f"--out {out} exists and is not a study folder (no study.json, no cases/); choose another")
    if resume and not out.is_dir():
        raise StudyError(f"--resume: {out} does not exist, so there is nothing to resume; run without --resume")


def run_study(study, out: Path, client, *, progress: bool = True, say=print, timing: dict | None = None) -> dict:
    """Run every case of ``study`` not already complete in ``out/cases`` on ``client``, then write
    ``out/table.csv``, ``out/study.json`` and ``out/plots/``; return the study record. ``timing``:
    the seconds of what came before (``vtim study``'s start, cluster start, check), recorded
    in study.json with the cases' and the results' own."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    ran = []
    # matplotlib imported while the cases run (this process only waits for them then): the
    # plots at the end do not pay it
    threading.Thread(target=pyplot, name="vtim-import-matplotlib", daemon=True).start()
    results = run_cases(study.cases, out / "cases", client, progress=progress, on_done=lambda r: ran.append(r.id))
    timing = {**(timing or {}), "cases_s": time.perf_counter() - started}
    skipped = sum(r.skipped for r in results)
    if skipped:
        say(f"study: {skipped} of {len(results)} cases were complete already (same content hash) and were skipped")
    summaries = {r.id: json.loads((out / "cases" / r.id / "summary.json").read_text()) for r in results if r.ok}
    metrics = list(study.metrics) if study.metrics else table.default_metrics(summaries.values())
    columns, rows = table.rows(study, results, summaries, metrics)
    table.write_csv(out / "table.csv", columns, rows)
    plot_study(study, summaries, metrics, out / "plots")
    record = table.study_record(study, results, metrics, ran=ran, engine=str(client.scheduler.address),
                                summaries=summaries, timing=timing)
    record["elapsed_s"] = time.perf_counter() - started  # cases, table, plots
    timing["results_s"] = record["elapsed_s"] - timing["cases_s"]  # table, plots, this record
    table.write_json(out / STUDY_RECORD, record)
    return record
