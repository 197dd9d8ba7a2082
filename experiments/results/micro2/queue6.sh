#!/bin/bash
# Sixth queue (after queue5.sh): N = 10 seed 0 gave DF 0.385 in a 6-member batch and 0.615 in a
# 10-member batch. Same 3 seeds, speed 1.0 only: default stopping vs running >= 90 us after contact.
source /tmp/micro2_env.sh
R=experiments/results/micro2
PY=/work/venv/bin/python
while kill -0 $(cat /tmp/micro2_queue5.pid) 2>/dev/null; do sleep 10; done
run() { name=$1; shift; { echo "== $(date -u +%T) $*"; uptime; /usr/bin/time -f "wall %e s, user %U s, sys %S s, maxrss %M kB" "$@"; echo "== $(date -u +%T) done rc=$?"; uptime; } > $R/$name.log 2>&1; }
run diag_N10_v1_3seeds $PY experiments/coarsening_diagnosis.py --seeds 3 --speeds 1.0 --factors 10 --json $R/diag_N10_v1_3seeds.json
run diag_N10_v1_3seeds_long $PY experiments/coarsening_diagnosis.py --seeds 3 --speeds 1.0 --factors 10 --min-after-contact 90e-6 --json $R/diag_N10_v1_3seeds_long.json
