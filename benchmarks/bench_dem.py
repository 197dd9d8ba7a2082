"""DEM throughput: jaxdpi against LAMMPS GRANULAR on the shared anchor workloads.

Workloads (shared/anchors/README.md), read from the same LAMMPS data files so both codes
run the identical particles, sizes, velocities, walls, time step and step count:

  (b) agglomerates: 100 carriers of 70 um + 130 API of 5 um each (13,100 spheres),
      each agglomerate moving rigidly at 0.5 m/s, box walls, gravity, dt = 1.5e-9 s.
      jaxdpi runs its full model: Hertz + history tangential + cdt rolling + Hamaker
      van der Waals (A = 1e-19 J, cutoff R*) for all pairs; LAMMPS runs JKR (its
      cohesion law differs; the cost per contact is comparable).
  (a) packing: 10,000 settled spheres of 70 um, six walls, gravity, dt = 2e-8 s, skin
      7 um; Hertz + history tangential + rolling + damping, no cohesion on both sides.

Throughput = particles x steps / wall time of the timed run, compile excluded (a warm-up
run compiles every kernel, list rebuilds included). Both codes pinned to one core.

    python benchmarks/bench_dem.py [--workloads b,a] [--nsteps 2000] [--core 0] [--repeats 3]
        [--pair-kernels auto]     # e.g. xla native: both timed in one run, same core

``--pair-kernels`` picks ``DEMConfig.pair_kernel`` (the JAX pair law 'xla', the fused C++
kernel 'native', or 'auto'); with several, each workload is timed with each in turn and
the RESULT names carry the kernel (``agglomerates_native_pps``, ...).

Ends with ``RESULT name=value`` lines.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import time
from pathlib import Path


def _parse(argv):
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument(
        "--workloads", default="b,a", help="comma list of b (agglomerates), a (packing)"
    )
    ap.add_argument(
        "--nsteps", type=int, default=2000, help="timed steps per run (LAMMPS default 2000)"
    )
    ap.add_argument(
        "--core", type=int, default=0, help="CPU core to pin both codes to (-1: no pinning)"
    )
    ap.add_argument("--repeats", type=int, default=3, help="timed repeats; the median is reported")
    ap.add_argument(
        "--no-lammps", action="store_true", help="skip LAMMPS even when lmp is available"
    )
    ap.add_argument("--anchors", default=None, help="folder with the LAMMPS anchor inputs")
    ap.add_argument(
        "--pair-kernels",
        nargs="+",
        default=["auto"],
        choices=("auto", "native", "xla"),
        help="DEMConfig.pair_kernel values to time (default: auto)",
    )
    return ap.parse_args(argv)


def load_system(workload, anchor_dir):
    """Particles, walls, config, dt and parameters of a workload, from its data file."""
    import numpy as np

    from jaxdpi.dem import DEMConfig, DEMParams, box_walls, make_particles
    from jaxdpi.io.lammps_data import read_lammps_data

    data = read_lammps_data(
        Path(anchor_dir) / ("b_agglom.data" if workload == "b" else "a_packed.data")
    )
    # LAMMPS type 1 = carrier (70 um), type 2 = API (5 um).
    species = np.where(data["types"] == 2, 1, 0)
    particles = make_particles(
        data["positions"],
        data["diameter"] / 2,
        data["density"],
        species=species,
        v=data["velocities"],
        omega=data["angular_velocities"],
    )
    box = data["box"]
    if workload == "b":
        # LAMMPS in.bench_b: walls at 0 and L (the data box), skin 0.5 um.
        walls = box_walls([0, 0, 0], [0.5e-3, 0.5e-3, 0.45e-3])
        config = DEMConfig(skin=0.5e-6, rolling_model="cdt")
        params = DEMParams.create(hamaker=1e-19, s_min=1e-9)
        dt, max_speed = 1.5e-9, 1.0
    else:
        walls = box_walls([0, 0, 0], [1.05e-3, 1.05e-3, 4.2e-3])
        config = DEMConfig(skin=7e-6, rolling_model="cdt", cohesion=False)
        params = DEMParams.create(hamaker=0.0)
        dt, max_speed = 2e-8, 0.5
    del box
    return particles, walls, config, params, dt, max_speed


def time_jaxdpi(workload, anchor_dir, nsteps, repeats, pair_kernel="auto"):
    import dataclasses

    import jax

    from jaxdpi.dem import Simulation

    particles, walls, config, params, dt, max_speed = load_system(workload, anchor_dir)
    config = dataclasses.replace(config, pair_kernel=pair_kernel)
    sim = Simulation(
        particles,
        params,
        walls=walls,
        config=config,
        dt=dt,
        max_speed=max_speed,
        overlap_tolerance=0.02,
    )
    t0 = time.perf_counter()
    state = sim.init_state()
    warm = sim.run(state, max(nsteps // 4, 50))  # compiles the chunk, a rebuild, the checks
    jax.block_until_ready(warm)
    setup = time.perf_counter() - t0
    times = []
    for _ in range(repeats):
        rebuilds = sim.rebuild_count
        t = time.perf_counter()
        out = sim.run(state, nsteps, chunk_steps=nsteps)
        jax.block_until_ready(out)
        times.append(time.perf_counter() - t)
    n = particles.x.shape[0]
    med = statistics.median(times)
    pairs = {pl.name: int(pl.count) for pl in out.pair_lists}
    return {
        "pps": n * nsteps / med,
        "all": [n * nsteps / t for t in times],
        "seconds": med,
        "setup_s": setup,
        "rebuilds_per_run": sim.rebuild_count - rebuilds,
        "pairs": pairs,
        "atoms": n,
    }


def main(argv=None) -> int:
    args = _parse(argv)
    if args.core >= 0 and hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {args.core})  # before XLA starts its threads
    import jax

    import jaxdpi  # noqa: F401  (x64)
    from jaxdpi.io.lammps_reference import find_anchor_dir, lammps_available, run_lammps

    anchor_dir = find_anchor_dir(args.anchors)
    print(
        f"device: {jax.devices()[0].device_kind} ({jax.default_backend()}), JAX {jax.__version__}, "
        f"{platform.processor() or platform.machine()}, pinned core: {args.core}"
    )
    use_lammps = not args.no_lammps and lammps_available()
    names = {"b": "agglomerates", "a": "packing"}
    results = []
    for w in [s.strip() for s in args.workloads.split(",") if s.strip()]:
        ours = None
        for kernel in args.pair_kernels:
            timed = time_jaxdpi(w, anchor_dir, args.nsteps, args.repeats, kernel)
            tag = "" if len(args.pair_kernels) == 1 else f"_{kernel}"
            print(
                f"({w}) {names[w]}: jaxdpi [pair_kernel {kernel}] {timed['pps']:.3e} particle-steps/s "
                f"(median of {args.repeats}, runs {[f'{v:.3e}' for v in timed['all']]}), "
                f"{timed['seconds']:.2f} s for {args.nsteps} steps, {timed['rebuilds_per_run']} list "
                f"rebuilds, pairs {timed['pairs']}, setup+compile {timed['setup_s']:.1f} s"
            )
            results.append((f"{names[w]}{tag}_pps", timed["pps"]))
            timed["kernel"] = kernel
            ours = timed if ours is None or timed["pps"] > ours["pps"] else ours
        if use_lammps:
            lmp = run_lammps(
                w,
                nsteps=args.nsteps,
                core=None if args.core < 0 else args.core,
                repeats=args.repeats,
                anchor_dir=anchor_dir,
            )
            ratio = ours["pps"] / lmp["particle_steps_per_s_median"]
            print(
                f"({w}) {names[w]}: LAMMPS {lmp['particle_steps_per_s_median']:.3e} particle-steps/s "
                f"({lmp.get('model', '')}, {lmp.get('lammps_version', '')}); jaxdpi [{ours['kernel']}] / LAMMPS = {ratio:.3f}"
            )
            results.append((f"{names[w]}_lammps_pps", lmp["particle_steps_per_s_median"]))
            results.append((f"{names[w]}_ratio_vs_lammps", ratio))
        else:
            print(f"({w}) LAMMPS not run (lmp with GRANULAR not found, or --no-lammps)")
    for name, value in results:
        print(f"RESULT {name}={value:.6g}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
