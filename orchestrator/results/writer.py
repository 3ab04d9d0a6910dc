"""``results.h5``: the time histories streamed to HDF5, and the running statistics of a run.

``results.h5`` holds one dataset per quantity, rows = recorded steps, columns = wheelsets,
written in chunks while the run goes (memory does not grow with distance). Its attribute
``complete`` is false until the run has finished, so an interrupted run leaves a readable
file that says it is incomplete.
"""
from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np

from .record import RECORD_FIELDS, StepData

SCALARS = {"t": "s", "carbody_az": "m/s²", "carbody_z": "m", "iterations": "-"}


class ResultWriter:
    """Copies :class:`StepData` rows into a fixed buffer of ``chunk`` rows and appends it to
    resizable HDF5 datasets (one per quantity) when full: what the writer holds (the buffer,
    the file's chunk cache, :class:`RunningStats`) has one size for a run of any length.

    The buffer is one structured array whose fields are StepData's, in its order, so that a
    row is one assignment (13 numpy assignments cost 1.6 times as much); ``buffer[name]`` are
    its fields' views."""

    def __init__(self, path: Path, n: int, attrs: dict, chunk: int = 2048, statistics_from_s: float = 0.0,
                 resume: dict | None = None):
        self.path, self.n, self.chunk = Path(path), n, chunk
        self.rows_buffer = np.empty(chunk, dtype=[(name, "f8", (n,)) if name in RECORD_FIELDS else (name, "f8")
                                                  for name in StepData._fields])
        self.buffer = {name: self.rows_buffer[name] for name in StepData._fields}
        for values in self.buffer.values():  # (NaN now, so that its memory is resident from the start:
            values[...] = np.nan             # a short run holds as much as a long one)
        self.buffered = 0
        self.rows = 0
        self.stats = RunningStats(statistics_from_s)
        if resume is not None:  # a checkpoint's position (:meth:`state`): cut the file back to it
            self.file = h5py.File(self.path, "r+", rdcc_nbytes=64 * 1024)
            self.sets = {name: self.file[name] for name in self.buffer}
            self.rows = resume["rows"]
            for ds in self.sets.values():
                ds.resize(self.rows, axis=0)
            self.buffered = len(resume["buffer"]["t"])
            for name, values in resume["buffer"].items():
                self.buffer[name][:self.buffered] = values
            self.stats = resume["stats"]
            self.file.attrs["complete"] = False
            self.file.attrs.pop("note", None)
            return
        # Rows are appended once and never read back: a small chunk cache keeps memory flat.
        self.file = h5py.File(self.path, "w", rdcc_nbytes=64 * 1024)
        self.file.attrs["complete"] = False
        self.file.attrs["statistics_from_s"] = statistics_from_s  # where the summary statistics start (s)
        for key, value in attrs.items():
            self.file.attrs[key] = json.dumps(value) if isinstance(value, (dict, list)) else value
        self.sets = {}
        for name, unit in {**RECORD_FIELDS, **SCALARS}.items():
            shape = (0, n) if name in RECORD_FIELDS else (0,)
            ds = self.file.create_dataset(name, shape=shape, maxshape=(None,) + shape[1:],
                                          chunks=(chunk,) + shape[1:], dtype="f8")
            ds.attrs["unit"] = unit
            self.sets[name] = ds

    def state(self) -> dict:
        """The writer's position for a checkpoint: the rows in the file, the rows still
        buffered (not flushed, so that blocks and the statistics' sums come out as in an
        uninterrupted run) and the statistics; the file is flushed to disk first."""
        import copy

        self.file.flush()
        return {"rows": self.rows, "buffer": {name: values[:self.buffered].copy() for name, values in self.buffer.items()},
                "stats": copy.deepcopy(self.stats)}

    def add(self, data: StepData) -> None:
        i = self.buffered
        self.rows_buffer[i] = data
        self.buffered = i + 1
        if self.buffered == self.chunk:
            self.flush()

    def flush(self) -> None:
        m = self.buffered
        if not m:
            return
        block = {name: values[:m] for name, values in self.buffer.items()}
        self._check_space()
        try:
            for name, values in block.items():
                ds = self.sets[name]
                ds.resize(self.rows + m, axis=0)
                ds[self.rows:] = values
            self.file.flush()
        except (OSError, RuntimeError) as exc:  # HDF5 reports a full disk as a RuntimeError
            raise write_error(exc, self.path) from exc
        self.rows += m
        self.stats.update(block)
        self.buffered = 0

    def _check_space(self) -> None:
        """Refuse a block when the disk could not take it with room to spare: HDF5 leaves a file
        it could not write unreadable, so the run stops while results.h5 can still be closed
        (with its note) as it was after the last block."""
        import errno
        import shutil

        need = 2 * self.rows_buffer.nbytes + SPARE_BYTES
        free = shutil.disk_usage(self.path.parent).free
        if free < need:
            raise OSError(errno.ENOSPC, f"No space left on device ({free:,} bytes free, the next block of "
                                        f"results needs {need:,} with room to close the file)", str(self.path))

    def close_failed(self, note: str) -> None:
        """Close the file of a failed run with ``note`` (``complete`` false) as far as the disk
        still takes it. After a failed write (a full disk) the buffered rows are dropped and
        only the note is tried; if even that fails, the file is left open and unclosed for the
        rest of the process (HDF5 can crash closing a file it could not write): it stays as it
        was flushed last, marked incomplete (``complete`` is false until :meth:`close`)."""
        try:
            self.close(False, note=note)
            return
        except OSError:
            self.buffered = 0
        try:
            self.file.attrs["note"] = note
            self.file.flush()
            self.file.close()
        except (OSError, RuntimeError):
            _ABANDONED.append(self)  # (its datasets too: HDF5 complains when they are freed)

    def close(self, complete: bool, note: str = "") -> None:
        self.flush()
        try:
            self.file.attrs["complete"] = complete
            if note:
                self.file.attrs["note"] = note
            self.file.close()
        except (OSError, RuntimeError) as exc:
            raise write_error(exc, self.path) from exc


