"""Helpers of the benchmarks: run a scenario with `vtim run` in its own process."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import h5py
import numpy as np
import tomli_w


def write_scenario(path: Path, sections: dict) -> Path:
    """Write scenario sections as TOML. Only the sections given, not ``Scenario.to_dict()``'s
    complete scenario: ``vtim_run(code=...)`` runs older source trees, which may not know every
    key of today's scenario."""
    path.write_text(tomli_w.dumps(sections))
    return path


def vtim_run(sections: dict, workdir: Path, name: str, code: Path | None = None,
             env: dict | None = None, prefix: list[str] = ()) -> tuple[dict, Path]:
    """Run ``vtim run`` on a scenario in a child process; return (summary, result folder).
    ``code``: run the vtim in that source tree (e.g. a git worktree of an older commit) instead
    of the installed one; ``env``: extra environment variables of the child; ``prefix``: a
    command the child runs under (valgrind)."""
    scenario = write_scenario(workdir / f"{name}.toml", sections)
    out = workdir / name
    proc = subprocess.run([*prefix, sys.executable, "-m", "orchestrator.cli", "run", str(scenario), "--out", str(out),
                           "--no-progress"], capture_output=True, text=True,
                          cwd=code, env=None if code is None and env is None else
                          {**os.environ, **({"PYTHONPATH": str(code)} if code else {}), **(env or {})})
    if proc.returncode != 0:
        raise RuntimeError(f"vtim run {name} failed ({proc.returncode}): {proc.stderr.strip()[-500:]}")
    return json.loads((out / "summary.json").read_text()), out


def forces(folder: Path) -> np.ndarray:
    with h5py.File(folder / "results.h5", "r") as f:
        return f["force"][:]


def workdir() -> Path:
    return Path(tempfile.mkdtemp(prefix="vtim-bench-"))
