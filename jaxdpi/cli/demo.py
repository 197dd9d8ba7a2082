"""``jaxdpi demo``: one agglomerate hitting a wall (:func:`jaxdpi.scenarios.demo.run_demo`)."""

from __future__ import annotations

from jaxdpi.cli.args import nonnegative_float, nonnegative_int, positive_float, positive_int


def add_parser(subparsers):
    p = subparsers.add_parser(
        "demo",
        help="one agglomerate hitting a wall (a short DEM demonstration)",
        description="A 70 um carrier with N_API API of 5 um hits a wall at SPEED; prints the "
        "rebound and how many API detached (about 30 s).",
    )
    p.add_argument(
        "--n-api", type=positive_int, default=40, help="API particles on the carrier (default 40)"
    )
    p.add_argument(
        "--speed", type=positive_float, default=1.0, help="normal impact speed, m/s (default 1.0)"
    )
    p.add_argument(
        "--hamaker",
        type=nonnegative_float,
        default=1e-19,
        help="Hamaker constant, J (>= 0, default 1e-19)",
    )
    p.add_argument(
        "--seed", type=nonnegative_int, default=0, help="random seed of the API placement"
    )
    p.add_argument("--no-progress", action="store_true", help="hide the progress bar")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    return p


def main(args) -> int:
    from jaxdpi.scenarios.demo import run_demo

    run_demo(
        args.n_api,
        args.speed,
        args.hamaker,
        args.seed,
        progress=not (args.no_progress or args.quiet),
    )
    return 0
