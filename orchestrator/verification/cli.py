"""``vtim validate``: run the verification cases (orchestrator/verification/suite.py), print
their table and write the Markdown report. Cases that use the FMUs run them in this process;
the ``vtim`` command leaves with os._exit, which pythonfmu needs."""
from __future__ import annotations

import datetime
import sys
import time
import traceback
from pathlib import Path

from ..results.provenance import git_commit
from .registry import CASES
from .report import Case, CaseResult, Check, Context, Outcome, markdown_report, text_table


# -- running ------------------------------------------------------------------------------------------
def run_cases(cases: list[Case], ctx: Context, log=print, overrides: dict | None = None) -> list[CaseResult]:
    """Run every case; a case that raises is a failed case (with its traceback). ``overrides``
    maps a case key to sizes that replace its quick or full ones."""
    results = []
    for case in cases:
        sizes = {**(case.quick if ctx.quick else case.full), **(overrides or {}).get(case.key, {})}
        log(f"[{case.key}] {case.title} ...")
        started = time.perf_counter()
        try:
            outcome = case.run(dict(sizes), dict(case.tolerances), ctx)
            error = ""
        except Exception:  # noqa: BLE001 - a case that cannot run is a failed case, said so
            outcome, error = None, traceback.format_exc()
        res = CaseResult(case, dict(sizes), outcome, time.perf_counter() - started, error)
        status = "pass" if res.passed else "FAIL"
        log(f"[{case.key}] {status} in {res.seconds:.1f} s" + (f": {error.strip().splitlines()[-1]}" if error else ""))
        results.append(res)
    return results


def select(names: list[str] | None, cases: list[Case] | None = None) -> list[Case]:
    cases = CASES if cases is None else cases
    if not names:
        return list(cases)
    known = {c.key: c for c in cases}
    unknown = [n for n in names if n not in known]
    if unknown:
        raise ValueError(f"unknown case {unknown[0]!r}; known cases: {', '.join(known)}")
    return [known[n] for n in names]


def result_to_json(res: CaseResult) -> dict:
    o = res.outcome
    return {"case": res.case.key, "sizes": res.sizes, "seconds": res.seconds, "error": res.error,
            "outcome": None if o is None else {
                "checks": [dict(vars(c)) for c in o.checks],
                "figures": [str(Path(f).resolve()) for f in o.figures], "notes": o.notes}}


def result_from_json(data: dict, cases: list[Case] | None = None) -> CaseResult:
    case = select([data["case"]], cases)[0]
    o = data["outcome"]
    outcome = None if o is None else Outcome([Check(**c) for c in o["checks"]], [Path(f) for f in o["figures"]],
                                             list(o["notes"]))
    return CaseResult(case, data["sizes"], outcome, data["seconds"], data["error"])


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "validate", help="run the verification cases and report (table, Markdown, plots)",
        description="Run the verification cases (closed forms, frequency domain, CCM against a long fixed track "
                    "and against FPE, co-simulation against monolithic, static start, irregularity PSD), print "
                    "a table of reference, value, tolerance and pass/fail, and write a Markdown report with "
                    "plots. Exit 0 when every case passes, 1 when any fails.")
    p.add_argument("--quick", action="store_true", help="small sizes (CI, a few minutes) instead of the full set")
    p.add_argument("--report", help="write the Markdown report to this file, its figures to "
                                    "<its folder>/figures/<its name>/ (e.g. docs/verification.md); "
                                    "default: verification.md in the run folder")
    p.add_argument("--out", help="folder for the runs the cases make (default: runs/validate-<time>)")
    p.add_argument("--case", action="append", dest="cases", metavar="NAME",
                   help=f"run only this case (repeatable): {', '.join(c.key for c in CASES)}")
    p.add_argument("--set", action="append", dest="overrides", default=[], metavar="CASE.SIZE=VALUE",
                   help="change one size of a case, e.g. --set ccm-fpe.distance_m=3000 (the report lists the sizes)")
    p.add_argument("--combine", nargs="+", metavar="DIR",
                   help="run nothing: write one report from the results.json of earlier runs' --out folders "
                        "(a case found in several takes the last folder's result)")
    p.set_defaults(handler=main)


def parse_overrides(items: list[str], cases: list[Case]) -> dict:
    """``case.size=value`` items (value as a Python literal) into {case: {size: value}}."""
    import ast

    out: dict = {}
    known = {c.key: c for c in cases}
    for item in items:
        name, sep, text = item.partition("=")
        key, dot, size = name.rpartition(".")
        if not (sep and dot) or key not in known or size not in known[key].full:
            raise ValueError(f"--set {item!r}: expected CASE.SIZE=VALUE with a known case and size "
                             f"(cases: {', '.join(known)})")
        try:
            value = ast.literal_eval(text)
        except (ValueError, SyntaxError):
            raise ValueError(f"--set {item!r}: {text!r} is not a number, tuple or string literal") from None
        out.setdefault(key, {})[size] = value
    return out


