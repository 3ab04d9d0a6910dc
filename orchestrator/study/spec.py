"""Study files: a base scenario, a sweep and an ensemble, expanded into checked cases.

```toml
[study]
name = "speed-pads"                      # default: the file's stem
metrics = ["wheel_rail_force_max_N"]     # default: every numeric field of summary.json

[base]
scenario = "base.toml"                   # optional, relative to the study file
run = { distance_m = 300, coupling = "feedthrough" }   # inline scenario sections, over the file

[sweep]
mode = "grid"                            # grid (full factorial, default) | zip (lists walked together)
"run.speed_kmh" = [250, 300, 350]        # any scenario key by its dotted name: a list,
track.parameters.pad_stiffness = { start = 3e7, stop = 1.2e8, num = 4 }   # or { start, stop, num | step }

[ensemble]
seeds = 4                                # irregularity.seed = 1..4 for every sweep point (or a list)
```

Unknown keys are errors. Every case is a complete scenario checked up front by
``orchestrator.scenario.from_dict`` and, for FMU parameters, against the FMU's model
description, so a study with one bad case is refused before anything runs or is written.
Unless the base scenario or the sweep sets it, ``output.statistics_from_m`` is
:data:`DEFAULT_STATISTICS_FROM_M` (the car body's start transient, README "Scenario reference").
"""
from __future__ import annotations

import copy
import itertools
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

from .engine import Case
from .table import SUMMARY_METRICS

DEFAULT_STATISTICS_FROM_M = 120.0
MAX_CASES = 10_000
"""Cases a study may have unless ``--max-cases`` raises it: each is one run and one folder."""
MAX_FILE_BYTES = 1_000_000
"""Size of a study file: its lists are values to sweep, not data."""
# keys that set one quantity two ways: a study may not sweep both (README "Scenario reference")
CONFLICTS = ({"run.speed_kmh", "run.speed_m_s"}, {"run.distance_m", "run.duration_s"})
SECTIONS = {"study": {"name", "metrics"}, "base": None, "sweep": None, "ensemble": {"seeds"}}
MODES = ("grid", "zip")


class StudyError(ValueError):
    """The study file is not valid; the message names the file, the key (and case) and why."""


@dataclass(frozen=True)
class Study:
    name: str
    source: str
    data: dict            # the study file as read
    keys: tuple           # swept keys (dotted names), in the file's order
    mode: str
    seeds: tuple | None   # ensemble seeds, or None
    metrics: tuple | None
    cases: tuple          # of engine.Case


