"""Where a DEM step's time goes: one wall impact, and B impacts packed into one system.

Usage::

    taskset -c 0 python benchmarks/profile_step.py [--members 50] [--steps 500] [--trace]

1. Times ``--steps`` velocity-Verlet steps (a ``fori_loop`` of
   :func:`jaxdpi.dem.integrate.verlet_step`, compile excluded, median of 3) for
   * one 131-particle wall impact (1 carrier + 130 API, N = 1, 1 m/s, the microscale
     default), and
   * ``--members`` such impacts (10 agglomerates x 5 speeds) packed into one system:
     particles concatenated, list indices offset by member, so no pair spans two members
     and one kernel serves all of them (the "packed batch" layout of issue 11).
   It prints microseconds per member-step for both and their ratio (what packing gains).
2. Counts the kernels of the compiled step (fusions, gathers, scatters, copies).
3. With ``--trace`` (needs ``pip install xprof``, not a jaxdpi dependency) it records a
   ``jax.profiler`` trace of the packed run and prints the time per kernel kind.

Ends with ``RESULT name=value`` lines. benchmarks/PROFILE_NOTES.md records what it gave.
"""

from __future__ import annotations

import argparse
import collections
import glob
import json
import re
import tempfile
import time

import jax
import jax.numpy as jnp
import numpy as np

from jaxdpi.dem import broadcast_params, integrate
from jaxdpi.dem.packed import pack
from jaxdpi.scenarios import _batch
from jaxdpi.scenarios.agglomerate import AgglomerateSpec, form_agglomerates, formation_params
from jaxdpi.scenarios.impact import ImpactSpec, impact_simulation, wall_impact_particles


def _median_time(f, arg, repeats=3):
    jax.block_until_ready(f(arg))
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(f(arg))
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def kernel_counts(compiled_text: str) -> dict:
    """Instructions of a few kinds in a compiled HLO module (fusions are kernels)."""
    ops = collections.Counter(re.findall(r"= \S+ (\w[\w-]*)\(", compiled_text))
    counts = {k: ops.get(k, 0) for k in ("fusion", "gather", "scatter", "copy")}
    # fused computations that evaluate a square root: how often the Hertz chain is redone
    bodies = re.split(r"\n(?=%fused_computation)", compiled_text)
    counts["fusions_with_sqrt"] = sum(
        1 for b in bodies if b.startswith("%fused_computation") and " sqrt(" in b.split("\n}")[0]
    )
    return counts


def trace_kernel_times(f, arg) -> dict:
    """Milliseconds per kernel kind (name without its numeric suffix) from a trace."""
    from xprof.convert import raw_to_tool_data

    with tempfile.TemporaryDirectory() as d:
        with jax.profiler.trace(d):
            jax.block_until_ready(f(arg))
        path = glob.glob(d + "/**/*.xplane.pb", recursive=True)[0]
        data, _ = raw_to_tool_data.xspace_to_tool_data([path], "trace_viewer", {})
    events = json.loads(data.decode() if isinstance(data, bytes) else data)["traceEvents"]
    kinds = collections.defaultdict(float)
    for e in events:
        name = e.get("name", "")
        if e.get("ph") == "X" and not name.startswith(("Threadpool", "Thunk", "$", "Pjit")):
            kinds[re.sub(r"\.\d+$", "", name)] += e.get("dur", 0.0) / 1e3
    return dict(sorted(kinds.items(), key=lambda kv: -kv[1]))


def main(argv=None):
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--members", type=int, default=50, help="impacts in the packed system")
    ap.add_argument("--steps", type=int, default=500, help="timed steps per call")
    ap.add_argument("--trace", action="store_true", help="per-kernel times (needs xprof)")
    args = ap.parse_args(argv)
    if args.members < 1 or args.steps < 1:
        ap.error("--members and --steps must be >= 1")
    if args.trace:
        try:
            import xprof  # noqa: F401
        except ImportError:
            ap.error("--trace needs the xprof package (pip install xprof)")

    spec, imp, params = AgglomerateSpec(), ImpactSpec(), formation_params()
    formed = form_agglomerates(spec, range(10))
    speeds = np.linspace(0.2, 1.0, 5)
    members = [
        wall_impact_particles(spec, imp, formed.api_positions[k % 10], speeds[(k // 10) % 5])
        for k in range(args.members)
    ]
    sim = impact_simulation(spec, imp)  # wall, the microscale default settings
    states = _batch.init_batch(sim, members, broadcast_params(params, args.members))
    n = members[0].x.shape[0]
    packed, _ = pack(states)  # the layout Simulation.run_batch uses for shared parameters
    single = _batch.unstack(states, 0)
    config, walls, dt, steps = sim.config, sim.walls, sim.dt, args.steps

    def rollout(state):
        return jax.lax.fori_loop(
            0, steps, lambda _, s: integrate.verlet_step(params, config, walls, s, dt), state
        )

    run = jax.jit(rollout)  # one program per shape: the single and the packed system
    t_single = _median_time(run, single) / steps
    t_packed = _median_time(run, packed) / steps / args.members
    sizes = [pl.capacity for pl in packed.pair_lists], [wl.capacity for wl in packed.wall_lists]
    print(f"device: {jax.devices()[0].platform}; particles per member {n}")
    print(f"packed system: {args.members * n} particles, pair slots {sizes[0]}, wall {sizes[1]}")
    print(f"one impact: {t_single * 1e6:.1f} us/step; packed: {t_packed * 1e6:.1f} us/member-step")
    # the packed layout must change nothing but summation order: compare with vmap
    batched = jax.jit(jax.vmap(rollout))(states).particles.x.reshape(-1, 3)
    dx = float(jnp.max(jnp.abs(run(packed).particles.x - batched)))
    print(f"packed vs vmapped batch after {steps} steps: max |dx| = {dx:.3g} m")
    counts = kernel_counts(run.lower(single).compile().as_text())
    print("kernels in the compiled step loop:", counts)
    if args.trace:
        print("packed run, ms per kernel kind over", steps, "steps:")
        for name, ms in list(trace_kernel_times(run, packed).items())[:25]:
            print(f"  {ms:9.2f}  {name}")
    print(f"RESULT single_us_per_step={t_single * 1e6:.4g}")
    print(f"RESULT packed_us_per_member_step={t_packed * 1e6:.4g}")
    print(f"RESULT packed_speedup={t_single / t_packed:.3g}")
    print(f"RESULT fusions_per_step={counts['fusion']}")
    print(f"RESULT packed_vs_vmap_max_dx_m={dx:.3g}")


if __name__ == "__main__":
    main()
