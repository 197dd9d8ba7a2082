"""Cost of recovering a known Hamaker constant: optax fits (sign step and Adam on the
jvp derivative, sign step on the smoothed-in-parameter FD, h = 0.2 by default) from 10x
and 0.1x A_true against Brent's method on the bracket [A_true/10, 10 A_true], in
forward-run equivalents, on the microscale agglomerate-wall impact.

Usage::

    PYTHONPATH=. python experiments/fit_cost.py                       # test-sized batch
    PYTHONPATH=. python experiments/fit_cost.py --seeds 4 --speeds 0.5 1.0 --steps 2000 \
        --width 3e-7
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from jaxdpi import calibrate as cal
from jaxdpi.dem import DEMConfig
from jaxdpi.scenarios.agglomerate import AgglomerateSpec


def _timed(f, repeat=3):
    f()  # compile
    t0 = time.perf_counter()
    for _ in range(repeat):
        f()
    return (time.perf_counter() - t0) / repeat


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument("--speeds", type=float, nargs="+", default=[1.0])
    ap.add_argument("--factor", type=int, default=13)
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--width", type=float, default=1e-7)
    ap.add_argument("--a-true", type=float, default=2e-19)
    ap.add_argument("--smoothing", type=float, default=0.2, help="h in ln A of the smoothed mode")
    ap.add_argument("--xtol", type=float, default=0.01, help="tolerance in ln A (both methods)")
    args = ap.parse_args()

    spec = AgglomerateSpec(factor=args.factor)
    pos = cal.placed_agglomerates(spec, range(args.seeds))
    batch = cal.impact_batch(spec, pos, args.speeds, config=DEMConfig(rolling_model="epsd2"))
    n, w, a_true = args.steps, args.width, args.a_true
    la = math.log(a_true)
    t_fwd = _timed(lambda: cal.batch_surrogate(batch, la, n, width=w, derivative=None))
    t_jvp = _timed(lambda: cal.batch_surrogate(batch, la, n, width=w))
    ratio = t_jvp / t_fwd
    print(
        f"# batch {batch.seed.size} ({args.seeds} seeds x {args.speeds} m/s), {n} steps, "
        f"width {w} m, A_true {a_true} J"
    )
    print(f"forward {t_fwd:.3f} s/call, jvp {t_jvp:.3f} s/call: jvp = {ratio:.2f} forward runs")
    target = cal.batch_surrogate(batch, la, n, width=w).value
    runs = (("rprop", 0.5, "forward", ratio), ("adam", 0.3, "forward", ratio))
    runs += (("rprop", 0.5, "smoothed", 3.0),)
    for opt, lr, mode, cost in runs:
        for start in (10.0, 0.1):
            r = cal.fit_hamaker(
                batch,
                target,
                n,
                log_a0=la + math.log(start),
                width=w,
                optimizer=opt,
                learning_rate=lr,
                xtol=args.xtol,
                max_iter=150,
                mode=mode,
                smoothing=args.smoothing,
            )
            print(
                f"{opt:5s} {mode:8s} from {start:4}x: A/A_true = {r.hamaker / a_true:.4f}, "
                f"{'converged' if r.converged else 'NOT converged'} in {r.iterations} "
                f"iterations, {r.evaluations} evaluations = {r.evaluations * cost:.1f} "
                f"forward-run equivalents ({r.seconds:.1f} s)"
            )
    r = cal.bracket_root(
        batch, target, n, bracket=(la - math.log(10), la + math.log(10)), width=w, xtol=args.xtol
    )
    print(
        f"brentq on [A/10, 10A]: A/A_true = {r.hamaker / a_true:.4f} in {r.evaluations} "
        f"forward runs; points A/A_true = {np.round(np.exp(r.points) / a_true, 3).tolist()}"
    )


if __name__ == "__main__":
    main()
