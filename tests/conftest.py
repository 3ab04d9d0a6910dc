"""Shared fixtures, and a deterministic exit for sessions that ran pythonfmu FMUs.

pythonfmu FMUs that use numpy can abort the process at interpreter exit (status 134 in
libgfortran's exit handler). The session therefore records pytest's exit status and leaves
with ``os._exit`` once pytest has printed its summary and written its cache.
"""
from __future__ import annotations

import os
import sys

import pytest


def pytest_sessionfinish(session, exitstatus):
    session.config._vtim_exitstatus = int(exitstatus)


@pytest.hookimpl(trylast=True)
def pytest_unconfigure(config):
    status = getattr(config, "_vtim_exitstatus", None)
    if status is None:
        return
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(status)


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory):
    """The FMU cache of this test session (shared with ``vtim run`` inside the tests)."""
    return _CACHE


@pytest.fixture(scope="session")
def build():
    """``build(name, **options)``: a shipped FMU, built once per session into the session's
    cache, so that every test and every run in this process loads each FMU from one path
    (loading a pythonfmu library from two places in one process breaks it)."""
    from orchestrator.fmus.build import ensure_built

    return ensure_built


def pytest_configure(config):
    global _CACHE
    import tempfile
    from pathlib import Path

    if not os.environ.get("VTIM_CACHE"):
        os.environ["VTIM_CACHE"] = tempfile.mkdtemp(prefix="vtim-test-fmus-")
    _CACHE = Path(os.environ["VTIM_CACHE"])
