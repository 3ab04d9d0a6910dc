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

import hashlib
import io
import json
import os
import time
from pathlib import Path

import numpy as np

FILE = "checkpoint.npz"
VERSION = 3  # 3: the run's identity (2: the writer's buffered rows as arrays per quantity; 1: a list of StepData)
DEFAULT_INTERVAL_S = 60.0
IDENTITY_ATTR = "run_identity"  # the same identity, in results.h5's attributes


def run_identity(scenario: dict, fmus: dict[str, str], steps: int) -> dict:
    """What makes a run this run: the SHA-256 of its scenario (as ``describe`` gives it), the
    content hashes of its FMUs by role (none for the monolithic scheme) and its step count.
    A checkpoint is only taken for the run whose results.h5 carries the same identity."""
    text = json.dumps(scenario, sort_keys=True, default=repr)
    return {"scenario_sha256": hashlib.sha256(text.encode()).hexdigest(), "fmus": dict(sorted(fmus.items())),
            "steps": int(steps)}


class Checkpointer:
    """Writes a checkpoint every ``interval_s`` of wall time (``None``: never)."""

    def __init__(self, folder: Path, scenario: dict, interval_s: float | None = DEFAULT_INTERVAL_S,
                 identity: dict | None = None):
        self.path = Path(folder) / FILE
        self.scenario = scenario
        self.identity = identity
        self.interval_s = interval_s
        self.last = time.monotonic()
        self.written = 0

    def due(self) -> bool:
        return self.interval_s is not None and time.monotonic() - self.last >= self.interval_s

    def save(self, next_step: int, coupler, writer) -> None:
        """Write the state after step ``next_step`` − 1 (atomically)."""
        data = {"version": VERSION, "scenario": self.scenario, "identity": self.identity, "next_step": next_step,
                "coupler": coupler_state(coupler), "writer": writer.state()}
        partial = self.path.with_name(self.path.name + ".partial")
        try:
            with open(partial, "wb") as f:
                f.write(encode(data))
                f.flush()
                os.fsync(f.fileno())
            os.replace(partial, self.path)
        finally:  # a full disk: no partial file left, the previous checkpoint kept
            partial.unlink(missing_ok=True)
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
        raise ScenarioError(f"--resume {folder}: {FILE} is not a vtim checkpoint of version {VERSION} "
                            f"(version {data.get('version') if isinstance(data, dict) else None!r})")
    return data


def check_resumable(folder: Path, state: dict, identity: dict, recorded_rows) -> None:
    """Refuse a checkpoint that is not of the run in ``folder``: its identity must be the one
    results.h5 carries (``IDENTITY_ATTR``) and the one the run has now (same scenario, same FMU
    contents, same step count), and its position must lie within results.h5: ``next_step`` in
    1..steps, its rows no more than the file holds, and rows + buffered the rows recorded up
    to ``next_step`` (``recorded_rows(next_step)``)."""
    from ..errors import HostEnvironmentError

    where = f"--resume {folder}: {FILE}"
    results = Path(folder) / "results.h5"
    try:
        import h5py

        with h5py.File(results, "r") as f:
            stored = json.loads(f.attrs.get(IDENTITY_ATTR, "null"))
            rows_in_file = int(f["t"].shape[0])
    except (OSError, KeyError, ValueError) as exc:
        raise HostEnvironmentError(f"--resume {folder}: {results} cannot be read ({' '.join(str(exc).split())}); "
                                   "the run cannot go on: start it again") from None
    if state.get("identity") != stored:
        raise HostEnvironmentError(f"{where} belongs to another run than {results} (its scenario, FMUs or step "
                                   "count differ); it is refused")
    for key, what in (("scenario_sha256", "the scenario"), ("fmus", "the FMUs (rebuilt or replaced since)"),
                      ("steps", "the step count")):
        if identity[key] != stored[key]:
            raise HostEnvironmentError(f"{where}: {what} differ from those the run started with, so it cannot go "
                                       "on bit for bit; start it again")
    steps, next_step = identity["steps"], state.get("next_step")
    writer = state.get("writer") or {}
    rows = writer.get("rows")
    buffered = len((writer.get("buffer") or {}).get("t", ()))
    if (not isinstance(next_step, int) or not 1 <= next_step <= steps or not isinstance(rows, int)
            or not 0 <= rows <= rows_in_file or rows + buffered != recorded_rows(next_step)):
        raise HostEnvironmentError(f"{where}: next_step = {next_step!r} with {rows!r} rows written is not a position "
                                   f"of this run (steps 1..{steps}, {rows_in_file} rows in {results.name}); "
                                   "it is refused")


_COUPLER_FIELDS = ("force", "force_before", "offset", "total_iterations", "t_end")


def coupler_state(coupler) -> dict:
    """The coupler's own state and its scheme's."""
    return {"fields": {name: _copy(getattr(coupler, name)) for name in _COUPLER_FIELDS},
            "scheme": coupler._scheme.state()}


def restore_coupler(coupler, state: dict) -> None:
    """Put a freshly started coupler into a checkpoint's state. One throwaway step first: a
    Newmark track (``rho_infinity`` = 1) steps from equilibrium with K_eff⁻¹·f of its committed
    forces kept from its last step, and ``SlabTrack.set_state`` keeps that only for the step
    size of a stepper the model has, which a model that has not stepped lacks; without the
    step the first resumed step would be a full one, equal only to round-off
    (tests/test_resume.py, ``..._from_an_equilibrium_step_of_a_newmark_track``)."""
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
