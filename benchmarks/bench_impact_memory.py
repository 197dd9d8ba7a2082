"""Peak memory of the impact observation for 2 um agglomerates (one 70 um carrier with
2020 API of 2 um, N = 1), and optionally of a short wall-impact run.

    python benchmarks/bench_impact_memory.py [--target wall|agglomerate] [--batch B]
        [--steps S]

Prints the process's peak resident memory (ru_maxrss) after building the batched DEM
states and after one observation call (``jaxdpi.scenarios.impact._observe_fn``), and
with ``--steps`` the wall time and peak after a ``run_impacts`` of that many steps. Run
it once per code version in a fresh process, e.g. with PYTHONPATH pointing at a checkout
of the former dense observation (whose ``_observe_fn`` takes x, v, active) and at this
one (which takes the batched state). The agglomerates are not formed: the API sit at
random insertion directions, touching the carrier (formation is not measured);
``--released`` pushes them 2 um out, flying radially outwards at 1 m/s.

Measured 2026-12-20 on the 2-core CPU host under load ~13 (other jobs), JAX 0.10.1 CPU,
``nice -n 10``, each in a fresh process; "before" = /work/main's dense observation,
"after" = the pair-list one; peak RSS after building the states -> after observing:

=====================================  ==================  ==================
case                                   before (dense)      after (pair lists)
=====================================  ==================  ==================
wall, 2021 particles, B = 1            582 -> 724 MiB      582 -> 584 MiB
pair, 4042 particles, B = 1            715 -> 1210 MiB     703 -> 703 MiB
pair, 4042, B = 1, --released          699 -> 1236 MiB,    705 -> 705 MiB,
  (all 4040 API escape candidates)     3.59 s per call     0.17 s per call
wall, 2021, B = 8, --released          895 -> 1659 MiB,    836 -> 836 MiB,
  (~half the API candidates)           4.58 s per call     0.15 s per call
wall, 2021, B = 1, --steps 1000        peak 817 MiB,       peak 715 MiB,
  (run_impacts ran 1500 steps)         DF 0.02723          DF 0.02723 (same)
=====================================  ==================  ==================

The dense observation costs 25-37 bytes x N^2 per member (measured above: ~0.5 GiB per
2 um pair member, so ~14 GiB for a 28-member sweep group); the pair-list one adds
nothing measurable. The timings are one-off under load, for their ratio only.
"""

from __future__ import annotations

import argparse
import dataclasses
import resource
import time

import numpy as np

MASS_FRACTION = 0.045  # 2020 API of 2 um per 70 um carrier (the paper's "around 2000")


def peak_mib() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--target", default="wall", choices=("wall", "agglomerate"))
    ap.add_argument("--batch", type=int, default=1)
    ap.add_argument("--steps", type=int, default=0, help="also run this many impact steps")
    ap.add_argument(
        "--released",
        action="store_true",
        help="observe every API pushed 2 um out and flying radially outwards at 1 m/s "
        "(all are escape candidates: the escape test's worst case)",
    )
    args = ap.parse_args(argv)

    import jax

    from jaxdpi.dem import broadcast_params
    from jaxdpi.scenarios import _batch
    from jaxdpi.scenarios import agglomerate as ag
    from jaxdpi.scenarios import impact as im

    n_api = ag.api_count(MASS_FRACTION, api_diameter=2e-6)
    spec = ag.AgglomerateSpec(api_diameter=2e-6, n_api=n_api)
    imp = im.ImpactSpec(target=args.target)
    rng = np.random.default_rng(0)
    api = [
        ag.insert_api(rng, spec.n_sim, spec.carrier_radius, spec.sim_api_radius, (2e-9, 20e-9))
        for _ in range(2)
    ]
    # touching the carrier (1 A overlap), as formed; or all released (--released)
    shell = spec.carrier_radius + spec.sim_api_radius + (2e-6 if args.released else -1e-10)
    api = [a / np.linalg.norm(a, axis=1, keepdims=True) * shell for a in api]
    if imp.target == "wall":
        members = [im.wall_impact_particles(spec, imp, api[0], 1.0)] * args.batch
    else:
        members = [im.pair_impact_particles(spec, imp, api[0], api[1], 1.0)] * args.batch
    if args.released:
        members = [_outwards(m, spec, im.carrier_indices(spec, imp)) for m in members]
    params = ag.formation_params()
    sim = im._impact_simulation(
        spec, imp.target, imp.skin, imp.dt, False, 2.0 if args.target == "agglomerate" else 1.0
    )
    states = _batch.init_batch(sim, members, broadcast_params(params, args.batch))
    jax.block_until_ready(states)
    n = members[0].x.shape[0]
    print(f"{args.target}: {n} particles per member, batch {args.batch}, jax {jax.__version__}")
    print(f"peak RSS after building the states: {peak_mib():.0f} MiB")
    observe = im._observe_fn(spec, imp)
    # the former dense observation lived in impact.py and took (x, v, active)
    dense = im._observe_fn.__module__ == "jaxdpi.scenarios.impact"
    t0 = time.perf_counter()
    p = states.particles
    out = observe(p.x, p.v, p.active) if dense else observe(states)
    jax.block_until_ready(out)
    first = time.perf_counter() - t0
    t0 = time.perf_counter()
    jax.block_until_ready(observe(p.x, p.v, p.active) if dense else observe(states))
    kind = "dense (x, v, active)" if dense else "pair lists (states)"
    print(
        f"observation [{kind}]: {first:.1f} s with compilation, "
        f"{time.perf_counter() - t0:.2f} s again; DF {np.asarray(out[0]).tolist()}, "
        f"escaped {int(np.asarray(out[5]).sum())}; peak RSS {peak_mib():.0f} MiB"
    )
    if args.steps:
        run = dataclasses.replace(
            imp, max_time=args.steps * imp.dt, check_every=args.steps * imp.dt / 2
        )
        t0 = time.perf_counter()
        r = im.run_impacts(spec, run, api[0][None], [1.0], params, api_b=api[1][None])
        print(
            f"run_impacts of {int(r.steps[0])} steps: {time.perf_counter() - t0:.1f} s "
            f"(with compilation), DF {r.df.tolist()}; peak RSS {peak_mib():.0f} MiB"
        )
    return 0


def _outwards(p, spec, carriers):
    """``p`` with every API flying radially away from its carrier at 1 m/s (in the lab
    frame, so that in a wall test the upper half move up: escape candidates)."""
    import equinox as eqx
    import jax.numpy as jnp

    x, v = np.asarray(p.x), np.array(p.v)
    for c in carriers:
        rows = slice(c + 1, c + 1 + spec.n_sim)
        u = x[rows] - x[c]
        v[rows] = u / np.linalg.norm(u, axis=1, keepdims=True)
    return eqx.tree_at(lambda q: q.v, p, jnp.asarray(v))


if __name__ == "__main__":
    raise SystemExit(main())
