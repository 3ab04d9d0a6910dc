"""Dask worker preload for tests/test_study.py: hold study cases at a known state.

``dask worker --preload tests/study_gate.py`` wraps :func:`orchestrator.study.engine.run_case`
on that worker (a task names the function by module and name, so the worker's wrapped one
runs). While the file ``$VTIM_TEST_GATE/hold`` exists, a case whose id is not listed in it
waits. When ``hold`` goes, a waiting case runs, or, if ``$VTIM_TEST_GATE/drop`` exists, returns
None at once without running (it belonged to a study that was interrupted and cancelled it).
Without ``hold`` every case runs as usual. A case waits at most ``MAX_WAIT_S``, so a broken
test fails instead of hanging.
"""
from __future__ import annotations

import os
import time
from pathlib import Path

from orchestrator.study import engine

GATE = Path(os.environ["VTIM_TEST_GATE"])
MAX_WAIT_S = 300.0
# dask imports a preload file again in the worker process (it reloads the module): wrap the original once
_run_case = getattr(engine.run_case, "__wrapped__", engine.run_case)


def _allowed() -> list[str] | None:
    """The case ids listed in ``hold``, or None when there is no hold."""
    try:
        return (GATE / "hold").read_text().split()
    except FileNotFoundError:
        return None


def gated_run_case(task):
    waited = False
    deadline = time.monotonic() + MAX_WAIT_S
    while (allowed := _allowed()) is not None and task.id not in allowed and time.monotonic() < deadline:
        waited = True
        time.sleep(0.02)
    if waited and (GATE / "drop").exists():
        return None
    return _run_case(task)


gated_run_case.__wrapped__ = _run_case
engine.run_case = gated_run_case
