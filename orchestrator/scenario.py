"""Scenarios: what a run simulates, from TOML or the built-in default (docs/scenario.md).

Unknown keys are errors, so a typo never silently falls back to a default.
"""
from __future__ import annotations

import functools
import math
import os
import tomllib
from dataclasses import dataclass, field, fields
from pathlib import Path

from fmu_track.contact import Hertz

from . import excitation as irr
from .coupling.schemes import AUTO, SCHEMES
from .errors import ScenarioError


FMU_KINDS = ("python", "native")
"""What the built-in FMUs are built as (``run.fmus``): pythonfmu (the default) or native C."""
FMI_VERSIONS = (2, 3)
"""The FMI versions of the native built-in FMUs (``run.fmi``); the pythonfmu ones are FMI 2.0."""


@dataclass(frozen=True)
class Scenario:
    vehicle: str = "car"  # built-in FMU name (car, train, moving-loads) or a path to an FMU
    vehicle_parameters: dict = field(default_factory=dict)
    vehicle_build: dict = field(default_factory=dict)  # build options, e.g. {"n_cars": 3}
    track: str = "track"
    track_parameters: dict = field(default_factory=dict)
    speed_m_s: float = 350 / 3.6
    distance_m: float = 1000.0
    duration_s: float | None = None  # run time instead of distance (needed when speed is 0)
    dt_s: float = 1e-4
    x_start_m: float = 0.0
    coupling: str = AUTO  # or a scheme of orchestrator.coupling.schemes; auto: the best the two FMUs support
    fmus: str = "python"  # the kind of the built-in FMUs: "python" (pythonfmu) or "native" (C, docs/native-fmus.md)
    fmi: int = 2  # the FMI version of the native built-in FMUs: 2 or 3 (FMU files given by path: their own)
    mode: str = "moving"  # or "fixed-point": the vehicle stands, the irregularity moves (FPE)
    extrapolate: bool = False
    irregularity: dict = field(default_factory=lambda: {"type": "psd", "psd": "china-ballastless", "seed": 1})
    output_every: int = 1
    statistics_from_m: float | None = None  # distance run before the summary statistics start (the
    # paper's M); None: the default rule, see statistics_start_m
    plots: bool = True
    wheel_radius_m: float = 0.43
    contact_law: str = "zhai"  # or "paper-eq14" (fmu_track/contact.py)
    rail_head_radius_m: float = 0.3  # rail-head crown radius, used by contact_law = "paper-eq14"
    max_steps: int | None = None  # allow more steps than MAX_STEPS

    def __post_init__(self):
        for name in ("distance_m", "dt_s"):
            value = getattr(self, name)
            if not (_number(value) and value > 0):
                raise ScenarioError(f"run.{name} = {_show(value)} is not allowed: must be a number > 0")
        if not (_number(self.speed_m_s) and self.speed_m_s >= 0):
            raise ScenarioError(f"run.speed_m_s = {_show(self.speed_m_s)} is not allowed: must be a number >= 0")
        if not _number(self.x_start_m):
            raise ScenarioError(f"run.x_start_m = {_show(self.x_start_m)} is not allowed: must be a number")
        if self.duration_s is not None and not (_number(self.duration_s) and self.duration_s > 0):
            raise ScenarioError(f"run.duration_s = {_show(self.duration_s)} is not allowed: must be a number > 0")
        if self.speed_m_s == 0 and self.duration_s is None:
            raise ScenarioError("speed = 0 needs run.duration_s: with a standing vehicle a distance means nothing")
        if self.coupling not in (AUTO, *SCHEMES):
            raise ScenarioError(f"run.coupling = {_show(self.coupling)} is not allowed: choose one of {', '.join((AUTO, *SCHEMES))}")
        if self.fmus not in FMU_KINDS:
            raise ScenarioError(f"run.fmus = {_show(self.fmus)} is not allowed: choose one of {', '.join(FMU_KINDS)}")
        if self.fmi not in FMI_VERSIONS or isinstance(self.fmi, bool):
            raise ScenarioError(f"run.fmi = {_show(self.fmi)} is not allowed: choose 2 or 3")
        if self.fmi == 3 and self.fmus != "native":
            raise ScenarioError(f"run.fmi = 3 is not allowed with run.fmus = {_show(self.fmus)}: the pythonfmu FMUs "
                                f"are FMI 2.0; set run.fmus = \"native\" (FMU files given by path run in their own version)")
        if self.mode not in ("moving", "fixed-point"):
            raise ScenarioError(f"run.mode = {_show(self.mode)} is not allowed: choose moving or fixed-point")
        if not (isinstance(self.output_every, int) and not isinstance(self.output_every, bool) and self.output_every >= 1):
            raise ScenarioError(f"output.every = {_show(self.output_every)} is not allowed: must be a whole number >= 1")
        try:
            self.hertz()
        except ValueError as exc:
            raise ScenarioError(f"contact: {' '.join(str(exc).split())}") from None
        m = self.statistics_from_m
        if m is not None and not (isinstance(m, (int, float)) and not isinstance(m, bool) and math.isfinite(m) and m >= 0):
            raise ScenarioError(f"output.statistics_from_m = {m!r} is not allowed: must be a number >= 0")
        covered = self.distance_m if self.duration_s is None else self.speed_m_s * self.duration_s
        if m is not None and m > 0 and m >= covered:
            raise ScenarioError(f"output.statistics_from_m = {m!r} m is not allowed: must be shorter than the "
                                f"{covered:g} m the run covers, or 0")

    def to_dict(self) -> dict:
        """The scenario as TOML sections, the inverse of :func:`from_dict`:
        ``from_dict(s.to_dict()) == s`` (write it with ``tomli_w.dumps``). Every key is written but
        unset ones (None) and empty tables; ``run.speed_m_s`` (exact) rather than ``speed_kmh``;
        with ``run.duration_s`` no ``distance_m`` (the two exclude each other)."""
        sections = {}
        for section, keys in _SECTIONS.items():
            if keys is None:  # [irregularity]: its keys depend on its type
                sections[section] = dict(self.irregularity)
                continue
            body = {}
            for key, (name, _) in keys.items():
                value = getattr(self, name)
                if key == "speed_kmh" or value is None or value == {} or (
                        key == "distance_m" and self.duration_s is not None):
                    continue
                body[key] = dict(value) if isinstance(value, dict) else value
            if body:
                sections[section] = body
        return sections

    def hertz(self) -> Hertz:
        """The wheel–rail contact law of ``[contact]``."""
        return Hertz(self.wheel_radius_m, law=self.contact_law, rail_head_radius=self.rail_head_radius_m)

    @property
    def run_distance(self) -> float:
        """Distance the irregularity passes under the wheels over the run (m)."""
        return self.steps * self.dt_s * self.speed_m_s

    @property
    def statistics_start_m(self) -> float:
        """Distance run before the summary statistics start: ``statistics_from_m`` if set, else
        the default rule min(:data:`SETTLING_TIME_S` × speed, half the distance covered)."""
        if self.statistics_from_m is not None:
            return float(self.statistics_from_m)
        return min(SETTLING_TIME_S * self.speed_m_s, 0.5 * self.run_distance)

    @property
    def statistics_rule(self) -> str:
        """How :attr:`statistics_start_m` was chosen (written to summary.json)."""
        if self.statistics_from_m is not None:
            return "output.statistics_from_m of the scenario"
        return (f"default: min({SETTLING_TIME_S:g} s x speed, half the run) - the car body's start transient "
                "(bounce and pitch, time constants up to 0.41 s) left out")

    @property
    def statistics_from_s(self) -> float:
        """Time at which the summary statistics start: :attr:`statistics_start_m` run at speed."""
        m = self.statistics_start_m
        return m / self.speed_m_s if m > 0 else 0.0

    @property
    def vehicle_speed(self) -> float:
        """Speed the vehicle model runs at: 0 in fixed-point mode."""
        return 0.0 if self.mode == "fixed-point" else self.speed_m_s

    @property
    def irregularity_speed(self) -> float:
        """Speed the irregularity moves under the wheels: the running speed in fixed-point mode."""
        return self.speed_m_s if self.mode == "fixed-point" else 0.0

    @property
    def steps(self) -> int:
        if self.duration_s is not None:
            return max(1, math.ceil(self.duration_s / self.dt_s - 1e-9))
        return max(1, math.ceil(self.distance_m / (self.speed_m_s * self.dt_s) - 1e-9))


