"""Vehicle parameters in SI units, as frozen dataclasses validated on construction.

Defaults are Table 2 of Xu, Chen & Zhai (2017) (see MODEL.md §3): masses and inertias of the
whole car (both sides lumped), primary suspension per wheelset, secondary per bogie. The wheel
radius is not in the paper (0.43 m is assumed); it is carried for the master's Hertz constant.

Every check raises :class:`ValueError` naming the parameter, the value given and what is
allowed, so that the FMU can pass the message on verbatim.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

PAPER_SPEED = 350.0 / 3.6
"""Running speed in the paper, 350 km/h, in m/s."""


def _finite(name: str, value: float) -> float:
    try:
        value = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} = {value!r} is not a number; a finite real number is required") from None
    if not math.isfinite(value):
        raise ValueError(f"{name} = {value!r} is not allowed; a finite real number is required")
    return value


def _positive(name: str, value: float, unit: str) -> float:
    value = _finite(name, value)
    if value <= 0.0:
        raise ValueError(f"{name} = {value!r} {unit} is not allowed; it must be > 0")
    return value


def _non_negative(name: str, value: float, unit: str) -> float:
    value = _finite(name, value)
    if value < 0.0:
        raise ValueError(f"{name} = {value!r} {unit} is not allowed; it must be >= 0")
    return value


def _whole(name: str, value, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or value != int(value):
        raise ValueError(f"{name} = {value!r} is not allowed; a whole number >= {minimum} is required")
    if int(value) < minimum:
        raise ValueError(f"{name} = {value!r} is not allowed; it must be a whole number >= {minimum}")
    return int(value)


def _p(default, unit: str, basis: str, allowed: str, description: str):
    """A parameter field: its default, and in its metadata the unit, the basis (per wheelset,
    per bogie, ...), the allowed values and a description. docs/scenario.md's table and the
    FMUs' unit attributes come from these (:func:`parameter_table`)."""
    return field(default=default, metadata={"unit": unit, "basis": basis, "allowed": allowed,
                                            "description": description})
_DAMPINGS = {"c_p", "c_s"}  # zero is allowed (an undamped suspension); all else must be > 0


@dataclass(frozen=True)
class CarParams:
    """One car: car body, two bogies, four wheelsets (MODEL.md §3, paper Table 2).

    ``l_c`` is half the distance between bogie centres, ``l_t`` half the bogie wheelbase.
    ``k_p``/``c_p`` are per wheelset, ``k_s``/``c_s`` per bogie, both sides lumped.
    """

    M_c: float = _p(31994.0, "kg", "whole car body", "> 0", "car-body mass")
    M_t: float = _p(3333.0, "kg", "per bogie", "> 0", "bogie mass")
    M_w: float = _p(1650.0, "kg", "per wheelset", "> 0", "wheelset mass")
    J_c: float = _p(2.1e6, "kg.m2", "whole car body", "> 0", "car-body pitch inertia")
    J_t: float = _p(3.2e3, "kg.m2", "per bogie", "> 0", "bogie pitch inertia")
    k_p: float = _p(2.36e6, "N/m", "per wheelset, both sides", "> 0", "primary suspension stiffness")
    c_p: float = _p(8.0e4, "N.s/m", "per wheelset, both sides", ">= 0", "primary suspension damping")
    k_s: float = _p(0.8e6, "N/m", "per bogie, both sides", "> 0", "secondary suspension stiffness")
    c_s: float = _p(1.0e5, "N.s/m", "per bogie, both sides", ">= 0", "secondary suspension damping")
    l_c: float = _p(8.75, "m", "", "> l_t", "half the distance between the bogie centres")
    l_t: float = _p(1.25, "m", "", "> 0", "half the bogie wheelbase")
    wheel_radius: float = _p(0.43, "m", "", "> 0", "wheel radius (carried for the Hertz constant)")
    g: float = _p(9.81, "m/s2", "", "> 0", "gravitational acceleration")

    def __post_init__(self):
        for f in fields(self):
            value = getattr(self, f.name)
            check = _non_negative if f.name in _DAMPINGS else _positive
            object.__setattr__(self, f.name, check(f.name, value, f.metadata["unit"]))
        if self.l_t >= self.l_c:
            raise ValueError(
                f"l_t = {self.l_t!r} m is not allowed with l_c = {self.l_c!r} m; the half wheelbase "
                "l_t must be smaller than the half bogie spacing l_c (bogies would overlap)"
            )

    @property
    def static_wheelset_load(self) -> float:
        """P0 = (M_c/4 + M_t/2 + M_w)·g, the load each wheelset carries at rest, in N."""
        return (self.M_c / 4.0 + self.M_t / 2.0 + self.M_w) * self.g

    @property
    def wheelset_offsets(self) -> tuple[float, float, float, float]:
        """Distances of wheelsets 1..4 behind wheelset 1, in m."""
        return (0.0, 2.0 * self.l_t, 2.0 * self.l_c, 2.0 * (self.l_c + self.l_t))


