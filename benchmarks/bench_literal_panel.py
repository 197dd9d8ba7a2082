"""One Fig. 4 panel with the authors' physical protocol, measured end to end.

Usage: ``python benchmarks/bench_literal_panel.py [--seeds 10] [--speeds 5]``

The LIGGGHTS anchor (issue 3): one agglomerate-wall impact (131 particles, real
stiffness, dt = 2 ns) = 1 ms formation + 200 us approach + 300 us after contact, 9-13 s
on one core; the 50-run panel (10 API configurations x 5 speeds) 4-5 min on 2 cores.
Here the same panel runs with the same physics and time step:

1. formation of the 10 configurations with the paper-literal insertion (API 1 nm-0.5 um
   from the carrier, no damping), batched, run until every API is attached and at rest
   (jaxdpi's attachment criterion; about 0.7 ms, i.e. shorter than the anchor's fixed
   1 ms). Each configuration is formed once and used at every speed, as in the paper
   (10 configurations per point);
2. the 50 impacts (wall 90 deg, normal speeds 0.2-1.0 m/s) in one batched call, started
   200 us before contact (the start distance follows from the speed) and run to 300 us
   after it (the stopping rule cannot end them earlier: ``min_after_contact`` = 300 us).

Wall times include compilation. Ends with ``RESULT name=value`` lines.

Measured 2026-12-13 (shared 2-core x86_64 CPU, JAX 0.10.1 CPU, load average 2-4):
formation 267.8 s (0.69 ms of landing), impacts 1049.9 s, panel 22.0 min
(``RESULT literal_panel_min=21.96``) against the anchor's 4-5 min: not beaten.
Measured 2026-12-22 (same VM, AMD EPYC, quiet; native pair and wall kernels, packed
batches): formation 59.1 s, impacts 260.7 s, panel 5.3 min (``literal_panel_min=5.33``),
7 % over the anchor's upper end; log ``benchmarks/results/bench_literal_panel_2026-12-22.log``.
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import jax
import numpy as np

from jaxdpi.scenarios.agglomerate import AgglomerateSpec, form_agglomerates
from jaxdpi.scenarios.impact import ImpactSpec, run_impacts


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--speeds", type=int, default=5)
    args = ap.parse_args(argv)
    print(
        f"device: {jax.devices()[0].platform} ({platform.processor() or platform.machine()}, "
        f"{os.cpu_count()} cores)",
        flush=True,
    )
    spec = AgglomerateSpec()
    t0 = time.perf_counter()
    formed = form_agglomerates(
        spec,
        list(range(args.seeds)),
        insert_gap=(1e-9, 0.5e-6),
        damping_rate=0.0,
        check_every=5000,
        max_landing_time=1.5e-3,
    )
    formation_s = time.perf_counter() - t0
    landing = int(np.max(formed.stats["landing_steps"]))
    print(
        f"formation of {args.seeds} agglomerates, literal insertion: {formation_s:.1f} s "
        f"({landing} landing steps = {landing * 2e-9 * 1e3:.2f} ms)",
        flush=True,
    )
    imp = ImpactSpec(approach_time=200e-6, min_after_contact=300e-6, max_time=500e-6)
    speeds = list(np.linspace(1.0 / args.speeds, 1.0, args.speeds))
    t0 = time.perf_counter()
    r = run_impacts(spec, imp, formed.api_positions, speeds)
    impacts_s = time.perf_counter() - t0
    steps = int(np.max(r.steps))
    df = np.asarray(r.df).reshape(args.seeds, len(speeds))
    print(
        f"{df.size} impacts x {steps} steps ({steps * imp.dt * 1e6:.0f} us) batched: {impacts_s:.1f} s",
        flush=True,
    )
    print(
        "DF mean +- std per speed: "
        + ", ".join(
            f"{v:.1f}: {df[:, i].mean():.3f} +- {df[:, i].std():.3f}" for i, v in enumerate(speeds)
        )
    )
    total = formation_s + impacts_s
    print(f"panel total: {total / 60:.1f} min (LIGGGHTS anchor: 4-5 min on 2 cores)")
    print(f"RESULT literal_formation_s={formation_s:.1f}")
    print(f"RESULT literal_impacts_s={impacts_s:.1f}")
    print(f"RESULT literal_panel_min={total / 60:.2f}")


if __name__ == "__main__":
    main()