SETTLING_TIME_S = 1.2
"""Default start of the statistics in time: the paper car's body starts at rest and its bounce
and pitch modes (1.07 and 1.16 Hz, 36–39 % damped, time constants 0.35–0.41 s) need about
three time constants, 1.2 s (117 m at 350 km/h), to reach their random steady state."""

def _number(value) -> bool:
    """A TOML number (int or float, finite), never a boolean."""
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _kind(check, allowed: str):
    return check, allowed


_NUMBER = _kind(_number, "a number")
_POSITIVE = _kind(lambda v: _number(v) and v > 0, "a number > 0")
_NON_NEGATIVE = _kind(lambda v: _number(v) and v >= 0, "a number >= 0")
_WHOLE = _kind(lambda v: isinstance(v, int) and not isinstance(v, bool) and v >= 1, "a whole number >= 1")
_BOOL = _kind(lambda v: isinstance(v, bool), "true or false")
_TEXT = _kind(lambda v: isinstance(v, str) and v != "", "a non-empty string")
_TABLE = _kind(lambda v: isinstance(v, dict), "a table, e.g. { name = value }")

# section -> key -> (Scenario field, what the value must be)
_SECTIONS = {
    "vehicle": {"model": ("vehicle", _TEXT), "parameters": ("vehicle_parameters", _TABLE),
                "build": ("vehicle_build", _TABLE)},
    "track": {"fmu": ("track", _TEXT), "parameters": ("track_parameters", _TABLE)},
    "run": {"speed_kmh": ("speed_m_s", _NON_NEGATIVE), "speed_m_s": ("speed_m_s", _NON_NEGATIVE),
            "distance_m": ("distance_m", _POSITIVE), "duration_s": ("duration_s", _POSITIVE),
            "dt_s": ("dt_s", _POSITIVE), "x_start_m": ("x_start_m", _NUMBER), "coupling": ("coupling", _TEXT),
            "fmus": ("fmus", _TEXT), "fmi": ("fmi", _kind(lambda v: v in FMI_VERSIONS and not isinstance(v, bool), "2 or 3")),
            "extrapolate": ("extrapolate", _BOOL), "mode": ("mode", _TEXT), "max_steps": ("max_steps", _WHOLE)},
    "irregularity": None,
    "output": {"every": ("output_every", _WHOLE), "statistics_from_m": ("statistics_from_m", _NON_NEGATIVE),
               "plots": ("plots", _BOOL)},
    "contact": {"wheel_radius_m": ("wheel_radius_m", _POSITIVE), "law": ("contact_law", _TEXT),
                "rail_head_radius_m": ("rail_head_radius_m", _POSITIVE)},
}
_CONFLICTS = (("run.speed_kmh", "run.speed_m_s"), ("run.distance_m", "run.duration_s"))
_SET_BY_THE_RUN = {"speed": "run.speed_kmh or run.speed_m_s", "x_start": "run.x_start_m",
                   "direct_feedthrough": "run.coupling"}