def main(args, cases: list[Case] | None = None) -> int:
    """The ``validate`` command; ``cases`` replaces the registry (for tests). 0: all passed."""
    import json

    registry = CASES if cases is None else cases
    chosen = select(getattr(args, "cases", None), cases)
    overrides = parse_overrides(getattr(args, "overrides", None) or [], registry)
    if getattr(args, "combine", None):
        return _combine(args, registry)
    out = Path(args.out) if args.out else Path("runs") / f"validate-{datetime.datetime.now():%Y%m%d-%H%M%S}"
    if out.exists() and any(out.iterdir()):
        raise ValueError(f"folder {out} exists and is not empty; choose another --out")
    report = Path(args.report) if args.report else out / "verification.md"
    ctx = Context(figures=report.parent / "figures" / report.stem, runs=out / "runs", quick=bool(args.quick))
    ctx.runs.mkdir(parents=True, exist_ok=True)
    commit = git_commit()  # before the cases run: the report's own figures may be tracked files
    started = time.perf_counter()
    results = run_cases(chosen, ctx, log=lambda s: print(s, flush=True), overrides=overrides)
    total = time.perf_counter() - started
    (out / "results.json").write_text(json.dumps({"quick": bool(args.quick), "seconds": total, "commit": commit,
                                                  "results": [result_to_json(r) for r in results]}, indent=1))
    command = "vtim validate" + (" --quick" if args.quick else "") + "".join(f" --case {c.key}" for c in chosen
                                                                             if getattr(args, "cases", None))
    command += "".join(f" --set {item}" for item in getattr(args, "overrides", None) or [])
    return _finish(results, report, bool(args.quick), total, command, commit)


def _combine(args, registry: list[Case]) -> int:
    """One report from earlier runs' results.json (figures stay where those runs wrote them)."""
    import json

    results, total, quick, commits = [], 0.0, set(), []
    for folder in args.combine:
        data = json.loads((Path(folder) / "results.json").read_text())
        commits += [(r["case"], data.get("commit", "unknown")) for r in data["results"]]
        results += [result_from_json(r, registry) for r in data["results"]]
        total += data["seconds"]
        quick.add(bool(data["quick"]))
    if len(quick) != 1:
        raise ValueError("--combine: the runs mix quick and full sizes")
    latest = {r.case.key: r for r in results}  # a case run again in a later folder replaces the earlier one
    results = list(latest.values())
    order = {c.key: i for i, c in enumerate(registry)}
    results.sort(key=lambda r: order[r.case.key])
    report = Path(args.report) if args.report else Path(args.combine[0]) / "verification.md"
    figures = report.parent / "figures" / report.stem
    for r in results:  # the report's figures go next to it
        if r.outcome is not None:
            r.outcome.figures = [_copy_into(f, figures) for f in r.outcome.figures]
    print(text_table(results))
    by_commit: dict = {}
    for key, commit in dict(commits).items():  # the last run of each case
        by_commit.setdefault(commit, []).append(key)
    command = "vtim validate" + (" --quick" if quick.pop() else "") + " (combined from " \
              f"{len(args.combine)} runs: " + "; ".join(f"{', '.join(k)} at commit {c}" for c, k in by_commit.items()) + ")"
    return _finish(results, report, bool(data["quick"]), total, command, ", ".join(sorted(by_commit)), echo=False)


def _copy_into(path: Path, folder: Path) -> Path:
    import shutil

    folder.mkdir(parents=True, exist_ok=True)
    target = folder / Path(path).name
    if Path(path).resolve() != target.resolve():
        shutil.copyfile(path, target)
    return target


def _finish(results: list[CaseResult], report: Path, quick: bool, total: float, command: str, commit: str,
            echo: bool = True) -> int:
    if echo:
        print()
        print(text_table(results))
    report.parent.mkdir(parents=True, exist_ok=True)
    report.write_text(markdown_report(results, quick=quick, report_path=report, total_seconds=total, command=command,
                                      commit=commit))
    failed = [r.case.key for r in results if not r.passed]
    print(f"\n{len(results) - len(failed)} of {len(results)} cases pass ({total:.0f} s); report: {report}")
    if failed:
        print(f"failed: {', '.join(failed)}", file=sys.stderr)
    return 1 if failed else 0