PER_CAR = ("M_c", "M_t", "M_w", "J_c", "J_t", "k_p", "c_p", "k_s", "c_s")
"""The CarParams fields that each car of a train may have of its own (motor and trailer cars
differ in these); the geometry (l_c, l_t), wheel radius and g are the train's."""


@dataclass(frozen=True)
class TrainParams:
    """``n_cars`` cars one behind the other, car centres ``car_length`` apart.

    ``car`` is every car's parameters unless ``cars`` (one CarParams per car, front first) gives
    each its own; those must share ``car``'s geometry (l_c, l_t), wheel radius and g. An
    optional vertical coupler joins the rear end of each car body (``car_length``/2 behind its
    centre) to the front end of the next: stiffness ``coupler_k`` (N/m) and damping
    ``coupler_c`` (N·s/m), default 0 (uncoupled cars).
    """

    car: CarParams = field(default_factory=CarParams)
    n_cars: int = 3
    car_length: float = _p(25.0, "m", "", "> 2 (l_c + l_t)", "distance between the centres of neighbouring cars")
    cars: tuple[CarParams, ...] | None = None
    coupler_k: float = _p(0.0, "N/m", "per coupler", ">= 0", "vertical stiffness of the coupler between adjacent car ends")
    coupler_c: float = _p(0.0, "N.s/m", "per coupler", ">= 0", "vertical damping of the coupler between adjacent car ends")

    def __post_init__(self):
        if not isinstance(self.car, CarParams):
            raise ValueError(f"car = {self.car!r} is not allowed; a CarParams is required")
        object.__setattr__(self, "n_cars", _whole("n_cars", self.n_cars, 1))
        length = _positive("car_length", self.car_length, "m")
        span = 2.0 * (self.car.l_c + self.car.l_t)
        if length <= span:
            raise ValueError(
                f"car_length = {length!r} m is not allowed; it must exceed the outer wheelset span "
                f"2(l_c + l_t) = {span!r} m, or neighbouring cars would overlap"
            )
        object.__setattr__(self, "car_length", length)
        object.__setattr__(self, "coupler_k", _non_negative("coupler_k", self.coupler_k, "N/m"))
        object.__setattr__(self, "coupler_c", _non_negative("coupler_c", self.coupler_c, "N*s/m"))
        if self.cars is not None:
            cars = tuple(self.cars)
            if len(cars) != self.n_cars:
                raise ValueError(f"cars has {len(cars)} entries; {self.n_cars} are required (n_cars)")
            for c, car in enumerate(cars):
                if not isinstance(car, CarParams):
                    raise ValueError(f"cars[{c + 1}] = {car!r} is not allowed; a CarParams is required")
                for name in ("l_c", "l_t", "wheel_radius", "g"):
                    if getattr(car, name) != getattr(self.car, name):
                        raise ValueError(f"car[{c + 1}].{name} = {getattr(car, name)!r} is not allowed; every "
                                         f"car of a train has the train's {name} = {getattr(self.car, name)!r}")
            object.__setattr__(self, "cars", cars)

    @property
    def each_car(self) -> tuple[CarParams, ...]:
        """The parameters of car 1 … n_cars."""
        return self.cars if self.cars is not None else (self.car,) * self.n_cars

    @property
    def wheelset_offsets(self) -> tuple[float, ...]:
        """Distances of all 4·n_cars wheelsets behind the train's first wheelset, in m."""
        return tuple(c * self.car_length + o for c in range(self.n_cars) for o in self.car.wheelset_offsets)


