"""Checkpoints of a run, and resuming from one (``vtim run --resume DIR``; docs/cli.md, "Long runs").

A checkpoint is everything a run needs to go on bit for bit as if it had never stopped:

* the scenario (with ``auto`` resolved) and the next step's index;
* the master's own state: the coupler's forces, static offset and iteration count, and the
  scheme's (:meth:`orchestrator.coupling.schemes.Scheme.state`: the FMUs' states serialised with
  ``fmi2SerializeFMUstate``, the rollback scheme's interface compliance, the monolithic
  models' ``get_state``);
* the results writer's position: the rows already in ``results.h5``, the rows still buffered
  and the running statistics, so that the file and the summary come out the same.

It is written into the run folder as ``checkpoint.npz`` at a steady wall-time interval
(atomically: a kill while writing leaves the previous one), and removed when the run completes.
The irregularity is not stored: it is a function of the scenario (its seed), made again.

The file is safe to load (no pickle): arrays, bytes and numpy scalars are stored as arrays of
an ``.npz`` read with ``allow_pickle=False``, everything else as JSON, and the only objects it
can rebuild are the few classes named in :func:`_allowed` (:func:`encode`, :func:`decode`).
"""
from __future__ import annotations

import io
import json
import os
import time
from pathlib import Path

import numpy as np

FILE = "checkpoint.npz"
VERSION = 2  # 2: the writer's buffered rows as arrays per quantity (1: a list of StepData)
DEFAULT_INTERVAL_S = 60.0


class Checkpointer:
    """Writes a checkpoint every ``interval_s`` of wall time (``None``: never)."""

    def __init__(self, folder: Path, scenario: dict, interval_s: float | None = DEFAULT_INTERVAL_S):
        self.path = Path(folder) / FILE
        self.scenario = scenario
        self.interval_s = interval_s
        self.last = time.monotonic()
        self.written = 0

    def due(self) -> bool:
        return self.interval_s is not None and time.monotonic() - self.last >= self.interval_s

    def save(self, next_step: int, coupler, writer) -> None:
        """Write the state after step ``next_step`` − 1 (atomically)."""
        data = {"version": VERSION, "scenario": self.scenario, "next_step": next_step,
                "coupler": coupler_state(coupler), "writer": writer.state()}
        partial = self.path.with_name(self.path.name + ".partial")
        with open(partial, "wb") as f:
            f.write(encode(data))
            f.flush()
            os.fsync(f.fileno())
        os.replace(partial, self.path)
        self.last = time.monotonic()
        self.written += 1

    def remove(self) -> None:
        self.path.unlink(missing_ok=True)


def load(folder: Path) -> dict:
    """The checkpoint of the run in ``folder``; a ValueError naming what is wrong otherwise."""
    from ..errors import ScenarioError

    folder = Path(folder)
    path = folder / FILE
    if not folder.is_dir():
        raise ScenarioError(f"--resume {folder}: no such run folder")
    if not path.exists():
        complete = (folder / "summary.json").exists()
        raise ScenarioError(f"--resume {folder}: " + ("the run is complete; nothing to resume" if complete else
                                                      f"no {FILE} in it (the run stopped before its first checkpoint)"))
    try:
        data = decode(path.read_bytes())
    except Exception as exc:
        raise ScenarioError(f"--resume {folder}: {FILE} cannot be read ({exc})") from None
    if not isinstance(data, dict) or data.get("version") != VERSION:
        raise ScenarioError(f"--resume {folder}: {FILE} is not a vtim checkpoint of version {VERSION}")
    return data


_COUPLER_FIELDS = ("force", "force_before", "offset", "total_iterations", "t_end")


def coupler_state(coupler) -> dict:
    """The coupler's own state and its scheme's."""
    return {"fields": {name: _copy(getattr(coupler, name)) for name in _COUPLER_FIELDS},
            "scheme": coupler._scheme.state()}


def restore_coupler(coupler, state: dict) -> None:
    """Put a freshly started coupler into a checkpoint's state. One throwaway step first: the
    models keep what a step with the same Δt reuses (the track's K_eff⁻¹·f) only once they
    have stepped, so a restored state then steps bit for bit as the original did."""
    coupler.step(0, record=False)
    for name, value in state["fields"].items():
        setattr(coupler, name, _copy(value))
    coupler._scheme.restore(state["scheme"])


def _copy(value):
    return value.copy() if hasattr(value, "copy") else value


def _allowed() -> dict[str, type]:
    """The classes a checkpoint may hold, by name: what the writer's state is made of."""
    from .writer import RunningStats

    return {cls.__name__: cls for cls in (RunningStats,)}


def encode(value) -> bytes:
    """``value`` (nested dicts, lists, tuples, numbers, strings, None, numpy arrays and scalars,
    bytes, and the classes of :func:`_allowed`) as the bytes of an ``.npz``: the arrays as its
    members, the structure as JSON in member ``structure``."""
    arrays: dict[str, np.ndarray] = {}
    allowed = _allowed()

    def enc(v):
        if isinstance(v, (np.ndarray, np.generic)):
            key = f"a{len(arrays)}"
            arrays[key] = np.asarray(v)
            return {"array": key, "scalar": isinstance(v, np.generic)}
        if isinstance(v, (bytes, bytearray)):
            key = f"a{len(arrays)}"
            arrays[key] = np.frombuffer(bytes(v), dtype=np.uint8)
            return {"bytes": key}
        if v is None or isinstance(v, (bool, int, float, str)):
            return {"value": v}
        if isinstance(v, (list, tuple)):
            return {"tuple" if isinstance(v, tuple) else "list": [enc(item) for item in v]}
        if isinstance(v, dict):
            return {"dict": [[enc(k), enc(item)] for k, item in v.items()]}
        if allowed.get(type(v).__name__) is type(v):
            return {"object": type(v).__name__, "fields": enc(vars(v))}
        raise TypeError(f"a checkpoint cannot hold a {type(v).__module__}.{type(v).__qualname__}")

    structure = json.dumps(enc(value), allow_nan=True)
    buffer = io.BytesIO()
    np.savez(buffer, structure=np.frombuffer(structure.encode(), dtype=np.uint8), **arrays)
    return buffer.getvalue()


def decode(data: bytes):
    """The value :func:`encode` wrote; a ValueError for anything else."""
    allowed = _allowed()
    with np.load(io.BytesIO(data), allow_pickle=False) as npz:
        arrays = {key: npz[key] for key in npz.files}

    def dec(node):
        (kind, body), *extra = node.items()
        if kind == "value":
            return body
        if kind == "array":
            return arrays[body][()] if node["scalar"] else arrays[body]
        if kind == "bytes":
            return arrays[body].tobytes()
        if kind in ("list", "tuple"):
            items = [dec(item) for item in body]
            return tuple(items) if kind == "tuple" else items
        if kind == "dict":
            return {dec(k): dec(v) for k, v in body}
        if kind == "object" and body in allowed:
            obj = object.__new__(allowed[body])
            vars(obj).update(dec(node["fields"]))
            return obj
        raise ValueError(f"unknown entry {kind!r} in a checkpoint")

    return dec(json.loads(arrays.pop("structure").tobytes().decode()))
