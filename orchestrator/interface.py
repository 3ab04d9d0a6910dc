"""The FMU variable names the coupling reads and writes (../shared/INTERFACE.md): per wheelset or
contact ``prefix[i].field`` and the compliance entries ``prefix[i].compliance[k]``, i, k from 1, of which
an FMU may leave out those that are zero (:class:`CompliancePattern`)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def wheelset_names(prefix: str, n: int, field_: str) -> list[str]:
    """``prefix[1].field_`` … ``prefix[n].field_``."""
    return [f"{prefix}[{i + 1}].{field_}" for i in range(n)]




CONTACT_TRACK_SIGNALS = ("x", "z", "vz", "az", "static_load")
"""Per wheelset, the vehicle outputs the track FMU with contact takes as inputs of the same name
(INTERFACE.md, "Track FMU with contact"), besides the compliance entries."""


def contact_track_signals(n: int, is_output, is_input) -> list[str]:
    """The names a vehicle FMU of n wheelsets passes to the track FMU with contact, wheelset by
    wheelset: ``wheelset[i].x``, ``.z``, ``.vz``, ``.az``, ``.static_load`` and ``.compliance[k]``
    where the vehicle has it as an output (``is_output(name)``) and the track as an input
    (``is_input(name)``). The track's ``wheelset[i].force`` outputs go back to the vehicle."""
    return [name for i in range(1, n + 1)
            for name in [f"wheelset[{i}].{s}" for s in CONTACT_TRACK_SIGNALS]
            + [f"wheelset[{i}].compliance[{k}]" for k in range(1, n + 1)]
            if is_output(name) and is_input(name)]


def diagonal_names(prefix: str, n: int) -> list[str]:
    """``prefix[i].compliance[i]``: the compliance entries a master requires (INTERFACE.md)."""
    return [f"{prefix}[{i + 1}].compliance[{i + 1}]" for i in range(n)]


@dataclass(frozen=True)
class CompliancePattern:
    """The compliance entries an FMU has (INTERFACE.md: absent entries are zero): their names,
    row by row, and their row i and column k (from 0); ``reach`` = max |i − k|."""

    names: list[str]
    rows: np.ndarray
    cols: np.ndarray

    @property
    def reach(self) -> int:
        return int(np.max(np.abs(self.rows - self.cols))) if self.rows.size else 0

    @classmethod
    def of(cls, has, prefix: str, n: int) -> "CompliancePattern":
        """The pattern of the entries for which ``has(name)`` holds, probing each name once."""
        entries = [(i, k) for i in range(n) for k in range(n) if has(f"{prefix}[{i + 1}].compliance[{k + 1}]")]
        rows = np.array([i for i, _ in entries], dtype=np.intp)
        cols = np.array([k for _, k in entries], dtype=np.intp)
        return cls([f"{prefix}[{i + 1}].compliance[{k + 1}]" for i, k in entries], rows, cols)

    def positions(self, n: int, reach: int) -> np.ndarray:
        """Where the entries go in the coupling's storage for ``reach``: band storage n × (2 reach + 1),
        entry (i, k) at i·w + k − i + reach, when 2 reach + 1 < n; else dense n × n, at i·n + k."""
        w = 2 * reach + 1
        return self.rows * w + self.cols - self.rows + reach if w < n else self.rows * n + self.cols
