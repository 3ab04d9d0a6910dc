"""Set-up time of the slab track in C (fmu_track/native/track_model.c, what a native track FMU
runs at initialisation and at its first step) beside the Python set-up it replaces
(fmu_track/model.py SlabTrack with scipy/LAPACK), for the default track and two variants.

Set-up is everything before the first step: the parameters checked, the window placed, M, C, K
assembled with the absorbing ends, K factorised and the static start solved under the paper
car's four wheelset loads, then for Δt = 0.1 ms the scheme's operators, K_eff and its factor,
the K_eff⁻¹ rows of the rail DOFs and their numerical support. Python: ``SlabTrack(...)``,
``static``, ``stepper(dt)``; C: ``track_model_create``, ``track_model_static``,
``track_model_prepare`` (through ctypes; the call cost is negligible against milliseconds).
Figures are medians of ``--repeat`` runs in this one process; the machine may be shared, so
compare within one run only. Run from the repository root:

    python benchmarks/native_setup.py [--repeat 7]
"""
import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))  # the ctypes binding of the native model (tests only)

from fmu_track.model import SlabTrack  # noqa: E402
from fmu_track.parameters import MeshParams, TrackParams, WindowParams  # noqa: E402
from native_track import NativeTrack, compile_library, load  # noqa: E402

DT = 1e-4
P0 = (31994 / 4 + 3333 / 2 + 1650) * 9.81  # N, the paper car's static wheelset load
X_START = 100.0 + np.array([0.0, -2.5, -17.5, -20.0])
VARIANTS = {
    "default (joints, generalised-α)": (TrackParams(), MeshParams()),
    "Newmark (ρ∞ = 1)": (TrackParams(), MeshParams(rho_infinity=1.0)),
    "continuous slab": (TrackParams(continuous_slab=True), MeshParams()),
}


def python_setup(track, mesh) -> float:
    start = time.perf_counter()
    model = SlabTrack(X_START, track, mesh, WindowParams())
    model.static(np.full(4, P0))
    model.stepper(DT)
    return time.perf_counter() - start


def native_setup(lib, track, mesh) -> float:
    start = time.perf_counter()
    model = NativeTrack(lib, X_START, track, mesh)
    model.static(np.full(4, P0))
    model.prepare(DT)
    elapsed = time.perf_counter() - start
    model.close()
    return elapsed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeat", type=int, default=7)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        lib = load(compile_library(Path(tmp)))
        print(f"set-up of the track before its first step, Δt = {DT * 1e3} ms, median of {args.repeat} (ms)")
        print(f"{'variant':34s} {'Python':>10s} {'C':>10s} {'Python / C':>11s}")
        for name, (track, mesh) in VARIANTS.items():
            python_setup(track, mesh), native_setup(lib, track, mesh)  # warm-up (imports, caches)
            py = statistics.median(python_setup(track, mesh) for _ in range(args.repeat))
            c = statistics.median(native_setup(lib, track, mesh) for _ in range(args.repeat))
            print(f"{name:34s} {py * 1e3:10.2f} {c * 1e3:10.2f} {py / c:11.2f}")


if __name__ == "__main__":
    main()
