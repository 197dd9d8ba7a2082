"""Gas-step throughput on the screen-haler grid, against jax-cfd's bare step.

Prints cell-updates per second and seconds per CFD step, compile time
excluded (each jitted function is run once before timing), for

* ``les``        our step (dynamic Germano–Lilly, C² refreshed every
                 ``dynamic_every`` steps, Brinkman penalisation, two
                 penalise/project passes, inlet/outlet BCs) on the
                 screen-haler grid;
* ``les_dyn1``   the same with the dynamic coefficient recomputed every step;
* ``smag``       the same with jax-cfd's Smagorinsky form;
* ``les_vanleer`` the same step with van Leer advection and forward Euler (the
                 screen-haler's default before issue 13 chose central + AB2);
* ``bare``       jax-cfd 0.2.1's own incompressible step
                 (``equations.semi_implicit_navier_stokes``: van Leer
                 advection, explicit diffusion, fast-diagonalisation
                 projection, forward Euler) on a grid of the same shape. jax-cfd
                 can only run this step with periodic boundaries (its
                 advection raises NotImplementedError for walls), so the bare
                 step is periodic — it uses FFTs where ours uses the dense
                 fast-diagonalisation transforms that walls and an outlet need.

Each figure is the minimum over ``--repeats`` timed calls of ``--steps`` steps
(the median is printed too), the cases interleaved round by round (the machine
may be shared).

Usage: ``python benchmarks/bench_gas.py [--spacing 2e-4] [--steps 8] [--repeats 3]``.
Ends with ``RESULT name=value`` lines.
"""

from __future__ import annotations

import argparse
import dataclasses
import platform
import time

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

import jaxdpi  # noqa: F401  (x64)
from jaxdpi import cfd
from jaxdpi.cfd import _jaxcfd as jc


def _ours(params, steps):
    """(jitted n-step function, warmed-up state) for our step on the plateau flow."""
    state = cfd.init_state(params)
    state = eqx.tree_at(lambda s: s.t, state, jnp.asarray(0.2))
    fn = jax.jit(lambda s: cfd.advance(params, s, steps))
    # compile, then develop some flow so the LES acts on a non-trivial field
    state = jax.block_until_ready(fn(fn(state)))
    return fn, state


def _bare(shape, spacing, steps):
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
    return fn, jax.block_until_ready(fn(v))


def _interleaved(cases, repeats):
    """Time every case once per round, ``repeats`` rounds; all samples per case [s].

    Interleaving spreads the load of other processes on a shared machine over
    all cases alike; the minimum is the least disturbed sample, the median the
    typical one.
    """
    samples = {name: [] for name in cases}
    for _ in range(repeats):
        for name, (fn, state) in cases.items():
            t0 = time.perf_counter()
            state = jax.block_until_ready(fn(state))
            samples[name].append(time.perf_counter() - t0)
            cases[name] = (fn, state)
    return samples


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
    if args.steps % cfg.dynamic_every:
        # every timed call must hold the same number of coefficient updates
        ap.error(f"--steps={args.steps} must be a multiple of dynamic_every={cfg.dynamic_every}")
    cells = int(np.prod(cfg.shape))
    print(
        f"device: {jax.devices()[0].device_kind} ({jax.default_backend()}), "
        f"{platform.processor() or platform.machine()}, jax {jax.__version__}"
    )
    print(
        f"screen-haler grid {cfg.shape} = {cells} cells at h = {args.spacing * 1e3:.3g} mm, "
        f"dt = {float(params.dt):.3g} s, {args.steps} steps x {args.repeats} repeats"
    )
    runs = [("les", params)]
    if not args.skip_variants:
        for name, change in (
            ("les_dyn1", {"dynamic_every": 1}),
            ("smag", {"model": "smagorinsky"}),
            ("les_vanleer", {"advection": "van_leer", "time_scheme": "euler"}),
        ):
            runs.append(
                (name, dataclasses.replace(params, config=dataclasses.replace(cfg, **change)))
            )
    cases = {name: _ours(p, args.steps) for name, p in runs}
    cases["bare"] = _bare(cfg.shape, args.spacing, args.steps)
    samples = {k: np.asarray(v) / args.steps for k, v in _interleaved(cases, args.repeats).items()}
    results = {k: float(v.min()) for k, v in samples.items()}
    medians = {k: float(np.median(v)) for k, v in samples.items()}
    for name, s in results.items():
        note = "  (jax-cfd, periodic)" if name == "bare" else ""
        print(
            f"{name:9s} min {s:.4g} s/step  {cells / s:.4g} cell-updates/s"
            f"  (median {medians[name]:.4g} s/step){note}"
        )
    print(f"RESULT les_s_per_step={results['les']:.6g}")
    print(f"RESULT les_cell_updates_per_s={cells / results['les']:.6g}")
    print(f"RESULT bare_s_per_step={results['bare']:.6g}")
    print(f"RESULT bare_cell_updates_per_s={cells / results['bare']:.6g}")
    for name in ("les_dyn1", "smag", "les_vanleer"):
        if name in results:
            print(f"RESULT {name}_over_bare_ratio={results[name] / results['bare']:.4g}")
    if "les_vanleer" in results:
        print(f"RESULT les_over_les_vanleer_ratio={results['les'] / results['les_vanleer']:.4g}")
    print(f"RESULT les_over_bare_ratio_median={medians['les'] / medians['bare']:.4g}")
    print(f"RESULT les_over_bare_ratio={results['les'] / results['bare']:.4g}")


if __name__ == "__main__":
    main()