def load(path: str | Path, *, check_cases: bool = True, max_cases: int | None = None) -> Study:
    """Read, expand and check a study file (every case, before anything runs). With
    ``check_cases=False`` the cases are not yet checked as scenarios: call :func:`check`.
    A study of more than ``max_cases`` (default :data:`MAX_CASES`) is refused before its
    cases are made, from the lengths of its sweeps and seeds."""
    path = Path(path)
    max_cases = MAX_CASES if max_cases is None else max_cases
    try:
        size = path.stat().st_size
    except OSError:
        size = 0  # _read_toml says why it cannot be read
    if size > MAX_FILE_BYTES:
        raise StudyError(f"study file {path} is {size:,} bytes, more than the limit of {MAX_FILE_BYTES:,}: "
                         "give long lists as ranges ({ start, stop, num })")
    data = _read_toml(path, "study file")
    where = str(path)
    for section, content in data.items():
        if section not in SECTIONS:
            raise StudyError(f"{where}: unknown section [{section}]; allowed: {', '.join(SECTIONS)}")
        if not isinstance(content, dict):
            raise StudyError(f"{where}: [{section}] must be a table")
        allowed = SECTIONS[section]
        unknown = sorted(set(content) - allowed) if allowed is not None else []
        if unknown:
            raise StudyError(f"{where}: unknown key {section}.{unknown[0]}; allowed: {', '.join(sorted(allowed))}")
    info = data.get("study", {})
    name = info.get("name", path.stem)
    if not _folder_name(name):
        raise StudyError(f"{where}: study.name = {name!r} is not allowed: must be a folder name (1 to 100 characters, "
                         "no '/', '\\' or control characters, not starting with '.')")
    metrics = info.get("metrics")
    if metrics is not None and not (isinstance(metrics, list) and metrics and all(isinstance(m, str) for m in metrics)):
        raise StudyError(f"{where}: study.metrics = {metrics!r} is not allowed: must be a non-empty list of "
                         "summary.json keys")
    unknown = [m for m in metrics or () if m not in SUMMARY_METRICS]
    if unknown:
        raise StudyError(f"{where}: study.metrics: {unknown[0]!r} is not a number summary.json has; "
                         f"choose from {', '.join(SUMMARY_METRICS)}")
    base = _base(data.get("base", {}), path)
    sweep = dict(data.get("sweep", {}))
    mode = sweep.pop("mode", "grid")
    if mode not in MODES:
        raise StudyError(f"{where}: sweep.mode = {mode!r} is not allowed: choose grid or zip")
    specs = {}
    for key, spec in _flatten(sweep):
        if key in specs:  # run.speed_kmh and "run.speed_kmh": TOML keeps both
            raise StudyError(f"{where}: sweep key {key} is given twice (dotted and quoted); give it once")
        specs[key] = spec
    _check_keys(specs, where)
    sizes = {key: _count(key, spec, where) for key, spec in specs.items()}
    seeds_spec = (data.get("ensemble") or {}).get("seeds")
    n_seeds = seeds_spec if isinstance(seeds_spec, int) and not isinstance(seeds_spec, bool) else None
    total = (math.prod(sizes.values()) if mode == "grid" else max(sizes.values(), default=1)) * max(n_seeds or 1, 1)
    if total > max_cases:
        raise StudyError(f"{where}: the study has {total:,} cases, more than the limit of {max_cases:,}; "
                         "sweep fewer values, or raise the limit with --max-cases N")
    axes = {key: _values(key, spec, where) for key, spec in specs.items()}
    seeds = _seeds(data.get("ensemble"), where)
    if seeds is not None and "irregularity.seed" in axes:
        raise StudyError(f"{where}: sweep key irregularity.seed and [ensemble] seeds both set the seed; use one")
    if not _has(base, "output.statistics_from_m") and "output.statistics_from_m" not in axes:
        base.setdefault("output", {})["statistics_from_m"] = DEFAULT_STATISTICS_FROM_M
    cases = _cases(base, axes, mode, seeds, where)
    study = Study(name, where, data, tuple(axes), mode, seeds, tuple(metrics) if metrics else None, tuple(cases))
    if check_cases:
        check(study)
    return study


def _base(section: dict, path: Path) -> dict:
    """The base scenario dict: the file ``base.scenario`` names, with the inline sections over it."""
    inline = copy.deepcopy(section)
    file = inline.pop("scenario", None)
    base = {}
    if file is not None:
        if not isinstance(file, str):
            raise StudyError(f"{path}: base.scenario = {file!r} is not allowed: must be a path to a scenario TOML")
        base = _read_toml(path.parent / file, f"{path}: base.scenario")
    return _merge(base, inline)


def _read_toml(path: Path, what: str) -> dict:
    try:
        return tomllib.loads(path.read_text())
    except OSError as exc:
        raise StudyError(f"{what} {path} cannot be read ({exc.strerror})") from None
    except tomllib.TOMLDecodeError as exc:
        raise StudyError(f"{what} {path} is not valid TOML: {exc}") from None


def _merge(base: dict, over: dict) -> dict:
    out = copy.deepcopy(base)
    for key, value in over.items():
        out[key] = _merge(out[key], value) if isinstance(value, dict) and isinstance(out.get(key), dict) else value
    return out


def _is_range(value) -> bool:
    return isinstance(value, dict) and "start" in value


def _flatten(table: dict, prefix: str = ""):
    """(dotted key, value spec) pairs: ``run.speed_kmh = [...]`` and ``"run.speed_kmh" = [...]`` alike."""
    for key, value in table.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict) and not _is_range(value):
            yield from _flatten(value, name + ".")
        else:
            yield name, value


