"""A plain fixed-step master on fmpy for an exported OSP folder (vehicle + track with contact),
run in a child process that leaves with ``os._exit`` (pythonfmu FMUs can abort a normal exit).

``order``: ``parallel`` (both FMUs step from the same communication point, then exchange their
outputs: libcosim's way), ``vehicle-first`` or ``track-first`` (sequential, Gauss-Seidel). For a
sequential order the track FMU's ``master_order`` is set to it. The system file's
``InitialValues`` are set in initialisation, as libcosim does (a native FMU's description keeps
its binary's defaults: the scenario's values are in the system file only). ``track_parameters``: real
parameters of the track FMU set before its initialisation ends, over the exported start values.
"""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np

ORDERS = ("parallel", "vehicle-first", "track-first")

_SCRIPT = r"""
import json, os, sys
import xml.etree.ElementTree as ET
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

folder, order, steps, dt = sys.argv[1], sys.argv[2], int(sys.argv[3]), float(sys.argv[4])
track_parameters = json.loads(sys.argv[5])

OSP = "{http://opensimulationplatform.com/MSMI/OSPSystemStructure}"
initial = {simulator.get("source"): [(value.get("variable"), value[0])
                                     for value in simulator.iter(OSP + "InitialValue")]
           for simulator in ET.parse(os.path.join(folder, "OspSystemStructure.xml")).iter(OSP + "Simulator")}


def load(name):
    path = os.path.join(folder, name)
    md = read_model_description(path, validate=False)
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(path), modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName=name.split("-")[0])
    fmu.instantiate(loggingOn=True)
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    variables = {v.name: v for v in md.modelVariables}
    for variable, value in initial[name]:
        vr, kind, text = [variables[variable].valueReference], value.tag[len(OSP):], value.get("value")
        if kind == "Real":
            fmu.setReal(vr, [float(text)])
        elif kind == "Boolean":
            fmu.setBoolean(vr, [text == "true"])
        elif kind == "Integer":
            fmu.setInteger(vr, [int(text)])
        else:
            fmu.setString(vr, [text])
    return fmu, variables

vehicle, vv = load("vehicle-car.fmu")
track, tv = load("track-contact.fmu")
if order != "parallel":
    track.setString([tv["master_order"].valueReference], [order])
for name, value in track_parameters.items():
    track.setReal([tv[name].valueReference], [value])
signals = [n for n, v in vv.items() if v.causality == "output" and n in tv and tv[n].causality == "input"]
out_v = [vv[n].valueReference for n in signals]
in_t = [tv[n].valueReference for n in signals]
forces = [n for n, v in tv.items() if v.causality == "output" and n.endswith(".force")]
out_t = [tv[n].valueReference for n in forces]
in_v = [vv[n].valueReference for n in forces]

def vehicle_to_track():
    track.setReal(in_t, vehicle.getReal(out_v))

def track_to_vehicle():
    vehicle.setReal(in_v, track.getReal(out_t))

vehicle.exitInitializationMode()
vehicle_to_track()  # the static start
track.exitInitializationMode()
track_to_vehicle()
F = []
for k in range(steps):
    t = k * dt
    if order == "vehicle-first":
        vehicle.doStep(t, dt); vehicle_to_track(); track.doStep(t, dt); track_to_vehicle()
    elif order == "track-first":
        track.doStep(t, dt); track_to_vehicle(); vehicle.doStep(t, dt); vehicle_to_track()
    else:  # parallel: both from the values of the last communication point, then exchange
        vehicle.doStep(t, dt); track.doStep(t, dt); vehicle_to_track(); track_to_vehicle()
    F.append(track.getReal(out_t))
print(json.dumps({"t": [(k + 1) * dt for k in range(steps)], **{n: [row[j] for row in F] for j, n in enumerate(forces)}}))
sys.stdout.flush()
os._exit(0)
"""


def run_master(osp: Path, order: str, steps: int, dt: float, track_parameters: dict | None = None) -> dict:
    """{"t": end of each step (s), "wheelset[i].force": the track's force output after it (N)}."""
    done = subprocess.run([sys.executable, "-c", _SCRIPT, str(osp), order, str(steps), repr(dt),
                           json.dumps(track_parameters or {})],
                          capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    return {k: np.array(v) for k, v in json.loads(done.stdout.strip().splitlines()[-1]).items()}
