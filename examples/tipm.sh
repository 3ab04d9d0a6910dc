#!/bin/sh
# The track irregularity probabilistic model (TIPM, paper §4.2, docs/tipm.md): a 10 km
# synthetic record split into 40 segments, 8 representative PSDs run instead of the whole
# record, and the long run on the record to compare with. Writes tipm_table.md, tipm.json and
# plots into runs/tipm-example. Shorter: add --demo-km 2 --segments 10 --samples 4.
vtim tipm --demo --demo-km 10 --segments 40 --samples 8 --out runs/tipm-example "$@"
