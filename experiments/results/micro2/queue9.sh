#!/bin/bash
# Ninth: does the late DF growth of unscaled N = 26 need API-API interactions?
source /tmp/micro2_env.sh
R=experiments/results/micro2
D="/work/venv/bin/python experiments/coarsening_diagnosis.py"
run() { name=$1; shift; { echo "== $(date -u +%T) $*"; uptime; /usr/bin/time -f "wall %e s, user %U s, sys %S s, maxrss %M kB" "$@"; echo "== $(date -u +%T) done rc=$?"; uptime; } > $R/$name.log 2>&1; }
run diag_unscaled_noapiapi_N26_150us $D --seeds 3 --speeds 0.5 1.0 --factors 26 --unscaled-rolling --no-api-api --min-after-contact 150e-6 --json $R/diag_unscaled_noapiapi_N26_150us.json
