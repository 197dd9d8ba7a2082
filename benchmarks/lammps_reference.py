"""LAMMPS side of the DEM speed benchmark (GRANULAR package, Debian's ``lmp``): the
command line around :mod:`jaxdpi.io.lammps_reference`, whose docstring says how the
anchor inputs are run and how particle-steps/s is read from the LAMMPS log.

The runner and log parser are :mod:`jaxdpi.io.lammps_reference`::

    from jaxdpi.io.lammps_reference import lammps_available, run_lammps
    if lammps_available():
        r = run_lammps("b", nsteps=2000, model="jkr", core=0, repeats=3)
        r["particle_steps_per_s_median"]

Command line: ``python benchmarks/lammps_reference.py [--nsteps 2000] [--core 0]
[--repeats 3]`` runs (b) and (a) and prints ``RESULT lammps_b_pps=...`` and
``RESULT lammps_a_pps=...``.

Where the anchors live: ``anchor_dir`` argument, else ``$JAXDPI_LAMMPS_ANCHORS``,
else ``<repo>/../shared/anchors/lammps``, else ``/work/shared/anchors/lammps``.
"""

from __future__ import annotations

from jaxdpi.io.lammps_reference import (
    WORKLOADS,
    LammpsError,
    find_anchor_dir,
    lammps_available,
    parse_log,
    run_lammps,
)

__all__ = ["lammps_available", "run_lammps", "parse_log", "find_anchor_dir", "LammpsError"]


def _report(label: str, r: dict) -> None:
    bd = ", ".join(f"{k} {v:.1f}%" for k, v in r["breakdown"].items())
    print(
        f"{label}: {r['atoms']} atoms x {r['steps']} steps, LAMMPS {r['lammps_version']}, "
        f"{r['procs']} proc(s), core {r['core']}"
    )
    print(
        f"  particle-steps/s median {r['particle_steps_per_s_median']:.4g}  "
        f"(all: {', '.join(f'{x:.4g}' for x in r['all'])})"
    )
    print(
        f"  loop time median {r['loop_time_s']:.4g} s  "
        f"(all: {', '.join(f'{x:.4g}' for x in r['loop_times_s'])})"
    )
    print(f"  timing: {bd}")
    print(
        f"  neighbor list builds {r['neighbor_list_builds']}, dangerous {r['dangerous_builds']}, "
        f"ave neighs/atom {r['ave_neighs_per_atom']} (half list), "
        f"total neighbors {r['total_neighbors']}"
    )
    print(f"  command: {r['command']}")


def main(argv=None) -> int:
    import argparse

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nsteps", type=int, default=2000)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--core", type=int, default=0, help="CPU to pin to; -1 for no pinning")
    ap.add_argument("--model-b", default="jkr", choices=WORKLOADS["b"][2])
    ap.add_argument("--model-a", default="full", choices=WORKLOADS["a"][2])
    ap.add_argument("--anchor-dir", default=None)
    args = ap.parse_args(argv)
    if not lammps_available():
        print("LAMMPS (lmp with GRANULAR) not available")
        return 1
    core = None if args.core < 0 else args.core
    rb = run_lammps("b", args.nsteps, args.model_b, core, args.repeats, anchor_dir=args.anchor_dir)
    _report(f"(b) agglomerates, {args.model_b}", rb)
    ra = run_lammps("a", args.nsteps, args.model_a, core, args.repeats, anchor_dir=args.anchor_dir)
    _report(f"(a) dense packing, {args.model_a}", ra)
    print(f"RESULT lammps_b_pps={rb['particle_steps_per_s_median']:.6g}")
    print(f"RESULT lammps_a_pps={ra['particle_steps_per_s_median']:.6g}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