def default_load_spacings(n_loads: int, car: CarParams | None = None, car_length: float = 25.0) -> tuple[float, ...]:
    """The paper car's wheelbase pattern, repeated over cars: 2l_t, 2(l_c − l_t), 2l_t, gap, …

    ``gap`` = car_length − 2(l_c + l_t) is the distance between the last wheelset of one car and
    the first of the next. Returns the ``n_loads − 1`` distances between consecutive loads.
    """
    car = car or CarParams()
    pattern = (2 * car.l_t, 2 * (car.l_c - car.l_t), 2 * car.l_t, car_length - 2 * (car.l_c + car.l_t))
    return tuple(pattern[i % 4] for i in range(n_loads - 1))


@dataclass(frozen=True)
class MovingLoadParams:
    """Constant point loads at fixed spacing (no vehicle dynamics).

    ``loads[i]`` in N (downward, > 0); ``spacings[i]`` in m is the distance from load i+1 to
    load i+2 (so there are ``len(loads) − 1`` of them, each > 0). ``c_soft`` in m/N is the
    large artificial compliance c_soft of the massless points that carry the loads (see
    :class:`fmu_vehicle.model.MovingLoads`).
    """

    loads: tuple[float, ...] = (CarParams().static_wheelset_load,) * 4
    spacings: tuple[float, ...] = default_load_spacings(4)
    c_soft: float = _p(1.0e-3, "m/N", "per load", "> 0", "compliance of the massless points that carry the loads")

    def __post_init__(self):
        loads = tuple(_positive(f"load[{i + 1}]", p, "N") for i, p in enumerate(self.loads))
        if not loads:
            raise ValueError("loads = () is not allowed; at least one load is required")
        spacings = tuple(_positive(f"spacing[{i + 1}]", s, "m") for i, s in enumerate(self.spacings))
        if len(spacings) != len(loads) - 1:
            raise ValueError(
                f"spacings has {len(spacings)} entries; {len(loads) - 1} are required for {len(loads)} loads"
            )
        object.__setattr__(self, "loads", loads)
        object.__setattr__(self, "spacings", spacings)
        object.__setattr__(self, "c_soft", _positive("c_soft", self.c_soft, "m/N"))

    @property
    def offsets(self) -> tuple[float, ...]:
        """Distances of the loads behind load 1, in m."""
        out, acc = [0.0], 0.0
        for s in self.spacings:
            acc += s
            out.append(acc)
        return tuple(out)


@dataclass(frozen=True)
class Motion:
    """Where the vehicle starts and how fast it runs (constant speed)."""

    speed: float = _p(PAPER_SPEED, "m/s", "", ">= 0", "running speed (set from run.speed_kmh or run.speed_m_s)")
    x_start: float = _p(0.0, "m", "", "finite", "position of wheelset 1 at t = 0 (set from run.x_start_m)")

    def __post_init__(self):
        object.__setattr__(self, "speed", _non_negative("speed", self.speed, "m/s"))
        object.__setattr__(self, "x_start", _finite("x_start", self.x_start))


LOAD = {"default": CarParams().static_wheelset_load, "unit": "N", "basis": "per wheelset (two wheels)",
        "allowed": "> 0", "description": "moving load i (vehicle moving-loads: load[i])"}
SPACING = {"default": None, "unit": "m", "basis": "", "allowed": "> 0",
           "description": "distance from load i to load i + 1 (vehicle moving-loads: spacing[i]; default the car's pattern)"}


def parameter_table(model: str = "car") -> dict[str, dict]:
    """{name: {default, unit, basis, allowed, description}} of the parameters of the built-in
    vehicle ``model`` (car, train, moving-loads), as its FMU names them (``load[i]``: one entry
    per kind)."""
    def table(cls, names=None):
        return {f.name: {"default": f.default, **f.metadata} for f in fields(cls) if names is None or f.name in names}

    motion = table(Motion)
    if model == "moving-loads":
        return {"load[i]": LOAD, "spacing[i]": SPACING, **table(MovingLoadParams, {"c_soft"}), **motion}
    car = table(CarParams)
    if model == "train":
        return {**car, **table(TrainParams, {"car_length", "coupler_k", "coupler_c"}), **motion}
    return {**car, **motion}