_IRREGULARITY_KEYS = {  # type -> key -> what the value must be
    "none": {},
    "harmonic": {"amplitude_m": _NON_NEGATIVE, "wavelength_m": _POSITIVE, "phase": _NUMBER},
    "dip": {"depth_m": _NUMBER, "length_m": _POSITIVE, "position_m": _NUMBER},
    "file": {"path": _TEXT, "x_unit": _TEXT, "r_unit": _TEXT},
    "psd": {"psd": (lambda v: True, ""), "seed": _kind(lambda v: isinstance(v, int) and not isinstance(v, bool)
                                                         and v >= 0, "a whole number >= 0"),
            "band_m": (lambda v: True, ""), "dx_m": _POSITIVE},
}
MAX_STEPS = 200_000_000
"""Step count above which a run is refused unless ``run.max_steps`` allows it: 1,944 km at
350 km/h and Δt = 0.1 ms; far more is nearly always a unit slip (Δt in µs, a distance in mm)."""


def _check(name: str, value, kind) -> None:
    check, allowed = kind
    if not check(value):
        raise ScenarioError(f"{name} = {_show(value)} is not allowed: must be {allowed}")


def _show(value) -> str:
    """A value as the user wrote it in TOML (true, "text", 5, {…})."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return f'"{value}"'
    return repr(value)


def from_toml(path: str | Path, settings: list[str] = ()) -> Scenario:
    """Read a scenario file; errors name the file and the offending key. Relative paths in it
    (irregularity.path, vehicle.model and track.fmu as files) are taken from the file's folder.
    ``settings``: ``section.key=value`` overrides (:func:`apply_settings`), checked as the file."""
    path = Path(path)
    try:
        text = path.read_bytes().decode("utf-8")
    except FileNotFoundError:
        raise ScenarioError(f"scenario file {path} does not exist") from None
    except IsADirectoryError:
        raise ScenarioError(f"scenario file {path} is a folder, not a TOML file") from None
    except UnicodeDecodeError as exc:
        raise ScenarioError(f"scenario file {path} is not UTF-8 text (byte {exc.start}): TOML files are UTF-8") from None
    except OSError as exc:
        raise ScenarioError(f"scenario file {path} cannot be read: {exc.strerror or exc}") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"scenario file {path} is not valid TOML: {exc}") from None
    source = f"{path} with --set" if settings else str(path)
    return from_dict(apply_settings(data, settings), source=source, base=path.parent)


def parse_setting(setting: str) -> tuple[list[str], object]:
    """``section.key=value`` (``--set``) as (the key's path, the value typed as in TOML: 300 an
    integer, 6e7 a float, true a boolean, [1, 2] an array, "text" or a bare word a string)."""
    key, sep, text = setting.partition("=")
    path = key.strip().split(".")
    if not sep or len(path) < 2 or not all(path):
        raise ScenarioError(f"--set {setting} is not allowed: write section.key=value, e.g. --set run.speed_kmh=300")
    try:
        value = tomllib.loads(f"value = {text.strip()}")["value"]
    except tomllib.TOMLDecodeError:
        value = text.strip()  # a bare word: the string it spells (run.coupling=jacobi)
    return path, value


def apply_settings(data: dict, settings: list[str]) -> dict:
    """``data`` (a parsed scenario) with each ``section.key=value`` of ``settings`` set in it; a
    setting replaces the other spelling of the same thing (run.speed_kmh and run.speed_m_s,
    run.distance_m and run.duration_s). Keys are checked afterwards by :func:`from_dict`."""
    import copy

    data = copy.deepcopy(data)
    for setting in settings:
        path, value = parse_setting(setting)
        table = data
        for depth, part in enumerate(path[:-1]):
            table = table.setdefault(part, {})
            if not isinstance(table, dict):
                raise ScenarioError(f"--set {setting} is not allowed: {'.'.join(path[:depth + 1])} is not a table")
        table[path[-1]] = value
        for pair in _CONFLICTS:
            dotted = ".".join(path)
            if dotted in pair:
                other = pair[1 - pair.index(dotted)].split(".")
                data.get(other[0], {}).pop(other[1], None)
    return data


def _relative_to(base: Path | None, value: str) -> str:
    path = Path(value).expanduser()
    return str(base / path) if base is not None and not path.is_absolute() else str(path)


def from_dict(data: dict, source: str = "scenario", *, base: Path | None = None) -> Scenario:
    """A :class:`Scenario` from a parsed TOML table; every key is checked against what it may
    hold and errors name it as written (``run.speed_kmh = -100``). ``base``: the folder that
    relative paths are taken from (the scenario file's)."""
    from .errors import BuildError
    from .fmus.build import SHIPPED, _check_options

    if not isinstance(data, dict):
        raise ScenarioError(f"{source}: a scenario is a TOML table, got {type(data).__name__}")
    values, given = {}, set()
    for section, content in data.items():
        if section not in _SECTIONS:
            raise ScenarioError(f"{source}: unknown section [{section}]; allowed: {', '.join(_SECTIONS)}")
        if not isinstance(content, dict):
            raise ScenarioError(f"{source}: {section} = {_show(content)} is not allowed: [{section}] must be a table")
        if section == "irregularity":
            values["irregularity"] = _irregularity_spec(content, base)
            continue
        keys = _SECTIONS[section]
        for key, value in content.items():
            if key not in keys:
                raise ScenarioError(f"{source}: unknown key {section}.{key}; allowed: {', '.join(keys)}")
            target, kind = keys[key]
            _check(f"{section}.{key}", value, kind)
            given.add(f"{section}.{key}")
            values[target] = value / 3.6 if key == "speed_kmh" else value
    for a, b in _CONFLICTS:
        if a in given and b in given:
            raise ScenarioError(f"{a} and {b} are both set: they say the same thing twice; keep one")
    for section, table in (("vehicle", "vehicle_parameters"), ("track", "track_parameters")):
        for name, value in values.get(table, {}).items():
            if name in _SET_BY_THE_RUN:
                raise ScenarioError(f"{section}.parameters.{name} = {_show(value)} is not allowed: "
                                    f"{name} is set from {_SET_BY_THE_RUN[name]}")
            if not (_number(value) or isinstance(value, bool)):
                raise ScenarioError(f"{section}.parameters.{name} = {_show(value)} is not allowed: "
                                    "an FMU parameter is a number or true/false")
    for key, field_ in (("vehicle.model", "vehicle"), ("track.fmu", "track")):
        if field_ in values and values[field_] not in SHIPPED:
            values[field_] = _relative_to(base, values[field_])
    if "vehicle.build" in given:
        model = values.get("vehicle", Scenario.vehicle)
        if model not in SHIPPED:
            raise ScenarioError(f"vehicle.build = {_show(values['vehicle_build'])} is not allowed with vehicle.model = "
                                f"{_show(model)}: build options are for the built-in vehicles ({', '.join(SHIPPED)}); "
                                "an FMU file is built already")
        try:
            _check_options(model, values["vehicle_build"])
        except BuildError as exc:
            raise ScenarioError(f"vehicle.build: {exc}") from None
    scenario = Scenario(**values)
    check_before_run(scenario)
    return scenario


def _irregularity_spec(content: dict, base: Path | None) -> dict:
    """``[irregularity]`` with its keys checked for the type; a relative path made absolute."""
    spec = dict(content)
    kind = spec.get("type", "none")
    if kind not in _IRREGULARITY_KEYS:
        raise ScenarioError(f"irregularity.type = {_show(kind)} is not allowed: choose none, harmonic, dip, file or psd")
    allowed = _IRREGULARITY_KEYS[kind]
    for key, value in spec.items():
        if key == "type":
            continue
        if key not in allowed:
            raise ScenarioError(f"unknown key irregularity.{key} for type {_show(kind)}; "
                                f"allowed: {', '.join(sorted(allowed)) or 'none'}")
        if allowed[key][1]:
            _check(f"irregularity.{key}", value, allowed[key])
    if kind == "file" and "path" in spec:
        spec["path"] = _relative_to(base, spec["path"])
    return spec


def check_before_run(scenario: Scenario, behind_m: float = 50.0, rear_x: float | None = None):
    """Everything that can be decided before the first step, decided: the step count against
    :data:`MAX_STEPS` (or ``run.max_steps``), a step's travel against the track window's
    cycle, and the irregularity (:func:`make_irregularity`: resolvable by Δt at the speed,
    a record covering the whole run). Returns the irregularity."""
    limit = scenario.max_steps or MAX_STEPS
    if scenario.steps > limit:
        what = (f"run.max_steps = {scenario.max_steps}" if scenario.max_steps else
                f"the limit of {MAX_STEPS:,} steps (set run.max_steps to run more)")
        raise ScenarioError(f"the run needs {scenario.steps:,} steps (dt_s = {scenario.dt_s:g} s over "
                            f"{scenario.run_distance:g} m), more than {what}")
    if scenario.track == "track" and scenario.vehicle_speed > 0:
        from fmu_track.parameters import WindowParams

        params = scenario.track_parameters
        cycle = params.get("cycle_length", WindowParams.cycle_length)
        if params.get("cyclic", True) is not False and _number(cycle) and scenario.vehicle_speed * scenario.dt_s >= cycle:
            raise ScenarioError(f"run speed x dt_s = {scenario.vehicle_speed * scenario.dt_s:.4g} m per step is not "
                                f"allowed: the track window shifts by cycle_length = {cycle:g} m, and a step must "
                                "travel less; lower the speed or dt_s")
    return make_irregularity(scenario, behind_m=behind_m, rear_x=rear_x)


def make_irregularity(scenario: Scenario, behind_m: float = 50.0, rear_x: float | None = None):
    """The irregularity object (with ``.at(x)``) the scenario asks for, checked against the
    wavelengths the time step can resolve at the running speed (never silently aliased). A PSD
    rail is a :class:`irregularity.BlockProfile`, defined on the whole line; a record must cover
    the run from ``rear_x`` (the rearmost wheelset at the start; default x_start) to its end.
    ``behind_m`` is kept for callers that sample the rail behind the start (export)."""
    behind_m = max(50.0, float(behind_m))
    spec = dict(scenario.irregularity)
    kind = spec.pop("type", "none")
    try:
        if kind == "none":
            _known(spec, set(), kind)
            return irr.none()
        if kind == "harmonic":
            _known(spec, {"amplitude_m", "wavelength_m", "phase"}, kind)
            return _resolvable(irr.harmonic(spec["amplitude_m"], spec["wavelength_m"], spec.get("phase", 0.0)),
                               scenario, "irregularity.wavelength_m")
        if kind == "dip":
            _known(spec, {"depth_m", "length_m", "position_m"}, kind)
            return _resolvable(irr.cosine_dip(spec["depth_m"], spec["length_m"], spec["position_m"]),
                               scenario, "irregularity.length_m")
        if kind == "file":
            _known(spec, {"path", "x_unit", "r_unit"}, kind)
            profile = _record(spec["path"], x_unit=spec.get("x_unit"), r_unit=spec.get("r_unit"))
            shortest = profile.shortest_wavelength
            if scenario.speed_m_s > 0 and shortest < irr.resolvable_wavelength(scenario.speed_m_s, scenario.dt_s):
                # a measured record: cut (with a warning) what the step cannot resolve
                band = irr.check_resolvable(profile, scenario.speed_m_s, scenario.dt_s, mode="cut")
                profile = irr.lowpass(profile, band[0])
            # wheelset 1 runs from x_start to x_start + the distance (in fixed-point mode the
            # profile moves that far under it); the rear wheelsets start at rear_x
            lo = scenario.x_start_m if rear_x is None else min(rear_x, scenario.x_start_m)
            hi = scenario.x_start_m + scenario.run_distance
            if profile.x[0] > lo + 1e-9 or profile.x[-1] < hi - 1e-9:
                raise ScenarioError(f"irregularity.path = {_show(spec['path'])} covers x = {profile.x[0]:g} to "
                                    f"{profile.x[-1]:g} m, but the run needs the rail from {lo:g} m (the rearmost "
                                    f"wheelset at the start) to {hi:g} m; use a longer record, or a shorter run or a later x_start_m")
            return profile
        if kind == "psd":
            _known(spec, {"psd", "seed", "band_m", "dx_m"}, kind)
            specs, bands = _psd_components(spec)
            if scenario.speed_m_s > 0:
                bands = [irr.check_resolvable(band, scenario.speed_m_s, scenario.dt_s, mode="cut") for band in bands]
            # generated in blocks as the wheels advance: constant memory, and the same rail for a
            # seed wherever a run starts or ends
            return irr.BlockProfile(specs, seed=spec.get("seed", 1), bands=bands, dx=spec.get("dx_m"))
    except KeyError as exc:
        raise ScenarioError(f"irregularity of type {kind!r} needs the key {exc.args[0]!r}") from None
    except irr.IrregularityError as exc:
        raise ScenarioError(f"irregularity: {exc}") from None
    raise ScenarioError(f"irregularity type = {kind!r} is not allowed: choose none, harmonic, dip, file or psd")


def _record(path: str, *, x_unit: str | None = None, r_unit: str | None = None) -> irr.IrregularityProfile:
    """:func:`irregularity.read_profile`, read once per file and units while the file is
    unchanged (same size, modification time and inode): the checks before a run and the run
    itself make the irregularity two or three times in one ``vtim run`` (the profile is
    immutable, so they can share it)."""
    try:
        stat = os.stat(path)
    except OSError:
        return irr.read_profile(path, x_unit=x_unit, r_unit=r_unit)  # its error names the file
    return _read_record(str(path), x_unit, r_unit, (stat.st_size, stat.st_mtime_ns, stat.st_ino))


@functools.lru_cache(maxsize=4)
def _read_record(path: str, x_unit, r_unit, stamp) -> irr.IrregularityProfile:
    return irr.read_profile(path, x_unit=x_unit, r_unit=r_unit)


def _resolvable(irregularity, scenario: Scenario, key: str):
    """A deterministic irregularity, refused if its wavelength is shorter than Δt resolves at
    the speed (:func:`irregularity.check_resolvable`; it cannot be cut like a spectrum)."""
    if scenario.speed_m_s > 0:
        limit = irr.resolvable_wavelength(scenario.speed_m_s, scenario.dt_s)
        if irregularity.band[0] < limit:
            raise ScenarioError(f"{key} = {irregularity.band[0]:g} m is not allowed at speed {scenario.speed_m_s:.4g} m/s "
                                f"and dt_s = {scenario.dt_s:g} s: a wavelength needs >= "
                                f"{irr.DEFAULT_STEPS_PER_WAVELENGTH} steps, so >= {limit:.4g} m; or reduce dt_s to <= "
                                f"{irregularity.band[0] / (irr.DEFAULT_STEPS_PER_WAVELENGTH * scenario.speed_m_s):.3g} s")
    return irregularity


def _psd_components(spec: dict) -> tuple[list, list]:
    """The spectra of ``psd = "name"`` or ``psd = ["name", …]`` and their bands (``band_m`` a
    pair for one spectrum, a list of pairs for several; default each one's valid band)."""
    names = spec.get("psd", "china-ballastless")
    names = [names] if isinstance(names, str) else names
    if not (isinstance(names, list) and names and all(isinstance(n, str) for n in names)):
        raise ScenarioError(f"irregularity.psd = {names!r} is not allowed: a spectrum name or a list of names")
    specs = [irr.psd(n) for n in names]
    if "band_m" not in spec:
        return specs, [s.band for s in specs]
    bands = spec["band_m"]
    if len(specs) == 1 and isinstance(bands, list) and len(bands) == 2 and all(
            isinstance(b, (int, float)) for b in bands):
        bands = [bands]
    if not (isinstance(bands, list) and len(bands) == len(specs) and all(
            isinstance(b, list) and len(b) == 2 and all(isinstance(v, (int, float)) for v in b) for b in bands)):
        raise ScenarioError(f"irregularity.band_m = {spec['band_m']!r} is not allowed: one [lambda_min, lambda_max] "
                            f"pair in m per spectrum ({len(specs)})")
    return specs, [tuple(b) for b in bands]


def _known(spec: dict, allowed: set, kind: str) -> None:
    unknown = set(spec) - allowed
    if unknown:
        raise ScenarioError(f"unknown key irregularity.{sorted(unknown)[0]} for type {kind!r}; "
                            f"allowed: {', '.join(sorted(allowed)) or 'none'}")


def describe(scenario: Scenario) -> dict:
    return {f.name: getattr(scenario, f.name) for f in fields(scenario)}
