"""Gas-step throughput on the screen-haler grid, against jax-cfd's bare step.

Prints cell-updates per second and seconds per CFD step, compile time
excluded (each jitted function is run once before timing), for

* ``les``        our step (dynamic Germano–Lilly, C² refreshed every
                 ``dynamic_every`` steps, Brinkman penalisation, two
                 penalise/project passes, inlet/outlet BCs) on the
                 screen-haler grid;
* ``les_dyn1``   the same with the dynamic coefficient recomputed every step;
* ``smag``       the same with jax-cfd's Smagorinsky form;
* ``bare``       jax-cfd 0.2.1's own incompressible step
                 (``equations.semi_implicit_navier_stokes``: van Leer
                 advection, explicit diffusion, fast-diagonalisation
                 projection, forward Euler) on a grid of the same shape. jax-cfd
                 can only run this step with periodic boundaries (its
                 advection raises NotImplementedError for walls), so the bare
                 step is periodic — it uses FFTs where ours uses the dense
                 fast-diagonalisation transforms that walls and an outlet need.

Usage: ``python benchmarks/bench_gas.py [--spacing 2e-4] [--steps 8] [--repeats 3]``.
Ends with ``RESULT name=value`` lines.
"""

from __future__ import annotations

import argparse
import dataclasses
import platform
import statistics
import time

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

import jaxdpi  # noqa: F401  (x64)
from jaxdpi import cfd
from jaxdpi.cfd import _jaxcfd as jc


def _time(fn, state, repeats):
    state = fn(state)  # compile + first run, excluded
    jax.block_until_ready(state)
    samples = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        state = fn(state)
        jax.block_until_ready(state)
        samples.append(time.perf_counter() - t0)
    return statistics.median(samples)


def _ours(params, steps, repeats):
    state = cfd.init_state(params)
    state = eqx.tree_at(lambda s: s.t, state, jnp.asarray(0.2))  # plateau flow
    fn = jax.jit(lambda s: cfd.advance(params, s, steps))
    state = fn(state)  # develop some flow so the LES acts on a non-trivial field
    return _time(fn, state, repeats) / steps


def _bare(shape, spacing, steps, repeats):
    grid = jc.grids.Grid(shape, domain=tuple((0.0, n * spacing) for n in shape))
    bc = jc.boundaries.periodic_boundary_conditions(3)
    keys = jax.random.split(jax.random.PRNGKey(0), 3)
    v = tuple(
        jc.grids.GridVariable(jc.grids.GridArray(jax.random.normal(k, shape), off, grid), bc)
        for k, off in zip(keys, grid.cell_faces, strict=True)
    )
    step = jc.equations.semi_implicit_navier_stokes(
        density=1.2, viscosity=1.8e-5, dt=1e-6, grid=grid
    )
    fn = jax.jit(jc.funcutils.repeated(step, steps))
    return _time(fn, v, repeats) / steps


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--spacing", type=float, default=0.2e-3)
    ap.add_argument("--steps", type=int, default=8, help="steps per timed call")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument(
        "--skip-variants",
        action="store_true",
        help="time only the default LES step and the bare step",
    )
    args = ap.parse_args(argv)

    params = cfd.screen_haler(args.spacing, peak_flow_lpm=70.0)
    cfg = params.config
    cells = int(np.prod(cfg.shape))
    print(
        f"device: {jax.devices()[0].device_kind} ({jax.default_backend()}), "
        f"{platform.processor() or platform.machine()}, jax {jax.__version__}"
    )
    print(
        f"screen-haler grid {cfg.shape} = {cells} cells at h = {args.spacing * 1e3:.3g} mm, "
        f"dt = {float(params.dt):.3g} s, {args.steps} steps x {args.repeats} repeats"
    )
    results = {}
    runs = [("les", params)]
    if not args.skip_variants:
        runs += [
            (
                "les_dyn1",
                dataclasses.replace(params, config=dataclasses.replace(cfg, dynamic_every=1)),
            ),
            (
                "smag",
                dataclasses.replace(params, config=dataclasses.replace(cfg, model="smagorinsky")),
            ),
        ]
    for name, p in runs:
        s = _ours(p, args.steps, args.repeats)
        results[name] = s
        print(f"{name:9s} {s:.4g} s/step  {cells / s:.4g} cell-updates/s")
    s = _bare(cfg.shape, args.spacing, args.steps, args.repeats)
    results["bare"] = s
    print(f"{'bare':9s} {s:.4g} s/step  {cells / s:.4g} cell-updates/s  (jax-cfd, periodic)")
    print(f"RESULT les_s_per_step={results['les']:.6g}")
    print(f"RESULT les_cell_updates_per_s={cells / results['les']:.6g}")
    print(f"RESULT bare_s_per_step={results['bare']:.6g}")
    print(f"RESULT bare_cell_updates_per_s={cells / results['bare']:.6g}")
    for name in ("les_dyn1", "smag"):
        if name in results:
            print(f"RESULT {name}_over_bare_ratio={results[name] / results['bare']:.4g}")
    print(f"RESULT les_over_bare_ratio={results['les'] / results['bare']:.4g}")


if __name__ == "__main__":
    main()
