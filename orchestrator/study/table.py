"""What a study writes besides the case folders: table.csv, study.json, ensemble statistics.

table.csv (INTERFACE.md "Command line"): one row per case, in the study's order, with the
columns ``case``, one per swept key by its dotted name, ``seed``, ``status`` (ok | failed),
``error``, ``wall_time_s`` (the case's ``vtim run`` process on its worker), then the metrics by
their summary.json keys. Numbers are written with ``repr``, so they read back bit for bit.
"""
from __future__ import annotations

import csv
import json
import math
import sys
from pathlib import Path

import numpy as np

from ..results.provenance import git_commit, versions

FIXED_AFTER_SWEEP = ("seed", "status", "error", "wall_time_s")
# the numbers every summary.json has (INTERFACE.md "Command line", orchestrator.results.summary):
# what study.metrics may name
SUMMARY_METRICS = ("distance_m", "speed_m_s", "dt_s", "steps", "wheel_rail_force_max_N", "wheel_rail_force_min_N",
                   "carbody_acceleration_rms_m_s2", "carbody_acceleration_max_m_s2", "rail_displacement_max_m",
                   "wheel_load_reduction_max", "statistics_from_m", "peak_rss_mb", "contact_iterations_per_step")


def _number(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def default_metrics(summaries) -> list[str]:
    """Every numeric field of the cases' summary.json files, in order of first appearance
    (``wall_time_s`` is the table's own column: the whole case, not only its time stepping)."""
    keys = {}
    for summary in summaries:
        for key, value in summary.items():
            if _number(value) and key != "wall_time_s":
                keys.setdefault(key)
    return list(keys)


def rows(study, results, summaries: dict, metrics) -> tuple[list[str], list[dict]]:
    """Columns and rows of table.csv; ``summaries`` maps case id -> summary.json of ok cases."""
    columns = ["case", *study.keys, *FIXED_AFTER_SWEEP, *metrics]
    table = []
    for case, result in zip(study.cases, results):
        summary = summaries.get(case.id, {})
        row = {"case": case.id, **case.values, "seed": case.seed, "status": result.status,
               "error": result.error, "wall_time_s": result.wall_time_s}
        row.update({m: summary.get(m) for m in metrics})
        table.append(row)
    return columns, table


def write_csv(path: Path, columns, table) -> None:
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=columns, extrasaction="ignore")
        writer.writeheader()
        for row in table:
            writer.writerow({k: "" if v is None else (repr(v) if isinstance(v, float) else v) for k, v in row.items()})


def read_csv(path: Path) -> list[dict]:
    """table.csv as a list of rows (strings, as written)."""
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


# --------------------------------------------------------------------------- ensemble statistics


def ensemble_band(values) -> dict:
    """Mean and the 5 % and 95 % quantiles of an ensemble (numpy's linear interpolation between
    order statistics, Hyndman & Fan type 7); NaNs (failed cases) left out."""
    v = np.asarray([x for x in values if x is not None], dtype=float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return {"n": 0, "mean": None, "p05": None, "p95": None}
    return {"n": int(v.size), "mean": float(v.mean()), "p05": float(np.percentile(v, 5)),
            "p95": float(np.percentile(v, 95))}


def exceedance(values) -> tuple[np.ndarray, np.ndarray]:
    """Empirical exceedance probability P(X > x) of an ensemble: the sorted values x_(1..n)
    and (n − k)/n at x_(k), the survival function of the sample (a step that drops by 1/n at
    each value)."""
    v = np.sort(np.asarray([x for x in values if x is not None and math.isfinite(x)], dtype=float))
    n = v.size
    return v, (n - np.arange(1, n + 1)) / max(n, 1)


def sweep_points(study) -> dict:
    """Case ids grouped by sweep point (the swept values without the seed), in study order."""
    points: dict[tuple, list[str]] = {}
    for case in study.cases:
        points.setdefault(tuple(case.values.get(k) for k in study.keys), []).append(case.id)
    return points


def point_statistics(study, summaries: dict, metrics) -> list[dict]:
    """Per sweep point: its swept values and, for each metric, the ensemble band over seeds."""
    out = []
    for point, ids in sweep_points(study).items():
        out.append({"values": dict(zip(study.keys, point)), "cases": ids,
                    "metrics": {m: ensemble_band(summaries.get(i, {}).get(m) for i in ids) for m in metrics}})
    return out


# --------------------------------------------------------------------------- study.json


def study_record(study, results, metrics, *, ran, engine: str, summaries: dict, timing: dict | None = None) -> dict:
    """The study as run: its file, cases (with content hashes and outcome), versions, commit;
    ``timing``: seconds per phase of ``vtim study`` (benchmarks/study.py prints them)."""
    return {
        "name": study.name, "source": study.source, "study": study.data, "mode": study.mode,
        "swept": list(study.keys), "seeds": list(study.seeds) if study.seeds else None, "metrics": list(metrics),
        "cases": [{"case": c.id, "values": c.values, "seed": c.seed, "hash": r.digest, "status": r.status,
                   "error": r.error, "wall_time_s": r.wall_time_s, "worker": r.worker, "skipped": r.skipped}
                  for c, r in zip(study.cases, results)],
        "ran": list(ran), "skipped": [r.id for r in results if r.skipped],
        "failed": [r.id for r in results if not r.ok],
        "statistics": point_statistics(study, summaries, metrics) if study.seeds else None,
        "timing": timing or {}, "engine": engine, "versions": versions(), "commit": git_commit(),
        "argv": sys.argv[1:],
    }


def write_json(path: Path, record: dict) -> None:
    Path(path).write_text(json.dumps(record, indent=2, default=repr))
