"""Cost of the screen-haler's DEM walls per DEM step (host CPU times).

    python benchmarks/bench_walls.py [--carriers 20 --api 130 --factor 10 --steps 200 --repeats 31]

A pile-like set (carriers with representative API, :func:`jaxdpi.scenarios.pile.build_pile`
inserted into a fitted cone at x = 39 mm on the tube floor, not settled) is advanced
``--steps`` DEM steps (compiled ``lax.scan`` of list check + Verlet step, as in the
production loop) from the same state with

  (a) no walls,
  (b) ``ScreenHalerGeometry().dem_walls(fast=False)``: the edge search for every listed
      point at every step (the implementation before the edge was made conditional; the
      same code, kept behind the static flag),
  (c) ``ScreenHalerGeometry().dem_walls()``: the edge search only when some point needs
      it (the default),

and, as a check that the slow branch costs no more than before, (b) and (c) again with
the set's last particle parked half its radius clear of the convex edge (listed by
the tube wall, which then needs the edge search every step), and (d) the plain tube
walls of :func:`jaxdpi.scenarios.pile.tube_walls` (floor plane + cylinder) for scale.

The cases are timed interleaved, ``--repeats`` times each after a compiling warm-up;
RESULT lines give the median ms per DEM step (and the ratio to (a)). The final states
of (b) and (c) are compared (max |dx|, expected 0).
"""

from __future__ import annotations

import argparse
import time

import equinox as eqx
import jax
import numpy as np

jax.config.update("jax_enable_x64", True)

from jaxdpi.dem import DEMParams, Simulation  # noqa: E402
from jaxdpi.dem.integrate import rebuild_if_needed, verlet_step  # noqa: E402
from jaxdpi.dem.softening import soften  # noqa: E402
from jaxdpi.geometry import ScreenHalerGeometry  # noqa: E402
from jaxdpi.scenarios import pile as pl  # noqa: E402
from jaxdpi.scenarios.dose import DoseSpec  # noqa: E402


def _edge_probe(geom, radius, gap, t=0.7):
    """A centre ``gap`` clear of the convex edge at ellipse angle t, on the bisector of
    the tube's and the riser's inward normals."""
    r, length = geom.radius, geom.length
    c = np.array([length - r, 0.0, r])
    u, v = np.array([-1.0, 0.0, 1.0]) / np.sqrt(2.0), np.array([0.0, 1.0, 0.0])
    q = c + np.sqrt(2.0) * r * np.cos(t) * u + r * np.sin(t) * v
    n_tube = -np.array([0.0, q[1], q[2] - r]) / r
    n_riser = -np.array([q[0] - (length - r), q[1], 0.0]) / r
    b = (n_tube + n_riser) / np.linalg.norm(n_tube + n_riser)
    return q + (radius + gap) / (b @ n_tube) * b


