"""Does the packed batch layout change the microscale impact's DF? (issue 11)

Usage: ``python benchmarks/packed_vs_vmap_df.py [--seeds 10] [--speeds 5]``

Runs the same Fig. 4-style panel (``--seeds`` agglomerates x ``--speeds`` normal speeds
0.2-1.0 m/s, wall 90 deg, N = 1, the microscale defaults, each impact to jaxdpi's
stopping rule) twice with :func:`jaxdpi.scenarios.impact.run_impacts`: with the members
stepped as one packed system and with ``vmap`` over the members (``$JAXDPI_BATCH_LAYOUT``
= ``packed`` / ``vmap``, which decides for every ``batch_layout="auto"`` Simulation). The two agree to round-off at the first step
(``tests/test_packed_batch.py``); fragmentation then amplifies round-off, so the
criterion of issue 11 is the DF: per speed, the mean DF difference against the seed
scatter (standard error of the mean of the paired differences), and how many members
have the same DF to the last API. Wall times of both are printed (compile included).
Ends with ``RESULT name=value`` lines.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

from jaxdpi.scenarios.agglomerate import AgglomerateSpec, form_agglomerates
from jaxdpi.scenarios.impact import ImpactSpec, run_impacts


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--speeds", type=int, default=5)
    args = ap.parse_args(argv)
    if args.seeds < 2 or args.speeds < 1:
        ap.error("--seeds must be >= 2 and --speeds >= 1")
    spec, imp = AgglomerateSpec(), ImpactSpec()
    formed = form_agglomerates(spec, list(range(args.seeds)))
    speeds = np.linspace(0.2, 1.0, args.speeds)
    df, wall = {}, {}
    for layout in ("packed", "vmap"):
        os.environ["JAXDPI_BATCH_LAYOUT"] = layout  # read when a batched run starts
        t0 = time.perf_counter()
        r = run_impacts(spec, imp, formed.api_positions, speeds)
        wall[layout] = time.perf_counter() - t0
        df[layout] = r.df.reshape(args.seeds, args.speeds)
        print(f"{layout}: {wall[layout]:.1f} s (compile included)", flush=True)
    diff = df["packed"] - df["vmap"]
    print(
        "speed [m/s]  DF packed (mean +- std)  DF vmap  mean diff  SEM of diff  z  "
        "diff / seed std  same DF"
    )
    worst_z = 0.0
    for k, v in enumerate(speeds):
        p, q, d = df["packed"][:, k], df["vmap"][:, k], diff[:, k]
        sem = float(np.std(d, ddof=1) / np.sqrt(len(d)))
        z = float(np.mean(d) / sem) if sem > 0 else 0.0
        worst_z = max(worst_z, abs(z))
        print(
            f"{v:10.2f}  {p.mean():.3f} +- {p.std(ddof=1):.3f}  {q.mean():.3f} +- {q.std(ddof=1):.3f}"
            f"  {d.mean():+.4f}  {sem:.4f}  {z:+.2f}  {d.mean() / max(q.std(ddof=1), 1e-12):+.2f}"
            f"  {int(np.sum(d == 0))}/{len(d)}"
        )
    print(f"RESULT members_with_equal_df={int(np.sum(diff == 0))}/{diff.size}")
    print(f"RESULT max_abs_z={worst_z:.3g}")
    print(f"RESULT packed_wall_s={wall['packed']:.1f}")
    print(f"RESULT vmap_wall_s={wall['vmap']:.1f}")
    print(f"RESULT packed_over_vmap_speedup={wall['vmap'] / wall['packed']:.3g}")


if __name__ == "__main__":
    main()