def _folder_name(name) -> bool:
    """A study name that is one safe folder name: not '.', '..' or hidden, no separator."""
    return (isinstance(name, str) and 0 < len(name) <= 100 and not name.startswith(".")
            and not any(c in name for c in "/\\") and name.isprintable())


def _check_keys(specs: dict, where: str) -> None:
    """Sweep keys name one scenario value each: not a section or a table, not two of one quantity."""
    from ..scenario import _SECTIONS as sections
    for key, spec in specs.items():
        values = spec if isinstance(spec, list) else []
        if "." not in key or key in sections or any(isinstance(v, dict) for v in values):
            raise StudyError(f"{where}: sweep key {key} is not allowed: sweep one value at a time by its dotted "
                             f"name (e.g. run.speed_kmh, track.parameters.pad_stiffness), not a section or table")
    for pair in CONFLICTS:
        if pair <= set(specs):
            first, second = sorted(pair)
            raise StudyError(f"{where}: sweep keys {first} and {second} both set one quantity; sweep one of them")


def _count(key: str, spec, where: str) -> int:
    """How many values a sweep key has, without making them (a range of 10⁷ is refused by count)."""
    if isinstance(spec, list) or not _is_range(spec):
        return len(spec) if isinstance(spec, list) else 1  # (_values says what is wrong)
    if "num" in spec:
        num = spec["num"]
        return num if isinstance(num, int) and not isinstance(num, bool) and num >= 1 else 1
    try:
        count = math.floor((spec["stop"] - spec["start"]) / spec["step"] * (1 + 1e-12) + 1e-9) + 1
    except (KeyError, TypeError, ZeroDivisionError, OverflowError, ValueError):
        return 1  # (_values says what is wrong)
    return max(count, 1)


def _values(key: str, spec, where: str) -> list:
    if isinstance(spec, list):
        if not spec:
            raise StudyError(f"{where}: sweep key {key} = [] is not allowed: give at least one value")
        return spec
    if not _is_range(spec):
        raise StudyError(f"{where}: sweep key {key} = {spec!r} is not allowed: give a list of values or "
                         "{ start, stop, num } or { start, stop, step }")
    unknown = sorted(set(spec) - {"start", "stop", "num", "step"})
    if unknown or "stop" not in spec or ("num" in spec) == ("step" in spec):
        raise StudyError(f"{where}: sweep key {key} = {spec!r} is not allowed: a range is "
                         "{ start, stop, num } or { start, stop, step }")
    numbers = {k: v for k, v in spec.items()}
    for k, v in numbers.items():
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise StudyError(f"{where}: sweep key {key}: {k} = {v!r} is not allowed: must be a finite number")
    start, stop = spec["start"], spec["stop"]
    if "num" in spec:
        num = spec["num"]
        if not isinstance(num, int) or num < 1:
            raise StudyError(f"{where}: sweep key {key}: num = {num!r} is not allowed: must be a whole number >= 1")
        if num == 1:
            return [start]
        return [start + (stop - start) * k / (num - 1) for k in range(num)]
    step = spec["step"]
    if step == 0 or (stop - start) * step < 0:
        raise StudyError(f"{where}: sweep key {key}: step = {step!r} is not allowed: must be non-zero and "
                         f"lead from start = {start!r} to stop = {stop!r}")
    count = math.floor((stop - start) / step * (1 + 1e-12) + 1e-9) + 1
    return [start + k * step for k in range(count)]


def _seeds(section, where: str) -> tuple | None:
    if section is None:
        return None
    seeds = section.get("seeds")
    if isinstance(seeds, int) and not isinstance(seeds, bool) and seeds >= 1:
        return tuple(range(1, seeds + 1))
    if (isinstance(seeds, list) and seeds and len(set(seeds)) == len(seeds)
            and all(isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in seeds)):
        return tuple(seeds)
    raise StudyError(f"{where}: ensemble.seeds = {seeds!r} is not allowed: a whole number N >= 1 "
                     "(seeds 1..N) or a list of distinct whole numbers >= 0")


def _has(scenario: dict, key: str) -> bool:
    node = scenario
    for part in key.split("."):
        if not isinstance(node, dict) or part not in node:
            return False
        node = node[part]
    return True


