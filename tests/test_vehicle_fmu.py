"""Vehicle FMUs: build, validate, agree with the in-process model, rollback, errors.

pythonfmu 0.7 maps every Python exception to fmi2Fatal (it cannot return fmi2Error), so a bad
parameter ends initialisation with status fatal; the slave logs the reason (status error)
first, and that message is what the tests look for in ``FmuInstance.log``.
"""
import itertools

import numpy as np
import pytest
from fmpy.validation import validate_fmu

from fmu_vehicle import Car, CarParams, Motion, MovingLoadParams, MovingLoads, Train, TrainParams
from orchestrator.errors import FmuError
from orchestrator.fmus.instance import FmuInstance

P0 = (31994.0 / 4 + 3333.0 / 2 + 1650.0) * 9.81
_names = (f"inst{i}" for i in itertools.count())

# name, build options, parameters set through FMI, the same model in process
CASES = {
    "car": ({}, {"speed": 80.0, "x_start": 12.0, "k_s": 0.9e6},
            lambda: Car(CarParams(k_s=0.9e6), Motion(80.0, 12.0))),
    "train": ({"n_cars": 2}, {"speed": 80.0, "x_start": 12.0, "car_length": 26.0, "c_p": 7e4},
              lambda: Train(TrainParams(CarParams(c_p=7e4), n_cars=2, car_length=26.0), Motion(80.0, 12.0))),
    "moving-loads": ({}, {"speed": 80.0, "x_start": 12.0, "load[2]": 9e4, "spacing[3]": 3.0},
                     lambda: MovingLoads(MovingLoadParams(loads=(P0, 9e4, P0, P0), spacings=(2.5, 15.0, 3.0)),
                                         Motion(80.0, 12.0))),
}


def _instance(build, name, **parameters):
    options = CASES[name][0]
    inst = FmuInstance(build(name, **options), next(_names))
    inst.initialize(**parameters)
    inst.exit_initialization()
    return inst


def _forces(n, k):
    """Prescribed, varying end-of-step forces for step k."""
    return P0 * (1.0 + 0.05 * np.sin(0.3 * k + np.arange(n)))


@pytest.mark.parametrize("name", CASES)
def test_fmu_builds_and_validates(build, name):
    assert validate_fmu(str(build(name, **CASES[name][0]))) == []


@pytest.mark.parametrize("name", CASES)
def test_fmu_agrees_with_the_model_in_process(build, name):
    _, parameters, make = CASES[name]
    model = make()
    inst = _instance(build, name, **parameters)
    n = model.n_wheelsets
    assert inst.get_value("n_wheelsets") == n
    names = model.output_names
    assert all(inst.has(v) for v in names)
    get = inst.real_getter(names)
    set_forces = inst.real_setter([f"wheelset[{i + 1}].force" for i in range(n)])
    # before the first doStep: the static state at t = 0
    y0 = get()
    np.testing.assert_array_equal(y0, model.output_vector(model.static_loads))
    np.testing.assert_array_equal(y0[[names.index(f"wheelset[{i + 1}].z") for i in range(n)]], np.zeros(n))
    x_rows = [names.index(f"wheelset[{i + 1}].x") for i in range(n)]
    h = 2e-4
    for k in range(100):
        F = _forces(n, k)
        assert inst.do_step(k * h, h)
        if k:
            model.commit(_forces(n, k - 1))
        model.predict(h)  # the in-process model keeps its own clock (a sum of steps)
        set_forces(F)
        y = get()
        np.testing.assert_allclose(y, model.output_vector(F), rtol=1e-12, atol=1e-15)  # direct feedthrough
        # the wheelsets stand where the master's clock puts them at the end of the step
        np.testing.assert_allclose(y[x_rows], model.wheelset_x((k + 1) * h), rtol=0, atol=1e-12)
    assert np.abs(model.wheelset_z(F)).max() > 0  # something happened


@pytest.mark.parametrize("name", CASES)
def test_fmu_rollback_and_serialisation_reproduce_the_step(build, name):
    inst = _instance(build, name)
    n = inst.get_value("n_wheelsets")
    names = [f"wheelset[{i + 1}].z" for i in range(n)] + [f"wheelset[{i + 1}].vz" for i in range(n)]
    get = inst.real_getter(names)
    set_forces = inst.real_setter([f"wheelset[{i + 1}].force" for i in range(n)])
    h = 1e-4
    for k in range(20):
        inst.do_step(k * h, h)
        set_forces(_forces(n, k))
    state = inst.get_state()
    blob = inst._fmu.serializeFMUstate(state)  # FmuInstance has no wrapper for serialisation
    assert blob.startswith(b"{")  # JSON, not pickle

    def step_and_read():
        inst.do_step(20 * h, h)
        set_forces(_forces(n, 99))
        return get()

    first = step_and_read()
    inst.set_state(state)
    np.testing.assert_array_equal(step_and_read(), first)
    restored = inst._fmu.deSerializeFMUstate(blob)
    step_and_read()  # move on, then go back through the serialised copy
    inst.set_state(restored)
    np.testing.assert_array_equal(step_and_read(), first)
    inst.free_state(state)
    inst.free_state(restored)


