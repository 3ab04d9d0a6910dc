"""Every shipped FMU refuses calls that FMI 2.0 does not allow in its state (issue 27).

* a fixed parameter set after initialisation (its new value would be ignored);
* doStep before exitInitializationMode and after terminate;
* a zero, negative or NaN step size (fmi2Discard, the state unchanged: the step can be retried);
* the track with contact: a ``static_load`` input that is NaN or negative.
* the track with contact: a ``speed`` that is not finite; a state saved before its first step
  repeats that step (pythonfmu and native).

pythonfmu 0.7 reports every exception a slave raises as fmi2Fatal (it cannot return
fmi2Error): the slave logs the reason with status error (3) first, and the tests look for
that line. Each case gets a fresh instance; an instance after fmi2Fatal is only forgotten
(``FmuInstance.free``), never freed.
"""
import itertools

import numpy as np
import pytest

from orchestrator.errors import FmuError
from orchestrator.fmus.instance import FmuInstance
from orchestrator.interface import wheelset_names

# (FMU, its build options, a fixed parameter of it and a value)
FMUS = [("car", {}, "M_c", 30000.0), ("train", {"n_cars": 2}, "M_c", 30000.0),
        ("moving-loads", {}, "speed", 50.0), ("track", {}, "rail_E", 2.0e11),
        ("track-contact", {}, "wheel_radius", 0.45)]
_names = (f"state{i}" for i in itertools.count())
DT = 1e-4


def started(build, name, options, initialise=True) -> FmuInstance:
    """An instance of shipped FMU ``name`` in initialization mode (or past it), its inputs set
    as a master would (static loads, positions)."""
    inst = FmuInstance(build(name, **options), next(_names))
    inst.initialize()
    if name == "track":
        n = int(inst.get_value("n_contacts"))
        inst.set(**{f"contact[{j + 1}].x": 100.0 - 2.5 * j for j in range(n)},
                 **{f"contact[{j + 1}].force": 1.1e5 for j in range(n)})
    if name == "track-contact":
        n = int(inst.get_value("n_contacts"))
        inst.set(**{f"wheelset[{j + 1}].x": 100.0 - 2.5 * j for j in range(n)},
                 **{f"wheelset[{j + 1}].static_load": 1.1e5 for j in range(n)})
    if initialise:
        inst.exit_initialization()
    return inst


def logged(inst: FmuInstance, fragment: str) -> bool:
    return any(r.status == 3 and fragment in r.message for r in inst.log)


@pytest.mark.parametrize("name, options, parameter, value", FMUS)
def test_a_fixed_parameter_set_after_initialisation_is_refused_with_a_message(build, name, options, parameter, value):
    inst = started(build, name, options)
    try:
        before = inst.get_value(parameter)
        with pytest.raises(FmuError, match="fatal"):
            inst.set_value(parameter, value)
        assert logged(inst, f"setting {parameter} = {value!r} is not allowed after initialisation"), inst.log
        assert before != value
    finally:
        inst.free()


@pytest.mark.parametrize("name, options, parameter, value", FMUS)
def test_the_same_parameter_set_in_initialisation_is_taken(build, name, options, parameter, value):
    """The refusal above is of the state, not of the value: before exitInitializationMode it is set."""
    inst = started(build, name, options, initialise=False)
    try:
        inst.set_value(parameter, value)
        inst.exit_initialization()
        assert inst.get_value(parameter) == value
    finally:
        inst.free()


@pytest.mark.parametrize("name, options", [(f[0], f[1]) for f in FMUS])
def test_do_step_before_initialisation_and_after_terminate_is_refused_with_a_message(build, name, options):
    early = started(build, name, options, initialise=False)
    try:
        with pytest.raises(FmuError, match="fatal"):
            early.do_step(0.0, DT)
        assert logged(early, "doStep at t = 0.0 s is not allowed before exitInitializationMode"), early.log
    finally:
        early.free()
    late = started(build, name, options)
    try:
        assert late.do_step(0.0, DT)
        late._call("terminate")
        with pytest.raises(FmuError, match="fatal"):
            late.do_step(DT, DT)
        assert logged(late, f"doStep at t = {DT!r} s is not allowed after terminate"), late.log
    finally:
        late.free()


