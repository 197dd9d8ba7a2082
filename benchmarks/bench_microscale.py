"""Microscale impact throughput: one impact, and batched vs one-by-one.

Usage: ``python benchmarks/bench_microscale.py [--steps 4000] [--seeds 10] [--speeds 5]``

1. One agglomerate-wall impact (1 carrier + 130 API = 131 particles, N = 1, 90 deg,
   1 m/s, real stiffness, dt = 2 ns) run to jaxdpi's stopping rule: wall time (compile
   excluded: the layout is compiled by a first, discarded run) and steps/s.
2. ``seeds x speeds`` impacts for ``--steps`` steps (approach + contact): one batched
   call against the same runs one by one (``Simulation.run``), compile excluded (a first
   run of each is discarded); ``--repeats`` rounds, each timing every configuration and
   the one-by-one runs in turn, and the medians. The
   batch runs in each of ``--batch-layouts`` (``packed``: the members as one system,
   the default for members sharing their parameters; ``vmap``: vmap over members), in
   the order given, each with every ``--batch-threads`` value (``auto``: the batch in
   one part per usable core, on host threads; ``1``: one part); ``batch_speedup`` is
   the first layout's with the first threads value.
3. The authors' protocol (1 ms formation + 200 us approach + 300 us after contact =
   7.5e5 steps per impact) for a 50-run panel, *derived* from the measured batched
   throughput (labelled as such), next to the LIGGGHTS anchor (4-5 min on 2 cores).

Ends with ``RESULT name=value`` lines.
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import jax
import numpy as np

from jaxdpi.dem import broadcast_params
from jaxdpi.scenarios import _batch
from jaxdpi.scenarios.agglomerate import AgglomerateSpec, form_agglomerates, formation_params
from jaxdpi.scenarios.impact import (
    ImpactSpec,
    impact_simulation,
    run_impacts,
    wall_impact_particles,
)


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=4000)
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--speeds", type=int, default=5)
    ap.add_argument(
        "--chunk", type=int, default=ImpactSpec().chunk_steps, help="steps per compiled call"
    )
    ap.add_argument("--repeats", type=int, default=3, help="timed batched runs (median)")
    ap.add_argument(
        "--batch-threads",
        nargs="+",
        default=["auto", "1"],
        help="Simulation.batch_threads values to time for every layout (auto: one part "
        "per usable core; 1: the whole batch on one thread)",
    )
    ap.add_argument(
        "--batch-layouts",
        nargs="+",
        default=["packed", "vmap"],
        choices=["packed", "vmap"],
        help="batch layouts to time (the first gives batch_speedup)",
    )
    args = ap.parse_args(argv)
    print(
        f"device: {jax.devices()[0].platform} ({platform.processor() or platform.machine()}, {os.cpu_count()} cores)"
    )
    spec = AgglomerateSpec()
    imp = ImpactSpec()
    params = formation_params()
    t0 = time.perf_counter()
    formed = form_agglomerates(spec, range(args.seeds))
    print(
        f"formation of {args.seeds} agglomerates (batched, incl. compile): {time.perf_counter() - t0:.1f} s"
    )

    # 1. one impact to the stopping rule
    run_impacts(spec, imp, formed.api_positions[:1], [1.0])  # compile
    t0 = time.perf_counter()
    r = run_impacts(spec, imp, formed.api_positions[1:2], [1.0])
    one_s = time.perf_counter() - t0
    steps = int(r.steps[0])
    print(
        f"one impact: {steps} steps ({steps * imp.dt * 1e6:.0f} us) in {one_s:.2f} s, DF {r.df[0]:.3f}"
    )

    # 2. batched vs one by one, fixed steps
    speeds = np.linspace(1.0 / args.speeds, 1.0, args.speeds)
    members = [
        wall_impact_particles(spec, imp, formed.api_positions[k], v)
        for k in range(args.seeds)
        for v in speeds
    ]
    b = len(members)
    sim = impact_simulation(spec, imp)  # wall, the microscale default settings
    pb = broadcast_params(params, b)
    states = _batch.init_batch(sim, members, pb)
    configs = [(layout, t) for layout in args.batch_layouts for t in args.batch_threads]

    def batched_run(layout, threads):
        sim.batch_layout = layout
        sim.batch_threads = threads if threads == "auto" else int(threads)
        t0 = time.perf_counter()
        out = sim.run_batch(states, args.steps, pb, chunk_steps=args.chunk)
        jax.block_until_ready(out.particles.x)
        return time.perf_counter() - t0

    single = [_batch.unstack(states, k) for k in range(b)]

    def serial_run():
        t0 = time.perf_counter()
        for st in single:
            out = sim.run(st, args.steps, params, chunk_steps=args.chunk)
            jax.block_until_ready(out.particles.x)
        return time.perf_counter() - t0

    # a first, discarded run of each compiles everything it meets (the rebuilds' programs
    # too); then --repeats rounds, each timing every configuration and the one-by-one runs
    # in turn (this shared VM's speed drifts: interleaving keeps the ratios of one round),
    # and the medians
    for layout, threads in configs:
        batched_run(layout, threads)
    jax.block_until_ready(sim.run(single[0], 200, params).particles.x)
    rounds = {c: [] for c in configs}
    serial_times = []
    for _ in range(args.repeats):
        for c in configs:
            rounds[c].append(batched_run(*c))
        serial_times.append(serial_run())
    batched_s = {f"{lay}_threads_{t}": float(np.median(rounds[(lay, t)])) for lay, t in configs}
    serial_s = float(np.median(serial_times))
    n = members[0].x.shape[0]
    serial_rate = b * args.steps / serial_s
    for layout, secs in batched_s.items():
        print(
            f"{b} impacts x {args.steps} steps, batched ({layout}): {secs:.2f} s "
            f"({b * args.steps / secs:.0f} member-steps/s); speed-up {serial_s / secs:.2f}x "
            f"over one by one ({serial_s:.2f} s, {serial_rate:.0f} steps/s)"
        )
    first = f"{args.batch_layouts[0]}_threads_{args.batch_threads[0]}"
    batched_rate = b * args.steps / batched_s[first]
    literal_steps = 750_000
    derived = 50 * literal_steps / batched_rate
    print(
        f"derived: 50 impacts x {literal_steps} steps (authors' protocol) at the batched rate: {derived / 60:.1f} min "
        "(LIGGGHTS anchor: 4-5 min on 2 cores)"
    )
    print(f"RESULT impact_wall_s={one_s:.3f}")
    print(f"RESULT impact_steps={steps}")
    print(f"RESULT impact_steps_per_s={steps / one_s:.1f}")
    print(f"RESULT impact_particle_steps_per_s={n * steps / one_s:.4g}")
    for layout, secs in batched_s.items():
        print(f"RESULT batch_{layout}_member_steps_per_s={b * args.steps / secs:.1f}")
    print(f"RESULT batch_member_steps_per_s={batched_rate:.1f}")
    print(f"RESULT serial_steps_per_s={serial_rate:.1f}")
    print(f"RESULT batch_speedup={serial_s / batched_s[first]:.3f}")
    print(f"RESULT derived_literal_panel_min={derived / 60:.2f}")


if __name__ == "__main__":
    main()
