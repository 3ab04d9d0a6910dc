"""Timing of the irregularity generator and the profile reader/writer.

    python -m benchmarks.irregularity     (from the repository root)

Generates 50 km of the Chinese spectrum at dx = 0.01 m (5·10⁶ points) by IFFT, the default
TIPM synthetic record, and writes/reads a 50 km record at dx = 0.25 m (200 001 lines). Then
the per-step cost of ``at(x)`` for four wheels (the coupling's hot path) on the default
profile, on that record interpolated linearly as it is (before band-limited reconstruction)
and through its band-limited reconstruction, and on the examples/paper-fig8.toml rail; and
the one-off cost of the reconstruction.
"""
from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

from orchestrator import excitation as irr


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

    from orchestrator.scenario import Scenario, from_toml, make_irregularity

    example = Path(__file__).parents[1] / "examples" / "paper-fig8.toml"
    default = make_irregularity(Scenario())
    fig8 = timed("examples/paper-fig8.toml rail (in blocks)", lambda: make_irregularity(from_toml(example)))
    raw = irr.IrregularityProfile(rec.x, rec.r)
    dense = timed("band-limited reconstruction of the 50 km record", lambda: raw.dense)
    print(f"{'':<50s} {rec.x.size} -> {dense[0].size} points, {dense[0].nbytes * 2 / 1e6:.0f} MB")
    # the record interpolated linearly as it is (what vtim did before): a band that asks for
    # no reconstruction (q = 1)
    linear = irr.IrregularityProfile(rec.x, rec.r, band=(32 * rec.dx, rec.length))
    assert linear.dense[0] is linear.x.base
    cases = {"default rail (0.05 m, in blocks)": default, "record as it is (0.25 m, linear)": linear,
             "record band-limited (0.25/16 m)": raw, f"paper-fig8 rail (finest {fig8.dx:g} m, in blocks)": fig8}
    # wheels 0, 2.5, 17.5, 20 m apart moving 350 km/h x 0.1 ms a step, as in a run
    xs = 100.0 + 0.00972 * np.arange(50_000)[:, None] + np.array([0.0, 2.5, 17.5, 20.0])
    base = None
    for label, profile in cases.items():
        profile.at(xs[0])
        t0 = time.perf_counter()
        for x in xs:
            profile.at(x)
        us = (time.perf_counter() - t0) / len(xs) * 1e6
        base = base or us
        print(f"at(x), four wheels: {label:<44s} {us:6.2f} us  ({us / base:.2f}x the default)")

if __name__ == "__main__":
    main()