@pytest.mark.parametrize("name, options", [(f[0], f[1]) for f in FMUS])
@pytest.mark.parametrize("size", [0.0, -DT, float("nan")])
def test_a_zero_negative_or_nan_step_is_discarded_with_a_message_and_changes_nothing(build, name, options, size):
    inst = started(build, name, options)
    try:
        assert inst.do_step(0.0, DT)
        outputs = [v.name for v in inst.model_description.modelVariables if v.causality == "output"]
        read = inst.real_getter(outputs)
        before = read().copy()
        assert inst.do_step(DT, size) is False  # fmi2Discard
        assert logged(inst, f"step size {size!r} s is not allowed"), inst.log
        np.testing.assert_array_equal(read(), before)
        assert inst.do_step(DT, DT)  # the refused step can be retried
    finally:
        inst.free()


@pytest.mark.parametrize("load", [float("nan"), -1.0e5, float("inf")])
@pytest.mark.parametrize("when", ["initialisation", "first step"])
def test_track_with_contact_refuses_a_bad_static_load(build, load, when):
    inst = FmuInstance(build("track-contact"), next(_names))
    try:
        inst.initialize()
        n = int(inst.get_value("n_contacts"))
        x = {f"wheelset[{j + 1}].x": 100.0 - 2.5 * j for j in range(n)}
        loads = {name: (load if j == 1 else 1.1e5) for j, name in enumerate(wheelset_names("wheelset", n, "static_load"))}
        message = f"wheelset[2].static_load = {load!r} N is not allowed: must be a finite number >= 0"
        if when == "initialisation":
            inst.set(**x, **loads)
            with pytest.raises(FmuError, match="fatal"):
                inst.exit_initialization()
        else:  # a master that sets the inputs only before the first step (fmpy's SSP loop)
            inst.exit_initialization()
            inst.set(**x, **loads)
            assert inst.do_step(0.0, DT) is False  # fmi2Discard
        assert logged(inst, message), inst.log
    finally:
        inst.free()


@pytest.mark.parametrize("kind", ["python", "native"])
@pytest.mark.parametrize("speed", [float("nan"), float("inf")])
def test_track_with_contact_refuses_a_speed_that_is_not_finite(build, kind, speed):
    """``speed`` (m/s, the first step's prediction of the wheels) must be finite: refused in
    initialisation through FMI with a message naming it (pythonfmu: fmi2Fatal, native: fmi2Error)."""
    from orchestrator.fmus.native_build import ensure_built_native

    inst = FmuInstance(build("track-contact") if kind == "python" else ensure_built_native("track-contact"),
                       next(_names))
    try:
        inst.initialize()
        inst.set_value("speed", speed)
        with pytest.raises(FmuError):
            inst.exit_initialization()
        assert logged(inst, f"speed = {speed!r} m/s is not allowed: must be finite"), inst.log
    finally:
        inst.free()


@pytest.mark.parametrize("kind", ["python", "native"])
def test_track_with_contact_state_saved_before_the_first_step_repeats_it(build, kind):
    """A state saved after the static start, before the first step, and restored after three
    steps: the first step is made again from ``speed`` (x + speed·Δt, not from the positions of
    the later steps), so the three steps repeat bit for bit."""
    from orchestrator.fmus.native_build import ensure_built_native

    speed = 97.2  # m/s
    inst = FmuInstance(build("track-contact") if kind == "python" else ensure_built_native("track-contact"),
                       next(_names))
    try:
        inst.initialize()
        n = int(inst.get_value("n_contacts"))
        x0 = 100.0 - 2.5 * np.arange(n)
        inst.set(speed=speed, **{f"wheelset[{j + 1}].x": x0[j] for j in range(n)},
                 **{f"wheelset[{j + 1}].static_load": 1.1e5 for j in range(n)})
        inst.exit_initialization()
        forces = inst.real_getter(wheelset_names("wheelset", n, "force"))
        positions = inst.real_setter(wheelset_names("wheelset", n, "x"))

        def three_steps():
            out = []
            for k in range(3):
                positions(x0 + speed * k * DT)
                assert inst.do_step(k * DT, DT)
                out.append(np.array(forces()))
            return np.array(out)

        state = inst.get_state()
        first = three_steps()
        inst.set_state(state)
        again = three_steps()
        inst.free_state(state)
        assert first.tobytes() == again.tobytes()
        assert np.all(np.abs(first - 1.1e5) < 0.5e5)  # (carrying the loads: the comparison means something)
    finally:
        inst.free()