_ABANDONED: list = []  # writers whose file could not be written, kept (and unclosed) until the process ends
SPARE_BYTES = 1 << 20  # free space kept beyond two blocks: results.h5's metadata, its note, summary.json


def write_error(exc: BaseException, path: Path) -> OSError:
    """An h5py/HDF5 write failure as an OSError naming the file and the system's reason (HDF5
    puts ``errno = 28`` into a RuntimeError's text for a full disk)."""
    import errno as errno_codes
    import os
    import re

    if isinstance(exc, OSError) and exc.errno:
        return OSError(exc.errno, exc.strerror or os.strerror(exc.errno), str(path))
    found = re.search(r"errno = (\d+)", str(exc))
    code = int(found.group(1)) if found else errno_codes.EIO
    return OSError(code, os.strerror(code), str(path))


def past_preliminary(t: np.ndarray, from_s: float) -> np.ndarray:
    """Which recorded end-of-step times ``t`` lie past the preliminary stage that ends at ``from_s``."""
    return t >= from_s * (1 - 1e-12)


class RunningStats:
    """Extremes and sums over the recorded steps from ``from_s`` on (the preliminary stage
    before it is left out), updated per written block; and, over every recorded step (the
    preliminary stage included: a lost contact is never a start-up effect to leave out), the
    steps without contact per wheelset, the first of them and the largest force."""

    def __init__(self, from_s: float = 0.0):
        self.from_s = from_s
        self.f_max, self.f_min = -np.inf, np.inf
        self.f_max_by_wheelset: list[float] | None = None  # (lists, not arrays: the state compares with ==)
        self.az_sq, self.az_max, self.az_count = 0.0, 0.0, 0
        self.rail_max = 0.0
        self.rail_az_sum, self.rail_az_sq, self.rail_az_max, self.rail_az_count = 0.0, 0.0, 0.0, 0
        self.slab_max: float | None = None  # None: the track has no slab output
        self.rows_all = 0
        self.lost: list[int] | None = None  # steps without contact, per wheelset
        self.first_loss: dict | None = None  # {"wheelset": 1-based, "x_m", "t_s"} of the first
        self.f_peak_all = -np.inf

    def update(self, block: dict) -> None:
        self._contact(block)
        if self.from_s > 0:
            kept = past_preliminary(block["t"], self.from_s)
            if not kept.any():
                return
            block = {name: values[kept] for name, values in block.items()}
        force = block["force"]
        self.f_max = max(self.f_max, float(force.max()))
        self.f_min = min(self.f_min, float(force.min()))
        by_wheelset = force.max(axis=0)
        if self.f_max_by_wheelset is not None:
            by_wheelset = np.maximum(self.f_max_by_wheelset, by_wheelset)
        self.f_max_by_wheelset = by_wheelset.tolist()
        az = block["carbody_az"]
        az = az[np.isfinite(az)]
        self.az_sq += float(np.sum(az**2))
        self.az_count += az.size
        if az.size:
            self.az_max = max(self.az_max, float(np.max(np.abs(az))))
        self.rail_max = max(self.rail_max, float(np.max(block["rail_z"])))
        rail_az = block["rail_az"]
        rail_az = rail_az[np.isfinite(rail_az)]
        if rail_az.size:
            self.rail_az_sum += float(rail_az.sum())
            self.rail_az_sq += float(np.sum(rail_az**2))
            self.rail_az_count += rail_az.size
            self.rail_az_max = max(self.rail_az_max, float(np.max(np.abs(rail_az))))
        slab = block["slab_z"]
        if np.isfinite(slab).any():
            peak = float(np.nanmax(slab))
            self.slab_max = peak if self.slab_max is None else max(self.slab_max, peak)

    def _contact(self, block: dict) -> None:
        """Steps without contact (force <= 0) per wheelset and the first of them."""
        force = block["force"]
        self.rows_all += force.shape[0]
        self.f_peak_all = max(self.f_peak_all, float(force.max()))
        off = force <= 0.0
        counts = off.sum(axis=0)
        self.lost = (counts if self.lost is None else counts + np.asarray(self.lost)).tolist()
        if self.first_loss is None and off.any():
            row, wheelset = np.argwhere(off)[0]
            self.first_loss = {"wheelset": int(wheelset) + 1, "x_m": float(block["x"][row, wheelset]),
                               "t_s": float(block["t"][row])}

    @property
    def contact_loss_fraction(self) -> list[float]:
        """Per wheelset, the part of the recorded steps without contact (0 to 1)."""
        if self.lost is None or not self.rows_all:
            return []
        return [float(v) / self.rows_all for v in self.lost]
