"""TIPM demo: ``vtim tipm --demo`` with moderate settings; prints the agreement table and cost,
and with ``--report FILE`` rewrites that file's demo section (docs/tipm.md, between the markers
``<!-- tipm:demo -->`` and ``<!-- end tipm:demo -->``) with them.

    python -m benchmarks.tipm [OUT_DIR] [--report FILE] [extra vtim tipm options…]   (from the repository root)
    python -m benchmarks.tipm --report docs/tipm.md       # docs/tipm.md's "Demo result", at full size

Default: the 10 km synthetic record (quality correlation length 500 m, log-std 0.3), 40
segments of 250 m, 8 samples of 250 m, a long run over the whole record, dt = 2e-4 s at
350 km/h, runs on a local Dask cluster of all cores (the study engine; `--scheduler ADDRESS`
for a cluster). About 10 minutes on two free cores (the long run is ~515 000 steps at
~1 ms each). Extra options are passed to ``vtim tipm`` and override these (the last one
given wins), e.g. ``--demo-km 50 --segments 200`` for a 50 km record (~45 min for its long run).

The report section says how it was made: the command, the commit, the machine (processor,
cores, load average before and after) and the times; the figures go to ``figures/tipm/``
beside FILE. A failed run changes nothing in FILE.
"""
from __future__ import annotations

import json
import os
import shlex
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from orchestrator.results.provenance import git_commit, machine
from orchestrator.tipm.report import demo_section, write_demo_section

SETTINGS = ["--demo", "--demo-km", "10", "--quality-length", "500", "--segments", "40", "--samples", "8",
            "--dt", "2e-4", "--seed", "0"]


def split_arguments(argv: list[str]) -> tuple[Path | None, Path | None, list[str]]:
    """(OUT_DIR or None, --report FILE or None, the options for vtim tipm)."""
    argv = list(argv)
    report = None
    if "--report" in argv:
        at = argv.index("--report")
        if at + 1 >= len(argv):
            raise SystemExit("benchmarks.tipm: --report needs a file, e.g. --report docs/tipm.md")
        report = Path(argv[at + 1])
        del argv[at:at + 2]
    out = Path(argv.pop(0)) if argv and not argv[0].startswith("-") else None
    return out, report, argv


def merged(settings: list[str], extra: list[str]) -> list[str]:
    """``settings`` with the options that ``extra`` gives again left out, then ``extra``: the
    options vtim tipm acts on (the last one given wins)."""
    given = {item for item in extra if item.startswith("--")}
    kept, k = [], 0
    while k < len(settings):
        takes_value = k + 1 < len(settings) and not settings[k + 1].startswith("--")
        item = settings[k:k + 1 + takes_value]
        if item[0] not in given:
            kept += item
        k += len(item)
    return kept + extra


def main(argv: list[str]) -> int:
    out, report_file, extra = split_arguments(argv)
    if report_file is not None and not report_file.is_file():
        raise SystemExit(f"benchmarks.tipm: --report {report_file}: no such file")
    out = out or Path(tempfile.mkdtemp(prefix="vtim-tipm-")) / "demo"
    command = [sys.executable, "-m", "orchestrator.cli", "tipm", *merged(SETTINGS, extra), "--out", str(out)]
    print("$", " ".join(["vtim", *command[3:]]), flush=True)
    commit = git_commit()  # before the run: what it was computed from
    load_before = os.getloadavg()
    started = time.perf_counter()
    status = subprocess.call(command)
    seconds = time.perf_counter() - started
    print(f"vtim tipm exited {status} after {seconds:.0f} s", flush=True)
    if status != 0:
        return status
    report = json.loads((out / "tipm.json").read_text())
    cost = report["cost"]
    fit = report["fit"]
    print(f"\nper-frequency fit ({fit['family']}): median KS {fit['ks_median']:.3f}, "
          f"{100 * fit['fraction_below_critical']:.0f} % of frequencies below the ~5 % critical "
          f"{fit['ks_critical_5pc']:.3f} ({fit['other_family']}: median KS {fit['other_ks_median']:.3f}, "
          f"{100 * fit['other_fraction_below_critical']:.0f} %)")
    print(f"cost ratio TIPM/long: {cost['ratio_wall']:.3f} by wall time "
          f"({cost['tipm_wall_s']:.0f} s / {cost['long_wall_s']:.0f} s), {cost['ratio_steps']:.3f} by time steps"
          + (f", {cost['ratio_cpu']:.3f} by CPU time ({cost['tipm_cpu_s']:.0f} s / {cost['long_cpu_s']:.0f} s)"
             if cost.get("ratio_cpu") is not None else ""))
    print(f"figures: {out}/tipm_pdf.png, tipm_psd.png, tipm_irregularity.png")
    if report_file is not None:
        write_demo_section(report_file, out, lambda figures: demo_section(
            report, command=shlex.join(["python", "-m", "benchmarks.tipm", *argv]),
            vtim_command=shlex.join(["vtim", *command[3:-2]]), commit=commit, machine=machine(),
            load=(load_before, os.getloadavg()), seconds=seconds, figures=figures))
        print(f"report: {report_file} (its demo section), figures in {report_file.parent / 'figures' / 'tipm'}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
