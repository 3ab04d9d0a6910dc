"""A full disk, a read-only file system (issue 27): on small tmpfs mounts, so the test needs
root and ``mount``; skipped otherwise. Each mount is unmounted in a ``finally``.

* ``--out`` on a disk that fills during the run: exit 1, one line naming the file and the
  reason, results.h5 readable with ``complete`` false and the ``note`` saying where it stopped,
  its rows those written before; no temp files left (the unzipped FMUs removed), no segfault.
* the temp folder (where FMUs are unzipped) full before the run: exit 2, nothing written.
* ``--out`` on a read-only file system: exit 2, one line.
"""
from __future__ import annotations

import contextlib
import os
import subprocess
import sys
from pathlib import Path

import h5py
import pytest

ENV = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}


@contextlib.contextmanager
def tmpfs(where: Path, size: str, *options: str):
    where.mkdir(parents=True, exist_ok=True)
    try:
        mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", ",".join((f"size={size}", *options)), "tmpfs",
                                  str(where)], capture_output=True, text=True)
    except OSError:
        mounted = None
    if mounted is None or mounted.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here (needs root): {mounted.stderr.strip() if mounted else 'no mount'}")
    try:
        yield where
    finally:
        subprocess.run(["umount", "-l", str(where)], check=False)


def vtim_run(cwd: Path, temp: Path, *args: str) -> subprocess.CompletedProcess:
    (cwd / "nop.toml").write_text("[output]\nplots = false\n")
    return subprocess.run([sys.executable, "-m", "orchestrator.cli", "run", "nop.toml", "--no-progress", *args],
                          cwd=cwd, capture_output=True, text=True, timeout=600,
                          env={**os.environ, **ENV, "TMPDIR": str(temp)})


def one_line(proc, prefix: str) -> str:
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(prefix) and "Traceback" not in proc.stderr, proc.stderr
    return lines[0]


def test_a_disk_that_fills_during_the_run_is_exit_1_with_a_note_and_no_temp_files(tmp_path, build):
    build("car"), build("track")
    temp = tmp_path / "tmp"
    temp.mkdir()
    with tmpfs(tmp_path / "disk", "6m") as disk:
        proc = vtim_run(tmp_path, temp, "--coupling", "feedthrough", "--distance", "200", "--out", str(disk / "run"))
        assert proc.returncode == 1, proc.stderr  # (not 139: no segfault)
        line = one_line(proc, "vtim: run failed: stopped at step ")
        assert f"{disk / 'run' / 'results.h5'}: No space left on device" in line
        with h5py.File(disk / "run" / "results.h5") as f:
            assert not f.attrs["complete"]
            note = f.attrs["note"]
            rows = f["t"].shape[0]
            assert all(f[name].shape[0] == rows for name in f)
        assert "No space left on device" in note and rows > 0 and f"keeps the {rows} rows written before" in line
        assert sorted(os.listdir(disk / "run")) == ["results.h5"]  # no partial checkpoint or summary
    assert os.listdir(temp) == []  # the unzipped FMUs removed


def test_a_full_temp_folder_before_the_run_is_exit_2_and_nothing_written(tmp_path, build):
    build("car"), build("track")
    with tmpfs(tmp_path / "tmp", "64k") as temp:
        proc = vtim_run(tmp_path, temp, "--distance", "5", "--out", "run")
        assert proc.returncode == 2, proc.stderr
        assert "No space left on device" in one_line(proc, "vtim: error: ")
        assert not (tmp_path / "run").exists()
        assert os.listdir(temp) == []


def test_out_on_a_read_only_file_system_is_exit_2_with_one_line(tmp_path, build):
    build("car"), build("track")
    temp = tmp_path / "tmp"
    temp.mkdir()
    with tmpfs(tmp_path / "ro", "1m", "ro") as ro:
        proc = vtim_run(tmp_path, temp, "--distance", "5", "--out", str(ro / "run"))
        assert proc.returncode == 2, proc.stderr
        assert f"--out {ro / 'run'} is not allowed: folder {ro} is not writable" in one_line(proc, "vtim: error: ")
    assert os.listdir(temp) == []
