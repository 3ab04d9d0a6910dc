"""The shipped FMUs under another master: fmpy's own ``simulate_fmu`` loop.

System-simulation engineers drive the FMUs from their own tools, which set start values and
inputs their own way and do not know vtim's master. fmpy's generic co-simulation loop is such
a tool: it validates the model description, sets parameters as start values, applies inputs
from a table before each doStep and records outputs after it. Without direct feedthrough
(the conventional semantics such a tool expects) the FMUs must then reproduce the in-process
models for the same input sequence, step for step, and a car under its static loads must stay
at rest.

``simulate_fmu`` frees its instance with ``freeInstance()``, which also unloads the library;
it therefore runs in a child process that leaves with ``os._exit`` (see conftest.py).
"""
import json
import subprocess
import sys

import numpy as np
import pytest

from fmu_track.model import SlabTrack
from fmu_track.parameters import MeshParams, TrackParams, WindowParams
from fmu_vehicle import Car, CarParams, Motion
from test_track import CAR_OFFSETS, P0, SPEED

DT = 1e-4
STEPS = 200  # over the first window shift (buffer_length 23 m: after ~155 steps)
BUFFER = 23.0
X_START = 100.0 + CAR_OFFSETS
TIMES = DT * np.arange(STEPS + 1)

_CHILD = """
import json, os, sys
import numpy as np
from fmpy import simulate_fmu
spec = json.loads(sys.argv[1])
out = {}
for name, run in spec.items():
    columns = [("time", np.float64)] + [(key, np.float64) for key in run["inputs"]]
    table = np.array(list(zip(run["time"], *run["inputs"].values())), dtype=columns)
    result = simulate_fmu(run["path"], start_time=0.0, stop_time=run["time"][-1], step_size=run["dt"],
                          output_interval=run["dt"], start_values=run["parameters"], input=table,
                          output=run["outputs"], validate=True)
    out[name] = {key: result[key].tolist() for key in ["time"] + run["outputs"]}
print(json.dumps(out))
sys.stdout.flush()
os._exit(0)
"""


def track_inputs() -> dict:
    """Contacts moving at 350 km/h under varying forces, one input row per communication point."""
    x = X_START[None, :] + SPEED * TIMES[:, None]
    F = P0 * (1.0 + 0.03 * np.sin(50.0 * TIMES[:, None] + np.arange(4)))
    return x, F


def car_forces() -> np.ndarray:
    """The car's static loads, then 10 % more on wheelset 1 from step 50 on."""
    F = np.tile(Car().static_loads, (STEPS + 1, 1))
    F[50:, 0] *= 1.1
    return F


@pytest.fixture(scope="module")
def simulated(build):
    x, F = track_inputs()
    spec = {
        "track": {"path": str(build("track")), "dt": DT, "time": TIMES.tolist(),
                  "parameters": {"direct_feedthrough": False, "buffer_length": BUFFER},
                  "inputs": {**{f"contact[{j + 1}].x": x[:, j].tolist() for j in range(4)},
                             **{f"contact[{j + 1}].force": F[:, j].tolist() for j in range(4)}},
                  "outputs": [f"contact[{j + 1}].z" for j in range(4)] + ["window_start"]},
        "car": {"path": str(build("car")), "dt": DT, "time": TIMES.tolist(),
                "parameters": {"direct_feedthrough": False, "speed": SPEED, "x_start": 100.0},
                "inputs": {f"wheelset[{i + 1}].force": car_forces()[:, i].tolist() for i in range(4)},
                "outputs": ["carbody.z", "carbody.pitch", "wheelset[1].z", "wheelset[1].x"]},
    }
    done = subprocess.run([sys.executable, "-c", _CHILD, json.dumps(spec)], capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]
    result = json.loads(done.stdout.strip().splitlines()[-1])
    return {name: {key: np.array(values) for key, values in run.items()} for name, run in result.items()}


def test_simulate_fmu_samples_every_communication_point(simulated):
    for run in simulated.values():
        np.testing.assert_allclose(run["time"], TIMES, rtol=0, atol=1e-12)


def test_track_under_simulate_fmu_reproduces_the_model_step_for_step(simulated):
    """fmpy applies the inputs of time t before doStep(t); without feedthrough the track
    takes them as the step's end positions and forces, after a static start under the
    inputs of t = 0 (set in initialization mode)."""
    x, F = track_inputs()
    model = SlabTrack(X_START, TrackParams(), MeshParams(), WindowParams(buffer_length=BUFFER))
    model.static(F[0])
    z, window = [model.contact_response()["z"]], [model.x0]
    for k in range(STEPS):
        model.step(x[k], F[k], DT)
        z.append(model.contact_response()["z"])
        window.append(model.x0)
    z = np.array(z)
    got = np.column_stack([simulated["track"][f"contact[{j + 1}].z"] for j in range(4)])
    assert np.max(np.abs(got - z)) <= 1e-12 * np.max(np.abs(z))
    np.testing.assert_array_equal(simulated["track"]["window_start"], window)
    assert window[-1] > window[0]  # the run crossed a window shift


def test_car_under_simulate_fmu_rests_under_its_loads_and_follows_the_model(simulated):
    car = simulated["car"]
    # static loads only (steps before 50): the car stays at rest in static equilibrium
    assert np.max(np.abs(car["carbody.z"][:51])) < 1e-12
    assert np.max(np.abs(car["wheelset[1].z"][:51])) < 1e-12
    np.testing.assert_allclose(car["wheelset[1].x"], 100.0 + SPEED * TIMES, rtol=0, atol=1e-9)
    # then the same response as the model stepped in process with the same forces
    model = Car(CarParams(), Motion(speed=SPEED, x_start=100.0))
    F = car_forces()
    body = [0.0]
    for k in range(STEPS):
        model.predict(DT)
        model.commit(F[k])
        body.append(model.outputs(F[k])["carbody.z"])
    body = np.array(body)
    assert np.max(np.abs(body)) > 1e-7  # the extra load moved the car body
    assert np.max(np.abs(car["carbody.z"] - body)) <= 1e-12 * np.max(np.abs(body))
