"""One vtim process per output folder: an exclusive ``flock`` on ``DIR/.vtim.lock``.

``vtim run --resume DIR`` and ``vtim study --out DIR`` take it before they write into DIR, so
that two of them never race on the same partial files. The kernel releases the lock when the
process ends, however it ends (a kill included), so a stale lock file never blocks anyone.
"""
from __future__ import annotations

import fcntl
import os
from pathlib import Path

LOCK = ".vtim.lock"
_HELD: dict[Path, int] = {}  # folder -> the open descriptor that holds its lock (for this process's life)


def hold(folder: Path, what: str) -> None:
    """Lock ``folder`` (which must exist) for this process; a HostEnvironmentError naming it if
    another process holds it. ``what`` names the command for the message."""
    from ..errors import HostEnvironmentError, describe_os_error

    folder = Path(folder).resolve()
    if folder in _HELD:
        return
    try:
        fd = os.open(folder / LOCK, os.O_RDWR | os.O_CREAT, 0o644)
    except OSError as exc:
        raise HostEnvironmentError(f"{what} {folder}: cannot create its lock file ({describe_os_error(exc)})") from None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        raise HostEnvironmentError(f"{what} {folder}: another vtim process is writing into it; wait until it "
                                   "ends (one run or study per folder at a time)") from None
    _HELD[folder] = fd


def release(folder: Path) -> None:
    """Give the lock of ``folder`` back (it is also released when the process ends)."""
    fd = _HELD.pop(Path(folder).resolve(), None)
    if fd is not None:
        os.close(fd)
