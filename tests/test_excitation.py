"""Coupled runs with short-wave excitation and with sampled records (issue 14 items 2 and 3).

Each case runs in a subprocess (the co-simulation's process exit, see tests/conftest.py),
monolithic for speed: the co-simulation gives the same forces (tests/test_master.py).
"""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import h5py
import numpy as np
from scipy.signal import welch

ROOT = Path(__file__).resolve().parents[1]


def _force(folder: Path):
    with h5py.File(folder / "results.h5", "r") as f:
        assert f.attrs["complete"]
        return f["t"][:], f["force"][:], float(f.attrs["statistics_from_s"])


def test_paper_fig8_force_psd_peaks_at_p2(tmp_path):
    """examples/paper-fig8.toml over 300 m (of its 1000 m): above 40 Hz the wheel–rail force
    PSD has its maximum at the P2 resonance, between 50 and 100 Hz (the track's frequency-
    domain analysis puts P2 at 69–73 Hz). Welch, Hann segments of 0.41 s (2.4 Hz lines),
    averaged over the four wheelsets."""
    out = tmp_path / "fig8"
    subprocess.run([sys.executable, "-m", "orchestrator.cli", "run", str(ROOT / "examples" / "paper-fig8.toml"),
                    "--out", str(out), "--distance", "300", "--coupling", "monolithic", "--no-progress"],
                   check=True, capture_output=True, text=True, timeout=600)
    t, force, from_s = _force(out)
    kept = t >= from_s
    assert from_s > 0.5  # the default statistics start leaves the start-up out
    f, p = welch(force[kept].T, fs=1 / np.median(np.diff(t)), nperseg=4096, axis=-1)
    p = p.mean(axis=0)
    above = f > 40.0
    peak = f[above][np.argmax(p[above])]
    assert 50.0 <= peak <= 100.0, f"force PSD maximum above 40 Hz at {peak:.1f} Hz"
    # and it is excited: the force RMS in 50–1000 Hz is above 5 % of P₀ (measured 20 kN over 1 km;
    # the default scenario has 0.89 kN there, the fastener-passing line alone)
    band = (f >= 50) & (f <= 1000)
    assert np.sqrt(np.sum(p[band]) * (f[1] - f[0])) > 0.05 * 111e3


RECORD_SCRIPT = r"""
import json, os, sys
import numpy as np
import h5py
from dataclasses import replace
from scipy.signal import welch
from orchestrator import excitation as irr
from orchestrator.run import run
from orchestrator.scenario import Scenario

out, distance = sys.argv[1], float(sys.argv[2])
fine = irr.generate_profile("china-ballastless", 1000.0, 0.01, seed=1)
fine = replace(fine, x=fine.x - 50.0)
record = irr.IrregularityProfile(fine.x[::25], fine.r[::25], source="every 25th sample: dx = 0.25 m")


class Linear:  # what the records were before: linear interpolation of the raw samples
    def at(self, x):
        return np.interp(x, record.x, record.r)


result = {}
for name, profile in (("fine", fine), ("record", record), ("linear", Linear())):
    s = Scenario(distance_m=distance, coupling="monolithic", plots=False, statistics_from_m=20.0)
    run(s, f"{out}/{name}", progress=False, irregularity=profile)
    with h5py.File(f"{out}/{name}/results.h5", "r") as f:
        t, force = f["t"][:], f["force"][:]
    kept = t * s.speed_m_s >= 20.0
    freq, p = welch(force[kept].T, fs=1 / s.dt_s, nperseg=4096, axis=-1)
    sel = (freq >= 350) & (freq <= 450)
    result[name] = {"rms_350_450_N": float(np.sqrt(np.sum(p[:, sel], axis=1).max() * (freq[1] - freq[0]))),
                    "peak_N": float(force[kept].max())}
print(json.dumps(result))
sys.stdout.flush()
os._exit(0)
"""


def test_record_at_0_25_m_gives_the_forces_of_the_profile_at_0_01_m(tmp_path):
    """The same 2–200 m profile, sampled at 0.01 m and as an inspection car's record at
    0.25 m (v/dx = 389 Hz at 350 km/h), over 200 m: the force RMS in 350–450 Hz at most 2×
    and the peak force within 1 % (band-limited reconstruction; measured 1.0000× and 0.02 %).
    The raw record interpolated linearly fails both (measured 25× and 3.6 %)."""
    done = subprocess.run([sys.executable, "-c", RECORD_SCRIPT, str(tmp_path), "200"], check=True,
                          capture_output=True, text=True, timeout=600)
    r = json.loads(done.stdout.strip().splitlines()[-1])
    fine, record, linear = r["fine"], r["record"], r["linear"]
    assert record["rms_350_450_N"] <= 2 * fine["rms_350_450_N"]
    assert abs(record["peak_N"] / fine["peak_N"] - 1) < 0.01
    assert linear["rms_350_450_N"] > 2 * fine["rms_350_450_N"]  # the test sees the comb
