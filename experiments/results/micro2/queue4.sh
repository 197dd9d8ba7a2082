#!/bin/bash
# Fourth queue (after queue3.sh): 10 seeds at 1 m/s for N = 10 and 26 (seed sampling of the
# wall-facing hemisphere with 13 or 5 API).
source /tmp/micro2_env.sh
R=experiments/results/micro2
PY=/work/venv/bin/python
while kill -0 $(cat /tmp/micro2_queue3.pid) 2>/dev/null; do sleep 10; done
run() { name=$1; shift; { echo "== $(date -u +%T) $*"; uptime; /usr/bin/time -f "wall %e s, user %U s, sys %S s, maxrss %M kB" "$@"; echo "== $(date -u +%T) done rc=$?"; uptime; } > $R/$name.log 2>&1; }
run diag_10seeds_N10_N26 $PY experiments/coarsening_diagnosis.py --seeds 10 --speeds 1.0 --factors 10 26 --json $R/diag_10seeds_N10_N26.json
