"""Cost of one in-loop neighbour-list rebuild, from a `jaxdpi inhaler` run's checkpoint.

Usage::

    python benchmarks/bench_list_build.py RUN [RUN ...] [--repeats 15]

For each run it loads the last checkpoint (``cli.load_saved_run``), sizes fresh pair lists
to what the particles need now (as a run's start or ``shrunk_to_need`` would), and times

* every pair list's build in one compiled program, as the coupled loop's in-loop rebuild
  runs it (``integrate.rebuild_lists`` without the walls), and
* each list's host-side staged build (``build_staged``),

``--repeats`` times each, alternating, and prints the medians with each list's query
count, candidates read per query, candidates in all and listed pairs. A flying dose
rebuilds its lists every ~30 DEM steps (``benchmarks/INHALER_BENCH.md``), so this is
most of a full run's DEM cost once the pile breaks up.

``--save F.npz`` writes every list's (i, j) so that two versions of the code can be
checked to list the same pairs (``--compare F.npz``).

Ends with ``RESULT list_rebuild_ms_<run folder name>=...`` lines (the compiled build).
"""

from __future__ import annotations

import argparse
import os
import time

import jax
import numpy as np

import jaxdpi  # noqa: F401  (float64)
from jaxdpi.cli import inhaler as cli
from jaxdpi.dem.neighbors.cells import candidates_per_query
from jaxdpi.dem.neighbors.pairs import build, build_staged


def fresh_lists(run_dir):
    """(label, pair lists sized to the need, particles) of a run's last checkpoint."""
    run = cli.load_saved_run(run_dir)
    particles = run.state.coupled.dem.particles
    _, sim = cli.coupled_start(
        run.cfg, particles, run.dem_params, run.gas, run.walls, overlap_tolerance=1.0
    )
    state = sim.init_state()
    t_ms = 1e3 * float(run.state.coupled.dem.time)
    return f"{os.path.basename(os.path.normpath(run_dir))} at {t_ms:.2f} ms", state.pair_lists, particles


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("runs", nargs="+", help="`jaxdpi inhaler` output folders with a checkpoint")
    ap.add_argument("--repeats", type=int, default=15, help="timed builds per variant (median)")
    ap.add_argument("--save", help="write every list's (i, j) to this .npz")
    ap.add_argument("--compare", help="check every list's (i, j) against this .npz")
    args = ap.parse_args(argv)
    if args.repeats < 1:
        ap.error(f"--repeats must be >= 1, got {args.repeats}")
    all_lists = jax.jit(lambda lists, p: tuple(build(pl, p) for pl in lists))
    saved, results = {}, {}
    reference = dict(np.load(args.compare)) if args.compare else None
    for run_dir in args.runs:
        try:
            label, lists, particles = fresh_lists(run_dir)
        except FileNotFoundError as exc:
            ap.error(str(exc))
        built = jax.block_until_ready(all_lists(lists, particles))  # compile
        for pl in lists:
            jax.block_until_ready(build_staged(pl, particles))
        fused, staged = [], {k: [] for k in range(len(lists))}
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            jax.block_until_ready(all_lists(lists, particles))
            fused.append(time.perf_counter() - t0)
            for k, pl in enumerate(lists):
                t0 = time.perf_counter()
                jax.block_until_ready(build_staged(pl, particles))
                staged[k].append(time.perf_counter() - t0)
        name = os.path.basename(os.path.normpath(run_dir))
        print(f"{label}: {particles.x.shape[0]} particles")
        for k, (pl, new) in enumerate(zip(lists, built)):
            per_q = candidates_per_query(pl)
            print(
                f"  list {pl.name:>4}: {pl.query.shape[0]:5d} queries x {per_q:4d} candidates = "
                f"{pl.query.shape[0] * per_q:8d}, {int(new.count):6d} pairs listed "
                f"(capacity {pl.capacity}); staged build {1e3 * np.median(staged[k]):7.2f} ms"
            )
            key = f"{name}/{pl.name}"
            saved[key + "/i"], saved[key + "/j"] = np.asarray(new.i), np.asarray(new.j)
            if reference is not None:
                same = all(
                    np.array_equal(saved[key + s], reference[key + s]) for s in ("/i", "/j")
                )
                print(f"    same (i, j) as {args.compare}: {same}")
        results[name] = 1e3 * float(np.median(fused))
        print(f"  all pair lists, one compiled build: median {results[name]:.2f} ms")
    if args.save:
        np.savez(args.save, **saved)
    for name, ms in results.items():
        print(f"RESULT list_rebuild_ms_{name}={ms:.4g}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
