#!/bin/bash
# Seventh queue: the default stopping rule stops N >= 10 at 40 us although DF still grows.
# Same runs with a longer minimum time after contact.
source /tmp/micro2_env.sh
R=experiments/results/micro2
PY=/work/venv/bin/python
D="$PY experiments/coarsening_diagnosis.py"
run() { name=$1; shift; { echo "== $(date -u +%T) $*"; uptime; /usr/bin/time -f "wall %e s, user %U s, sys %S s, maxrss %M kB" "$@"; echo "== $(date -u +%T) done rc=$?"; uptime; } > $R/$name.log 2>&1; }
run diag_N10_v1_3seeds_250us $D --seeds 3 --speeds 1.0 --factors 10 --min-after-contact 250e-6 --json $R/diag_N10_v1_3seeds_250us.json
run diag_N10_noapiapi_150us $D --seeds 3 --speeds 1.0 --factors 10 --no-api-api --min-after-contact 150e-6 --json $R/diag_N10_noapiapi_150us.json
run diag_default_150us $D --seeds 3 --speeds 0.5 1.0 --factors 1 10 26 --min-after-contact 150e-6 --json $R/diag_default_150us.json
run diag_10seeds_150us $D --seeds 10 --speeds 1.0 --factors 10 26 --min-after-contact 150e-6 --json $R/diag_10seeds_150us.json
run diag_parcel_150us $D --seeds 3 --speeds 0.5 1.0 --factors 10 26 --method parcel --min-after-contact 150e-6 --json $R/diag_parcel_150us.json
