#!/bin/bash
# Tenth: N = 1 with 10 seeds at 1 m/s (its std was from 3 seeds only).
source /tmp/micro2_env.sh
R=experiments/results/micro2
D="/work/venv/bin/python experiments/coarsening_diagnosis.py"
run() { name=$1; shift; { echo "== $(date -u +%T) $*"; uptime; /usr/bin/time -f "wall %e s, user %U s, sys %S s, maxrss %M kB" "$@"; echo "== $(date -u +%T) done rc=$?"; uptime; } > $R/$name.log 2>&1; }
run diag_10seeds_N1_150us $D --seeds 10 --speeds 1.0 --factors 1 --min-after-contact 150e-6 --json $R/diag_10seeds_N1_150us.json