def _stepper(sim, n_steps):
    walls, config, dt = sim.walls, sim.config, sim.dt

    @jax.jit
    def run(params, state):
        def body(s, _):
            s = rebuild_if_needed(config, walls, s, dt)
            return verlet_step(params, config, walls, s, dt), None

        return jax.lax.scan(body, state, None, length=n_steps)[0]

    return run


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--carriers", type=int, default=20)
    ap.add_argument("--api", type=int, default=130)
    ap.add_argument("--factor", type=int, default=10)
    ap.add_argument("--templates", type=int, default=2)
    ap.add_argument("--cone", choices=("fitted", "section6"), default="fitted")
    ap.add_argument("--young", type=float, default=1e7, help="softened modulus (Pa)")
    ap.add_argument("--steps", type=int, default=200)
    ap.add_argument("--repeats", type=int, default=31)
    a = ap.parse_args()

    geom = ScreenHalerGeometry()
    dose = DoseSpec(
        n_carriers=a.carriers, api_per_carrier=a.api, method="representative", factor=a.factor
    )
    cone = None
    if a.cone == "fitted":
        spec = pl.template_spec(dose)
        env = spec.carrier_radius + 2 * spec.sim_api_radius
        cone = pl.fitted_cone(dose.carrier_entities, env, 0.3)
    t0 = time.perf_counter()
    p = pl.build_pile(
        dose, cone=cone, walls=geom.dem_walls(), n_templates=a.templates, settle=False
    ).particles
    n = p.x.shape[0]
    x = np.asarray(p.x)
    print(
        f"{n} particles ({int(np.sum(np.asarray(p.species) == 0))} carriers; built in "
        f"{time.perf_counter() - t0:.1f} s), x in [{x[:, 0].min() * 1e3:.3f}, "
        f"{x[:, 0].max() * 1e3:.3f}] mm, z in [{x[:, 2].min() * 1e3:.3f}, "
        f"{x[:, 2].max() * 1e3:.3f}] mm",
        flush=True,
    )
    r_last = float(np.asarray(p.radius)[-1])
    probe = eqx.tree_at(
        lambda q: q.x,
        p,
        p.x.at[-1].set(_edge_probe(geom, r_last, 0.5 * r_last)),
    )
    params = DEMParams.create()
    if a.young < float(params.young[1]):
        params = soften(params, a.young)
    cases = {
        "no_walls": (p, ()),
        "screen_haler_before": (p, geom.dem_walls(fast=False)),
        "screen_haler_after": (p, geom.dem_walls()),
        "edge_probe_before": (probe, geom.dem_walls(fast=False)),
        "edge_probe_after": (probe, geom.dem_walls()),
        "plain_tube_walls": (p, pl.tube_walls()),
    }
    runs, finals = {}, {}
    for name, (particles, walls) in cases.items():
        sim = Simulation(particles, params, walls=walls, max_speed=0.1)
        state = sim.init_state()
        counts = [(int(wl.count), wl.capacity) for wl in state.wall_lists]
        run = _stepper(sim, a.steps)
        finals[name] = jax.block_until_ready(run(sim.params, state))  # compile
        runs[name] = (run, sim.params, state)
        print(f"{name}: dt {sim.dt:.3g} s, wall lists (count, capacity) {counts}", flush=True)
    times = {name: [] for name in cases}
    for _ in range(a.repeats):
        for name, (run, prm, state) in runs.items():
            t0 = time.perf_counter()
            jax.block_until_ready(run(prm, state))
            times[name].append((time.perf_counter() - t0) / a.steps)
    med = {name: float(np.median(v)) for name, v in times.items()}
    for name in cases:
        print(
            f"RESULT {name}: {med[name] * 1e3:.4f} ms/step (median of {a.repeats} x "
            f"{a.steps} steps, N={n}; min {min(times[name]) * 1e3:.4f}) = "
            f"{med[name] / med['no_walls']:.2f} x no walls"
        )
    wall_b = med["screen_haler_before"] - med["no_walls"]
    wall_a = med["screen_haler_after"] - med["no_walls"]
    print(
        f"RESULT pile speedup before/after: {med['screen_haler_before'] / med['screen_haler_after']:.2f} "
        f"x per step; wall cost per step {wall_b * 1e3:.4f} -> {wall_a * 1e3:.4f} ms"
    )
    # The three walls' distance() alone, on the whole set (as a list rebuild sees it).
    evals = {}
    for tag, fast in (("before", False), ("after", True)):
        walls = geom.dem_walls(fast=fast)

        @jax.jit
        def dist(x, walls=walls):
            def body(c, _):
                out = [w.distance(x + c * 1e-15) for w in walls]
                s = sum(
                    jax.numpy.sum(jax.numpy.where(jax.numpy.isfinite(d), d, 0.0)) for d, _ in out
                )
                return c + 1e-30 * s + 1.0, None

            return jax.lax.scan(body, 0.0, None, length=100)[0]

        jax.block_until_ready(dist(p.x))
        evals[tag] = dist
    et = {k: [] for k in evals}
    for _ in range(a.repeats):
        for k, f in evals.items():
            t0 = time.perf_counter()
            jax.block_until_ready(f(p.x))
            et[k].append((time.perf_counter() - t0) / 100)
    for k in evals:
        print(
            f"RESULT distance_only_{k}: {np.median(et[k]) * 1e6:.2f} us per call of the 3 walls on {n} points"
        )
    for tag in ("screen_haler", "edge_probe"):
        b, c = (finals[f"{tag}_{k}"].particles for k in ("before", "after"))
        dx = max(
            float(np.max(np.abs(np.asarray(b.x) - np.asarray(c.x)))),
            float(np.max(np.abs(np.asarray(b.v) - np.asarray(c.v)))),
        )
        print(f"RESULT {tag} max |x, v before - after| after {a.steps} steps: {dx:.3g}")


if __name__ == "__main__":
    main()
