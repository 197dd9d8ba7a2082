"""Cost of the coupled inhaler's DEM block against the Verlet skin, from a flowing state.

Usage::

    jaxdpi inhaler --out RUN --end-time 4e-3      # any run with a checkpoint
    python benchmarks/bench_skin.py RUN [--skins 0.5e-6 2e-6 5e-6 10e-6] [--blocks 5]

It loads the run's last checkpoint (settings from its header, the pile from
``RUN/pile.npz``), rebuilds the DEM lists at each skin, and times one block of K DEM steps
(velocity Verlet with the in-loop rebuild check, the gas force held, as
``coupling.step._dem_block`` in held mode) ``--blocks`` times from the same state, counting
the rebuilds. A settled pile (``bench_inhaler.py``) never rebuilds; this measures the state
the run is really in. The skin changes no force
(``tests/test_list_regrowth.py::test_the_skin_changes_only_when_lists_are_rebuilt_not_the_trajectory``).

Prints per skin the list sizes, the median block time and µs per DEM step, the rebuilds per
block, and ends with ``RESULT us_per_dem_step_skin_<skin in um>um=...`` lines.
"""

from __future__ import annotations

import argparse
import time

import equinox as eqx
import jax
import numpy as np

import jaxdpi  # noqa: F401  (float64)
from jaxdpi.cli import inhaler as cli
from jaxdpi.dem import integrate
from jaxdpi.runner.dem import list_sizes


def block_with_rebuild_count(setup):
    """``coupled_state -> (dem_state, rebuilds)``: K held-drag DEM steps."""

    def run(state):
        def one(carry, _):
            dem, n = carry
            need = integrate.needs_rebuild(setup.dem_config, dem, setup.dt_dem)
            dem = integrate.rebuild_if_needed(setup.dem_config, setup.walls, dem, setup.dt_dem)
            dem, _ = integrate.verlet_step_forced(
                setup.dem, setup.dem_config, setup.walls, dem, setup.dt_dem, None
            )
            return (dem, n + need.astype(int)), None

        return jax.lax.scan(one, (state.dem, 0), None, length=setup.config.substeps)[0]

    return eqx.filter_jit(run)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("run", help="a `jaxdpi inhaler` output folder with a checkpoint")
    ap.add_argument("--skins", nargs="+", type=float, default=[0.5e-6, 2e-6, 5e-6, 10e-6])
    ap.add_argument("--blocks", type=int, default=5, help="timed blocks per skin (median)")
    args = ap.parse_args(argv)
    try:
        run = cli.load_saved_run(args.run)
    except FileNotFoundError as exc:
        ap.error(str(exc))
    cfg, setup, saved = run.cfg, run.setup, run.saved
    dem_params, gas, walls = run.dem_params, run.gas, run.walls
    loaded = run.state.coupled
    v = np.asarray(loaded.dem.particles.v)
    print(
        f"state at t = {1e3 * float(loaded.dem.time):.2f} ms, rms particle speed "
        f"{np.sqrt(np.mean(np.sum(v**2, -1))):.2f} m/s, K = {setup.config.substeps} DEM steps "
        f"of {float(setup.dt_dem):.3g} s"
        + ("" if "dem_skin" in saved.get("coupling", {}) else " (run predates dem_skin)"),
        flush=True,
    )
    results = {}
    for skin in args.skins:
        at_skin = {**cfg, "coupling": {**cfg["coupling"], "dem_skin": skin}}
        # Mid-flight particles may overlap more than a pile's: no overlap check here.
        su, fresh_sim = cli.coupled_start(
            at_skin, loaded.dem.particles, dem_params, gas, walls, overlap_tolerance=1.0
        )
        fresh = fresh_sim.init_state()
        # The held gas force rides along, as in the run.
        dem = eqx.tree_at(
            lambda q: (q.external_force, q.force),
            fresh,
            (loaded.dem.external_force, fresh.force + loaded.dem.external_force),
        )
        state = eqx.tree_at(lambda q: q.dem, loaded, dem)
        block = block_with_rebuild_count(su)
        jax.block_until_ready(block(state))  # compile
        times, rebuilds = [], []
        for _ in range(args.blocks):
            t0 = time.perf_counter()
            out, n = block(state)
            jax.block_until_ready(out)
            times.append(time.perf_counter() - t0)
            rebuilds.append(int(n))
        us = 1e6 * float(np.median(times)) / su.config.substeps
        results[skin] = us
        print(
            f"skin {skin * 1e6:5.1f} um: lists {list_sizes(dem)}; block median "
            f"{1e3 * np.median(times):.1f} ms = {us:.1f} us per DEM step; rebuilds per block "
            f"{rebuilds}; overflow {bool(out.overflow)}",
            flush=True,
        )
    for skin, us in results.items():
        print(f"RESULT us_per_dem_step_skin_{skin * 1e6:g}um={us:.4g}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
