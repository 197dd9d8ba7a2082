#!/bin/bash
# Sequential queue of the micro2 measurements (run from the worktree root).
source /tmp/micro2_env.sh
R=experiments/results/micro2
PY=/work/venv/bin/python
while kill -0 $(cat /tmp/micro2_A.pid) 2>/dev/null; do sleep 10; done
run() { name=$1; shift; { echo "== $(date -u +%T) $*"; uptime; /usr/bin/time -f "wall %e s, user %U s, sys %S s, maxrss %M kB" "$@"; echo "== $(date -u +%T) done rc=$?"; uptime; } > $R/$name.log 2>&1; }
run diag_unscaled_N10 $PY experiments/coarsening_diagnosis.py --seeds 3 --speeds 0.5 1.0 --factors 10 --unscaled-rolling --json $R/diag_unscaled_N10.json
run diag_rolling_none $PY experiments/coarsening_diagnosis.py --seeds 3 --speeds 0.5 1.0 --factors 1 10 --rolling none --json $R/diag_rolling_none.json
run diag_parcel $PY experiments/coarsening_diagnosis.py --seeds 3 --speeds 0.5 1.0 --factors 10 26 --method parcel --json $R/diag_parcel.json
run formation_check_N10 $PY experiments/fig4_microscale.py --formation-check --factor 10 --seeds 3 --out $R
run formation_check_N26 $PY experiments/fig4_microscale.py --formation-check --factor 26 --seeds 3 --out $R
