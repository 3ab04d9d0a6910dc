"""Write examples/data/record-mm.txt: a stand-in for a measured rail record (x in m, r in mm),
a 400 m sample of the Chinese ballastless spectrum, 2-100 m, seed 7, every 0.1 m, from x = -60 m
(the rear wheelset of the car starts 17.5 m behind the first). Not a measurement."""
from pathlib import Path

import numpy as np

from orchestrator import excitation as irr

rail = irr.BlockProfile([irr.psd("china-ballastless")], seed=7, bands=[(2.0, 100.0)])
x = np.arange(-60.0, 340.0 + 1e-9, 0.1)
r_mm = rail.at(x) * 1e3
lines = ["# x [m], r [mm]: a stand-in for a measured record (examples/data/make_record.py)"]
lines += [f"{a:.2f} {b:.5f}" for a, b in zip(x, r_mm)]
Path(__file__).with_name("record-mm.txt").write_text("\n".join(lines) + "\n")
