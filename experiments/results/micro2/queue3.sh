#!/bin/bash
# Third queue (after queue2.sh): formation checks with the position comparison, N = 1, 10, 26.
source /tmp/micro2_env.sh
R=experiments/results/micro2
PY=/work/venv/bin/python
while kill -0 $(cat /tmp/micro2_queue2.pid) 2>/dev/null; do sleep 10; done
for f in formation_check_N10 formation_check_N26; do mv $R/$f.log $R/${f}_first.log; mv $R/$f.md $R/${f}_first.md; done
run() { name=$1; shift; { echo "== $(date -u +%T) $*"; uptime; /usr/bin/time -f "wall %e s, user %U s, sys %S s, maxrss %M kB" "$@"; echo "== $(date -u +%T) done rc=$?"; uptime; } > $R/$name.log 2>&1; }
run formation_check_N10 $PY experiments/fig4_microscale.py --formation-check --factor 10 --seeds 3 --out $R
run formation_check_N26 $PY experiments/fig4_microscale.py --formation-check --factor 26 --seeds 3 --out $R
run formation_check_N1 $PY experiments/fig4_microscale.py --formation-check --factor 1 --seeds 3 --out $R
