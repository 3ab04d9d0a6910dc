"""What ``vtim run`` does before its first step, done once (issue 16): the scenario's check,
the CLI's overrides and the run itself each ask for the irregularity, but its costly parts,
the shaping filter of a PSD rail and the reading of a record file, are made once per run; and
a run that makes no plots imports no scipy.signal (≈ 24 MB resident, 0.3–0.5 s)."""
from __future__ import annotations

import json
import subprocess
import sys

import numpy as np

from orchestrator import excitation as irr

# Runs `vtim run` (monolithic: no FMU to unzip) in this child with counters on the two costly
# parts, and prints what they counted and whether scipy.signal was imported.
DRIVER = r"""
import json, os, sys
from orchestrator import cli, excitation as irr
from orchestrator.excitation import blocks

reads = []
read_profile = irr.read_profile
irr.read_profile = lambda *a, **k: reads.append(a[0]) or read_profile(*a, **k)
blocks._shaping_filter.cache_clear()
leave = os._exit

def report(status):
    print(json.dumps({"status": status, "filters": blocks._shaping_filter.cache_info().misses, "reads": len(reads),
                      "signal": "scipy.signal" in sys.modules}), flush=True)
    leave(status)

os._exit = report
cli.main(sys.argv[1:])
"""


def _vtim_run(tmp_path, irregularity: str, *extra) -> dict:
    scenario = tmp_path / "s.toml"
    scenario.write_text(f'[run]\ndistance_m = 5.0\ncoupling = "monolithic"\n[output]\nplots = false\n'
                        f'[irregularity]\n{irregularity}\n')
    out = subprocess.run([sys.executable, "-c", DRIVER, "run", str(scenario), "--out", str(tmp_path / "out"),
                          "--no-progress", *extra], capture_output=True, text=True, timeout=300)
    report = json.loads(out.stdout.strip().splitlines()[-1])
    assert report["status"] == 0, out.stderr[-2000:]
    return report


def test_a_psd_rail_is_shaped_once_per_run_with_overrides_and_no_scipy_signal(tmp_path):
    """Scenario check, the --distance override's check and the run: one shaping filter."""
    report = _vtim_run(tmp_path, 'type = "psd"\npsd = "china-ballastless"\nseed = 3', "--distance", "4")
    assert report["filters"] == 1
    assert not report["signal"]


def test_a_record_file_is_read_once_per_run(tmp_path):
    """A measured record named by the scenario: read by the scenario's check only, though the
    override's check and the run ask for it again (it is unchanged)."""
    record = irr.generate_profile("china-ballastless", 300.0, 0.05, seed=2)
    path = irr.write_profile(irr.IrregularityProfile(record.x - 100.0, record.r), tmp_path / "record.txt")
    report = _vtim_run(tmp_path, f'type = "file"\npath = "{path}"', "--distance", "4")
    assert report["reads"] == 1


def test_a_changed_record_file_is_read_again(tmp_path):
    """The cache of a record is keyed on the file's size, time and inode: a rewritten file
    is read anew."""
    from orchestrator.scenario import _record

    record = irr.generate_profile("china-ballastless", 300.0, 0.05, seed=2)
    path = irr.write_profile(record, tmp_path / "record.txt")
    first = _record(str(path))
    assert _record(str(path)) is first
    irr.write_profile(irr.IrregularityProfile(record.x, 2 * record.r), path)
    again = _record(str(path))
    assert again is not first and np.array_equal(again.r, 2 * first.r)
