"""``jaxdpi microscale``: the paper's Fig. 4 microscale impact sweep from the command line."""

from __future__ import annotations

import argparse
import sys
import time


def add_parser(subparsers):
    p = subparsers.add_parser(
        "microscale",
        help="agglomerate-wall / agglomerate-agglomerate impact sweep (paper Fig. 4)",
        description=(
            "Form carrier-API agglomerates (1 x 70 um carrier + 130 x 5 um API, representative "
            "coarsening factors N), impact them on a wall or on each other at given normal "
            "speeds, and report the dispersion fraction DF and fine particle fraction FPF "
            "(mean +- std over seeds). Results go to OUT/results.h5 (resumable), figures to "
            "OUT/fig4_df.png. The default sweep (wall 90/45 deg, N = 1 and 10, 3 speeds, 3 "
            "seeds) takes about 10 min on a 2-core CPU; --quick about 1 min."
        ),
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="Configuration keys: see jaxdpi.scenarios.microscale (TOML sections "
        "[agglomerate] [sweep] [params] [impact] [formation] [output]).",
    )
    p.add_argument(
        "--config", metavar="FILE.toml", help="TOML configuration (overrides the defaults)"
    )
    p.add_argument(
        "--out",
        metavar="DIR",
        default="microscale_out",
        help="output folder (default: %(default)s)",
    )
    p.add_argument(
        "--quick", action="store_true", help="small sweep (1 test, N=13, 2 seeds, 2 speeds; ~1 min)"
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--no-plot", action="store_true", help="do not write the figure")
    p.set_defaults(func=main)
    return p


def main(args) -> int:
    from jaxdpi.scenarios import microscale as ms

    t0 = time.perf_counter()
    try:
        cfg = ms.load_config(args.config, quick=args.quick)
        summary = ms.run_sweep(
            cfg, args.out, progress=not args.no_progress, log=lambda m: print(m, file=sys.stderr)
        )
    except ValueError as exc:
        print(f"jaxdpi microscale: error: {exc}", file=sys.stderr)
        return 2
    print(ms.summary_table(summary))
    if not args.no_plot:
        from jaxdpi import plot
        from jaxdpi.io.hdf5_results import read_results

        path = plot.fig4(read_results(f"{args.out}/results.h5"), f"{args.out}/fig4_df.png")
        print(f"figure: {path}")
    print(f"results: {args.out}/results.h5  total {time.perf_counter() - t0:.1f} s")
    return 0
