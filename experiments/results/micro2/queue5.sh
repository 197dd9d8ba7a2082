#!/bin/bash
# Fifth queue (after queue4.sh): is the extra DF of weaker rolling friction API-API knock-on?
source /tmp/micro2_env.sh
R=experiments/results/micro2
PY=/work/venv/bin/python
while kill -0 $(cat /tmp/micro2_queue4.pid) 2>/dev/null; do sleep 10; done
run() { name=$1; shift; { echo "== $(date -u +%T) $*"; uptime; /usr/bin/time -f "wall %e s, user %U s, sys %S s, maxrss %M kB" "$@"; echo "== $(date -u +%T) done rc=$?"; uptime; } > $R/$name.log 2>&1; }
run diag_unscaled_noapiapi_N10 $PY experiments/coarsening_diagnosis.py --seeds 3 --speeds 0.5 1.0 --factors 10 --unscaled-rolling --no-api-api --json $R/diag_unscaled_noapiapi_N10.json
run diag_mur0.1_noapiapi_N1 $PY experiments/coarsening_diagnosis.py --seeds 3 --speeds 0.5 1.0 --factors 1 --mu-r-factor 0.1 --no-api-api --json $R/diag_mur0.1_noapiapi_N1.json
