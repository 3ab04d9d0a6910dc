"""Timing of the irregularity generator and the profile reader/writer.

    python -m benchmarks.irregularity     (from the repository root)

Generates 50 km of the Chinese spectrum at dx = 0.01 m (5·10⁶ points) by IFFT, the default
TIPM synthetic record, and writes/reads a 50 km record at dx = 0.25 m (200 001 lines).
"""
from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

from orchestrator import irregularity as irr


def timed(label, func):
    t0 = time.perf_counter()
    out = func()
    print(f"{label:<50s} {time.perf_counter() - t0:7.2f} s")
    return out


def main():
    p = timed("generate 50 km at dx=0.01 m (5e6 points, ifft)",
              lambda: irr.generate_profile("china-ballastless", 50_000.0, 0.01, seed=1))
    print(f"{'':<50s} rms {1e3 * np.std(p.r):.4f} mm (target {1e3 * irr.band_rms('china-ballastless'):.4f})")
    rec = timed("synthetic_record(50 km, dx=0.25 m)", lambda: irr.synthetic_record(50.0, 0.25, 0))
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "record.txt"
        timed("write_profile (200 001 lines)", lambda: irr.write_profile(rec, path))
        back = timed("read_profile (200 001 lines)", lambda: irr.read_profile(path))
    assert np.allclose(back.r, rec.r, rtol=1e-14, atol=0)


if __name__ == "__main__":
    main()
