#!/bin/bash
# Eighth queue: the runs of the rolling table that had stopped at 40 us, again with >= 150 us.
source /tmp/micro2_env.sh
R=experiments/results/micro2
PY=/work/venv/bin/python
D="$PY experiments/coarsening_diagnosis.py"
run() { name=$1; shift; { echo "== $(date -u +%T) $*"; uptime; /usr/bin/time -f "wall %e s, user %U s, sys %S s, maxrss %M kB" "$@"; echo "== $(date -u +%T) done rc=$?"; uptime; } > $R/$name.log 2>&1; }
run diag_unscaled_N26_150us $D --seeds 3 --speeds 0.5 1.0 --factors 26 --unscaled-rolling --min-after-contact 150e-6 --json $R/diag_unscaled_N26_150us.json
run diag_unscaled_noapiapi_N10_150us $D --seeds 3 --speeds 0.5 1.0 --factors 10 --unscaled-rolling --no-api-api --min-after-contact 150e-6 --json $R/diag_unscaled_noapiapi_N10_150us.json
run diag_mur0.1_noapiapi_N1_150us $D --seeds 3 --speeds 0.5 1.0 --factors 1 --mu-r-factor 0.1 --no-api-api --min-after-contact 150e-6 --json $R/diag_mur0.1_noapiapi_N1_150us.json
