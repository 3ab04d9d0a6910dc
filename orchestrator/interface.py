"""The FMU variable names the coupling reads and writes (../shared/INTERFACE.md): per wheelset or
contact ``prefix[i].field`` and the compliance matrix ``prefix[i].compliance[k]``, i, k from 1."""
from __future__ import annotations


def wheelset_names(prefix: str, n: int, field_: str) -> list[str]:
    """``prefix[1].field_`` … ``prefix[n].field_``."""
    return [f"{prefix}[{i + 1}].{field_}" for i in range(n)]


def matrix_names(prefix: str, n: int) -> list[str]:
    """The n × n compliance names ``prefix[i].compliance[k]``, row by row."""
    return [f"{prefix}[{i + 1}].compliance[{k + 1}]" for i in range(n) for k in range(n)]