def _set(scenario: dict, key: str, value, where: str) -> None:
    parts = key.split(".")
    if parts[0] == "irregularity" and "irregularity" not in scenario:
        from ..scenario import Scenario

        scenario["irregularity"] = dict(Scenario().irregularity)  # a key of the default sample is set
    node = scenario
    for i, part in enumerate(parts[:-1]):
        node = node.setdefault(part, {})
        if not isinstance(node, dict):
            raise StudyError(f"{where}: sweep key {key}: {'.'.join(parts[:i + 1])} is not a table")
    if key in ("run.speed_kmh", "run.speed_m_s"):  # one speed: the swept one replaces the base's
        node.pop("speed_m_s" if key == "run.speed_kmh" else "speed_kmh", None)
    node[parts[-1]] = value


def _cases(base: dict, axes: dict, mode: str, seeds, where: str) -> list[Case]:
    keys = list(axes)
    if mode == "zip":
        lengths = {key: len(values) for key, values in axes.items()}
        if len(set(lengths.values())) > 1:
            raise StudyError(f"{where}: sweep.mode = 'zip' needs lists of one length, got "
                             + ", ".join(f"{k}: {n}" for k, n in lengths.items()))
        points = list(zip(*axes.values()))
    else:
        points = list(itertools.product(*axes.values()))
    combos = [(point, seed) for point in points for seed in (seeds or (None,))]
    width = max(3, len(str(len(combos))))
    cases = []
    for i, (point, seed) in enumerate(combos):
        scenario = copy.deepcopy(base)
        values = dict(zip(keys, point))
        for key, value in values.items():
            _set(scenario, key, value, where)
        if seed is not None:
            _set(scenario, "irregularity.seed", seed, where)
        irregularity = scenario.get("irregularity", {"type": "psd", "seed": 1})
        if seed is not None and irregularity.get("type") != "psd":
            raise StudyError(f"{where}: [ensemble] seeds need irregularity.type = 'psd' (a seeded sample), "
                             f"got {irregularity.get('type')!r}")
        own_seed = irregularity.get("seed", 1) if irregularity.get("type", "psd") == "psd" else None
        cases.append(Case(f"case-{i + 1:0{width}d}", scenario, values, own_seed))
    return cases


def check(study: Study) -> None:
    """Each case must be a valid scenario (``scenario.from_dict``) whose FMU parameters exist
    with the right type; the first bad one raises StudyError naming the case. An FMU's model
    description is read once per study (per FMU and build options), not once per case."""
    from ..errors import BuildError, InterfaceError, ScenarioError
    from ..run import check_parameters, fmu_parameters, track_options
    from ..scenario import from_dict

    described = {}
    where = study.source
    short = []  # cases whose statistics cover less than half of their run
    for case in study.cases:
        label = f"{where}: case {case.id}" + (f" ({_describe(case)})" if case.values or case.seed is not None else "")
        try:
            scenario = from_dict(case.scenario, source=label)
            if scenario.statistics_start_m > 0.5 * scenario.run_distance:
                short.append((case.id, scenario))
            for side, parameters in (("vehicle", scenario.vehicle_parameters), ("track", scenario.track_parameters)):
                key = ((side, scenario.vehicle, repr(scenario.vehicle_build)) if side == "vehicle"
                       else (side, scenario.track, repr(track_options(scenario))))
                if key not in described:
                    described[key] = fmu_parameters(scenario, side)
                check_parameters(side, parameters, described[key])
        except (ScenarioError, InterfaceError, BuildError) as exc:
            message = " ".join(str(exc).split())
            raise StudyError(message if message.startswith(label) else f"{label}: {message}") from None
    if short:
        import warnings

        first, scenario = short[0]
        warnings.warn(f"{where}: in {len(short)} of {len(study.cases)} cases (first {first}) the statistics start "
                      f"after {scenario.statistics_start_m:.4g} m (output.statistics_from_m) of a "
                      f"{scenario.run_distance:.4g} m run: less than half of the run is in them", stacklevel=2)


def _describe(case: Case) -> str:
    parts = [f"{k} = {v!r}" for k, v in case.values.items()]
    return ", ".join(parts + ([f"seed {case.seed}"] if case.seed is not None else []))
