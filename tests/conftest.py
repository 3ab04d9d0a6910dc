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
    """A folder for FMUs built once per test session."""
    return tmp_path_factory.mktemp("fmus")


@pytest.fixture(scope="session")
def build(fmu_dir):
    """``build(name, **options)``: build a shipped FMU once per session and return its path."""
    from orchestrator.fmu_build import build_fmu

    built = {}

    def _build(name, **options):
        key = (name, tuple(sorted(options.items())))
        if key not in built:
            folder = fmu_dir / f"{name}-{len(built)}"
            built[key] = build_fmu(name, folder, **options)
        return built[key]

    return _build
