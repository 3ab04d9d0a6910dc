"""The FMU adapters' vectorised reads and writes (the master's hot path, issue 16) against the
one-variable-at-a-time setters and getters they replace, in process (no FMU built)."""
from __future__ import annotations

import numpy as np

from fmu_track.vtim_track_slave import VtimTrack
from fmu_vehicle.vtim_car_slave import VtimCar

DT = 1e-4


def _references(slave) -> dict[str, int]:
    return {v.name: v.value_reference for v in slave.vars.values()}


def _started_track() -> tuple[VtimTrack, dict]:
    track = VtimTrack(instance_name="hot-path")
    vr = _references(track)
    for j, (x, f) in enumerate(zip([40.0, 37.5, 22.5, 20.0], [7e4, 7.1e4, 6.9e4, 7e4])):
        track.vars[vr[f"contact[{j + 1}].x"]].setter(x)
        track.vars[vr[f"contact[{j + 1}].force"]].setter(f)
    track.exit_initialization_mode()
    return track, vr


def test_track_writes_in_any_order_equal_one_setter_per_variable():
    """The master's write (forces, then positions: slices) and a shuffled one (index arrays)
    leave the track's inputs as the variables' own setters do, and step it to the same state."""
    names = [f"contact[{j + 1}].{field}" for field in ("force", "x") for j in range(4)]
    values = [7.2e4, 7.0e4, 6.8e4, 7.1e4, 40.01, 37.51, 22.51, 20.01]
    shuffled = [5, 0, 7, 2, 1, 6, 3, 4]
    runs = []
    for how in ("setters", "in order", "shuffled"):
        track, vr = _started_track()
        track.do_step(0.0, DT)
        if how == "setters":
            for name, value in zip(names, values):
                track.vars[vr[name]].setter(value)
        else:
            order = range(8) if how == "in order" else shuffled
            track.set_real([vr[names[i]] for i in order], [values[i] for i in order])
        np.testing.assert_array_equal(track.forces, values[:4])
        np.testing.assert_array_equal(track.x, values[4:])
        track.do_step(DT, DT)
        runs.append(track.get_real([vr[f"contact[{j + 1}].{o}"] for o in ("z", "vz", "az") for j in range(4)]))
    assert runs[0] == runs[1] == runs[2]


def test_vehicle_writes_and_reads_equal_one_variable_at_a_time():
    """Forces written in order (a slice) or reversed (an index array) and the outputs read
    in one call equal the variables' own setters and getters, bit for bit."""
    F = [7.2e4, 6.9e4, 7.05e4, 6.95e4]
    names = [f"wheelset[{i + 1}].{f}" for f in ("x", "z", "vz", "az") for i in range(4)] + ["carbody.az", "carbody.z"]
    runs = []
    for how in ("setters", "in order", "reversed"):
        car = VtimCar(instance_name="hot-path")
        vr = _references(car)
        car.exit_initialization_mode()
        for k in range(3):
            car.do_step(k * DT, DT)
            refs = [vr[f"wheelset[{i + 1}].force"] for i in range(4)]
            if how == "setters":
                for ref, value in zip(refs, F):
                    car.vars[ref].setter(value)
                runs.append([car.vars[vr[name]].getter() for name in names])
            else:
                order = slice(None) if how == "in order" else slice(None, None, -1)
                car.set_real(refs[order], F[order])
                runs.append(car.get_real([vr[name] for name in names]))
    third = len(runs) // 3
    assert runs[:third] == runs[third:2 * third] == runs[2 * third:]


def test_track_reads_in_table_order_shuffled_and_mixed_equal_one_getter_per_variable():
    """After a step and forces set after it, the master's reads (the rail z and compliance;
    the recorded z, vz, az, slab and CSL z: one slice of the output table), the same
    variables shuffled (an index array) and a read mixing outputs, inputs and a parameter
    (libcosim's observer) give what the variables' own getters give, bit for bit."""
    track, vr = _started_track()
    track.do_step(0.0, DT)
    track.set_real([vr[f"contact[{j + 1}].force"] for j in range(4)], [7.2e4, 7.0e4, 6.8e4, 7.1e4])
    recorded = [f"contact[{j + 1}].{o}" for o in ("z", "vz", "az", "slab_z", "csl_z") for j in range(4)]
    hot = [f"contact[{j + 1}].z" for j in range(4)] + [f"contact[{j + 1}].compliance[{k + 1}]"
                                                        for j in range(4) for k in range(4)]
    mixed = ["contact[2].csl_z", "contact[3].x", "rail_E", "contact[1].compliance[2]", "contact[4].force"]
    rng = np.random.default_rng(3)
    for names in (recorded, hot, mixed):
        for order in (np.arange(len(names)), rng.permutation(len(names))):
            asked = [names[i] for i in order]
            expected = [track.vars[vr[name]].getter() for name in asked]  # one getter per variable
            track._table_level = 0  # the reads below start from a stale table, as after a force change
            assert track.get_real([vr[name] for name in asked]) == expected, asked
    assert isinstance(track._read_plans[tuple(vr[name] for name in recorded)][1], slice)  # the slice path ran


def test_vehicle_reads_in_output_order_equal_one_getter_per_variable():
    """A read of outputs that run in the output vector's order (one slice), the same shuffled
    and one with a parameter among them equal the getters, bit for bit."""
    car = VtimCar(instance_name="hot-path-reads")
    vr = _references(car)
    car.exit_initialization_mode()
    car.do_step(0.0, DT)
    car.set_real([vr[f"wheelset[{i + 1}].force"] for i in range(4)], [7.2e4, 6.9e4, 7.05e4, 6.95e4])
    in_order = [name for name in car._model.output_names
                if name.startswith("wheelset[") and name.endswith((".x", ".z")) or ".compliance[" in name]
    assert in_order == car._model.output_names[:len(in_order)]  # the master's read after a step: the vector's head
    for names in (in_order, in_order[::-1], in_order[:3] + ["k_s"] + in_order[3:]):
        expected = [car.vars[vr[name]].getter() for name in names]
        car._values = None
        assert car.get_real([vr[name] for name in names]) == expected, names
    assert isinstance(car._read_plans[tuple(vr[name] for name in in_order)][0], slice)