@pytest.mark.parametrize("name, parameters, fragment", [
    ("car", {"M_c": -1.0}, "M_c = -1.0"),
    ("car", {"speed": -3.0}, "speed = -3.0"),
    ("train", {"car_length": 10.0}, "car_length = 10.0"),
    ("moving-loads", {"spacing[2]": -1.0}, "spacing[2] = -1.0"),
])
def test_bad_parameter_is_fatal_and_named_in_the_log(build, name, parameters, fragment):
    inst = FmuInstance(build(name, **CASES[name][0]), next(_names))
    inst.initialize(**parameters)
    with pytest.raises(FmuError, match="fatal") as err:
        inst.exit_initialization()
    assert fragment in str(err.value)
    assert any(r.status == 3 and fragment in r.message for r in inst.log)  # 3 = fmi2Error
    assert inst.fatal
    inst.free()  # makes no FMI call after fmi2Fatal


def test_nan_force_is_discarded_and_named_in_the_log(build):
    inst = _instance(build, "car")
    z = inst.real_getter(["wheelset[1].z", "carbody.z"])
    assert inst.do_step(0.0, 1e-4)
    inst.set_value("wheelset[3].force", float("nan"))
    state = inst.get_state()
    assert inst.do_step(1e-4, 1e-4) is False  # fmi2Discard
    assert any(r.status == 3 and "wheelset[3].force = nan" in r.message for r in inst.log)
    inst.set_value("wheelset[3].force", P0)
    assert inst.do_step(1e-4, 1e-4)  # the refused step changed nothing: it can be retried
    retried = z()
    inst.set_state(state)
    inst.set_value("wheelset[3].force", P0)
    inst.do_step(1e-4, 1e-4)
    np.testing.assert_array_equal(z(), retried)


def test_prebuilt_stepper_steps_and_refuses_as_do_step(build):
    """FmuInstance.stepper (the master's hot loop) makes the same steps as do_step, bit for
    bit, and reports a refused step (a NaN force: fmi2Discard) as False, as do_step does."""
    runs = []
    for prebuilt in (False, True):
        inst = _instance(build, "car")
        step = inst.stepper(1e-4)
        z = inst.real_getter(["wheelset[1].z", "wheelset[4].vz", "carbody.az"])
        history = []
        for k in range(4):
            assert (step(k * 1e-4) if prebuilt else inst.do_step(k * 1e-4, 1e-4)) is True
            inst.real_setter([f"wheelset[{i + 1}].force" for i in range(4)])(_forces(4, k))
            history.append(z())
        runs.append(np.array(history))
        inst.set_value("wheelset[2].force", float("nan"))
        assert (step(4e-4) if prebuilt else inst.do_step(4e-4, 1e-4)) is False
        assert any(r.status == 3 and "wheelset[2].force = nan" in r.message for r in inst.log)
        inst.free()
    np.testing.assert_array_equal(runs[0], runs[1])


def test_build_refuses_zero_cars(build):
    from orchestrator.errors import BuildError

    with pytest.raises(BuildError, match="n_cars"):
        build("train", n_cars=0)


def test_slave_without_building_logs_before_it_raises():
    """The slave class in process (no FMU): error logged with status error, then raised."""
    from pythonfmu.enums import Fmi2Status

    from fmu_vehicle.vtim_car_slave import VtimCar

    slave = VtimCar(instance_name="direct")
    vr = {v.name: v.value_reference for v in slave.vars.values()}
    slave.set_real([vr["J_c"]], [0.0])
    with pytest.raises(ValueError, match="J_c = 0.0"):
        slave.exit_initialization_mode()
    (message,) = slave.log_queue
    assert message.status == Fmi2Status.error and "J_c = 0.0" in message.msg
    slave.set_real([vr["J_c"]], [2.1e6])
    slave.exit_initialization_mode()
    assert slave.do_step(0.0, 1e-3)
    F = np.array([P0, P0, 1.2 * P0, P0])
    slave.set_real([vr[f"wheelset[{i + 1}].force"] for i in range(4)], list(F))
    car = Car()
    car.predict(1e-3)
    assert slave.get_real([vr["wheelset[3].z"]]) == [car.wheelset_z(F)[2]]


def test_an_fmu_built_after_another_ran_in_the_process_has_its_binaries(build, tmp_path):
    """Once a pythonfmu FMU has run, ``import pythonfmu`` in that process can be the copy inside
    the FMU (without the FMI wrapper libraries); a build then must still ship the binaries
    (in a subprocess: a fresh interpreter whose first pythonfmu comes from the FMU)."""
    import subprocess
    import sys
    import textwrap

    script = textwrap.dedent(f"""
        import os, sys, zipfile
        from orchestrator.fmus.instance import FmuInstance
        inst = FmuInstance({str(build("car"))!r}, "first")
        inst.initialize()
        inst.exit_initialization()
        assert inst.do_step(0.0, 1e-4)
        import pythonfmu
        from orchestrator.fmus.build import build_fmu
        fmu = build_fmu("moving-loads", {str(tmp_path)!r})
        names = zipfile.ZipFile(fmu).namelist()
        print(os.path.dirname(pythonfmu.__file__))
        print(sorted(n for n in names if n.startswith("binaries/")))
        inst.free()
        sys.stdout.flush()
        os._exit(0)
    """)
    proc = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "binaries/linux64/VtimMovingLoads.so" in proc.stdout, proc.stdout
