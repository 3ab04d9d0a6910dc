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


STUDY_IDENTITY = ".study-source.json"  # which study file made the folder (written when it is claimed)


def claim_out(out: Path, study) -> None:
    """Make ``out`` and lock it for this process (one study per folder at a time,
    :mod:`orchestrator.results.lock`). A folder made by another study file (another name or
    source) is refused; case folders that are not cases of this study any more are removed."""
    import shutil

    from ..errors import HostEnvironmentError, describe_os_error
    from ..results import lock

    out = Path(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise HostEnvironmentError(f"--out {out} cannot be created: {describe_os_error(exc)}") from None
    lock.hold(out, "--out")
    try:
        _check_made_by(out, study)
    except BaseException:
        lock.release(out)
        raise
    ids = {case.id for case in study.cases}
    stale = sorted(p for p in (out / "cases").glob("*") if p.is_dir() and p.name not in ids) if (out / "cases").is_dir() else []
    for folder in stale:
        shutil.rmtree(folder)
    if stale:
        print(f"study: removed {len(stale)} case folders that are no longer cases of {study.source} "
              f"({stale[0].name}{', …' if len(stale) > 1 else ''})", flush=True)


def _check_made_by(out: Path, study) -> None:
    """Refuse ``out`` if another study file made it; else record this one as its maker."""
    from .spec import StudyError

    identity = {"name": study.name, "source": str(Path(study.source).resolve())}
    record = out / STUDY_IDENTITY
    try:
        made_by = json.loads(record.read_text())
    except FileNotFoundError:
        made_by = None
    except (OSError, ValueError):
        made_by = {"name": "?", "source": f"unreadable {record}"}
    if made_by is not None and made_by != identity:
        raise StudyError(f"--out {out} holds the study {made_by.get('name')!r} of {made_by.get('source')}, not "
                         f"{identity['name']!r} of {identity['source']}; choose another --out")
    if made_by is None and (out / "cases").is_dir() and any((out / "cases").iterdir()):
        raise StudyError(f"--out {out} holds cases of a study that did not record its study file; choose another --out")
    record.write_text(json.dumps(identity))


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
