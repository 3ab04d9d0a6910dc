"""The ``contact-fmu`` scheme (a vehicle FMU with neither compliance outputs nor state support,
coupled to the track FMU with contact by signal exchange) against the same car coupled by
feedthrough, in the same benchmark: the largest force difference (relative to the peak force),
over the run and after its first 0.1 s, and the wall time of the stepping with its ratio to
feedthrough.

    python benchmarks/contact_fmu.py [--distance 1000] [--fmus python|native]

The vehicle is tests/stateless_car.py's (the built-in car without compliance outputs and state
support), run with ``coupling = "auto"``. Each run is its own ``vtim run`` process.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import h5py
import numpy as np

from _runs import forces, vtim_run, workdir

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from stateless_car import build_stateless_car  # noqa: E402 (the test vehicle, in tests/)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--distance", type=float, default=1000.0, help="m (default 1000)")
    parser.add_argument("--fmus", choices=("python", "native"), default="python", help="the track's kind")
    args = parser.parse_args()
    tmp = workdir()
    car = build_stateless_car(tmp)
    base = {"run": {"distance_m": args.distance, "fmus": args.fmus}, "output": {"plots": False}}
    runs = {}
    for label, vehicle in (("feedthrough", {}), ("contact-fmu", {"vehicle": {"model": str(car)}})):
        summary, folder = vtim_run({**base, **vehicle}, tmp, label)
        with h5py.File(folder / "results.h5", "r") as f:
            t = f["t"][:]
        runs[label] = (summary, forces(folder))
    (ref, F_ref), (got, F) = runs["feedthrough"], runs["contact-fmu"]
    assert got["coupling"] == "contact-fmu", got["coupling"]
    error = np.abs(F - F_ref).max(axis=1) / np.abs(F_ref).max()
    print(f"default scenario, {args.distance:g} m, {len(t)} steps, {args.fmus} track")
    print(f"{'coupling':<14}{'wall [s]':>10}{'/ feedthrough':>15}{'max |dF|/peak':>15}{'after 0.1 s':>13}")
    print(f"{'feedthrough':<14}{ref['wall_time_s']:>10.2f}{1.0:>15.2f}{0.0:>15.2e}{0.0:>13.2e}")
    print(f"{'contact-fmu':<14}{got['wall_time_s']:>10.2f}{got['wall_time_s'] / ref['wall_time_s']:>15.2f}"
          f"{error.max():>15.2e}{error[t >= 0.1].max():>13.2e}")


if __name__ == "__main__":
    main()
