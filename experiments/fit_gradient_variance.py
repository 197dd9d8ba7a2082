"""How the derivative of the smooth FPF wrt log A scatters across seeds, against the
rollout length and the surrogate width (microscale agglomerate-wall impact, 90 deg).

For every (window, width) it reports, over a batch of agglomerate seeds at one speed:

* the batch-mean forward-mode derivative d FPF_s / d ln A (jvp) and its seed scatter
  (standard deviation over seeds, and std / |mean|);
* the central finite difference of the batch mean with a small step (h = 1e-3: is the
  tangent the derivative of the function we evaluate?) and with a large step
  (h = 0.2, i.e. A x/ 1.22: the derivative of the surrogate smoothed in the parameter,
  the "smoothed-in-parameter" estimator), and the seed scatter of the latter;
* the fraction of members whose derivative has the wrong (positive) sign.

Then the rolling-friction comparison: the cdt torque direction omega_rel/|omega_rel| is
singular for API at rest, which blows the tangent up when nothing breaks (10x A).

Usage (small, ~10 min on a loaded 2-core CPU)::

    PYTHONPATH=. python experiments/fit_gradient_variance.py --seeds 8 \
        --out experiments/results/fit_gradient_variance.json
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import time

import numpy as np

from jaxdpi import calibrate as cal
from jaxdpi.dem import DEMConfig
from jaxdpi.scenarios.agglomerate import AgglomerateSpec


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=8)
    ap.add_argument("--factor", type=int, default=13)
    ap.add_argument("--speed", type=float, default=1.0, help="normal impact speed (m/s)")
    ap.add_argument("--hamaker", type=float, default=2e-19, help="A at which to differentiate (J)")
    ap.add_argument("--steps", type=int, nargs="+", default=[500, 1000, 2000, 4000, 8000])
    ap.add_argument("--widths", type=float, nargs="+", default=[3e-8, 1e-7, 3e-7, 1e-6, 3e-6])
    ap.add_argument("--out", default=None, help="JSON file for the numbers")
    args = ap.parse_args()

    dt = 2e-9
    spec = AgglomerateSpec(factor=args.factor)
    pos = cal.placed_agglomerates(spec, range(args.seeds))
    batch = cal.impact_batch(
        spec, pos, [args.speed], dt=dt, config=DEMConfig(rolling_model="epsd2")
    )
    la = math.log(args.hamaker)
    rows = []
    print(
        f"# {args.seeds} seeds, N = {args.factor} ({spec.n_sim} API), {args.speed} m/s, "
        f"A = {args.hamaker:.3g} J, dt = {dt} s, epsd2 rolling; {platform.processor() or platform.machine()}"
    )
    print(
        "window_us width_m   FPF_s   dFPF/dlnA  seed_std  std/|mean|  FD(1e-3)  FD(0.2)  "
        "FD0.2_seed_std  wrong_sign  s/call"
    )
    for n in args.steps:
        for w in args.widths:
            t0 = time.perf_counter()
            s = cal.batch_surrogate(batch, la, n, width=w)
            t_call = time.perf_counter() - t0
            fd = {}
            for h in (1e-3, 0.2):
                up = cal.batch_surrogate(batch, la + h, n, width=w)
                dn = cal.batch_surrogate(batch, la - h, n, width=w)
                fd[h] = ((up.value - dn.value) / (2 * h), (up.members - dn.members) / (2 * h))
            g = s.member_grads
            row = {
                "n_steps": n,
                "window_s": n * dt,
                "width_m": w,
                "value": s.value,
                "grad": s.grad,
                "grad_seed_std": float(np.std(g, ddof=1)),
                "grad_cv": float(np.std(g, ddof=1) / max(abs(s.grad), 1e-300)),
                "fd_1e-3": fd[1e-3][0],
                "fd_0.2": fd[0.2][0],
                "fd_0.2_seed_std": float(np.std(fd[0.2][1], ddof=1)),
                "wrong_sign": float(np.mean(g > 0)),
                "member_grads": g.tolist(),
                "seconds_per_call": t_call,
            }
            rows.append(row)
            print(
                f"{n * dt * 1e6:8.0f}  {w:7.0e}  {s.value:6.3f}  {s.grad:10.4g}  "
                f"{row['grad_seed_std']:8.3g}  {row['grad_cv']:9.3g}  {row['fd_1e-3']:8.4g}  "
                f"{row['fd_0.2']:7.4g}  {row['fd_0.2_seed_std']:13.3g}  {row['wrong_sign']:9.2f}"
                f"  {t_call:6.2f}",
                flush=True,
            )
    rolling = []
    print("# rolling model: per-member dFPF_s/dlnA, 1000 steps, width 1e-7 m")
    for model in ("cdt", "epsd2"):
        b = cal.impact_batch(spec, pos, [args.speed], dt=dt, config=DEMConfig(rolling_model=model))
        for a in (args.hamaker, 10 * args.hamaker):
            s = cal.batch_surrogate(b, math.log(a), 1000, width=1e-7)
            rolling.append(
                {
                    "model": model,
                    "hamaker": a,
                    "value": s.value,
                    "member_grads": s.member_grads.tolist(),
                }
            )
            print(
                f"{model:6s} A = {a:.1e} J: FPF_s = {s.value:.4f}, max |d/dlnA| = "
                f"{np.max(np.abs(s.member_grads)):.3g}, mean = {s.grad:.3g}",
                flush=True,
            )
    if args.out:
        os.makedirs(os.path.dirname(args.out) or ".", exist_ok=True)
        tmp = args.out + ".tmp"
        with open(tmp, "w") as fh:
            json.dump({"args": vars(args), "rows": rows, "rolling": rolling}, fh, indent=1)
        os.replace(tmp, args.out)


if __name__ == "__main__":
    main()
