"""``jaxdpi microscale``: the paper's Fig. 4 microscale impact sweep from the command line.

The configuration (TOML) is checked against :func:`schema` before the output folder is
created; ``--print-config`` prints the full default with units and ranges, and
``examples/microscale.toml`` is a small sweep to start from.
"""

from __future__ import annotations

import argparse
import dataclasses
import inspect
import sys
import time

from jaxdpi.cli.config import Key, Schema
from jaxdpi.dem.forces import TANGENTIAL_CAPS


def _section(defaults: dict, spec: dict) -> dict[str, Key]:
    """Keys from ``spec`` = {name: (type, unit, help, bounds)} with ``defaults[name]``."""
    return {
        name: Key(defaults.get(name), t, unit, text, **bounds)
        for name, (t, unit, text, bounds) in spec.items()
    }


def schema() -> Schema:
    """The microscale configuration schema (defaults from the code that uses them)."""
    from jaxdpi.dem import DEMParams
    from jaxdpi.scenarios.agglomerate import AgglomerateSpec, form_agglomerates
    from jaxdpi.scenarios.impact import ImpactSpec
    from jaxdpi.scenarios.microscale import TEST_TYPES

    agg = {f.name: f.default for f in dataclasses.fields(AgglomerateSpec)}
    imp = {f.name: f.default for f in dataclasses.fields(ImpactSpec)}
    par = {k: p.default for k, p in inspect.signature(DEMParams.create).parameters.items()}
    par["gravity"] = list(par["gravity"])
    form = {k: p.default for k, p in inspect.signature(form_agglomerates).parameters.items()}
    form["insert_gap"] = list(form["insert_gap"])
    pos, nonneg = {"gt": 0}, {"ge": 0}
    num_or_pair = float | list[float]
    return {
        "agglomerate": _section(
            agg,
            {
                "carrier_diameter": (float, "m", "carrier primary diameter", pos),
                "api_diameter": (float, "m", "API primary diameter", pos),
                "n_api": (int, "", "API primaries per carrier", {"ge": 1}),
                "density_carrier": (float, "kg/m^3", "carrier density", pos),
                "density_api": (float, "kg/m^3", "API density", pos),
                "method": (
                    str,
                    "",
                    "representative: n_api/N API of weight N; parcel: Discrete Parcel Method",
                    {"choices": ("representative", "parcel")},
                ),
            },
        ),
        "sweep": _section(
            {},
            {
                "tests": (
                    list[str],
                    "",
                    "impact test types",
                    {"choices": tuple(TEST_TYPES)},
                ),
                "factors": (list[int], "", "coarsening factors N (each divides n_api)", {"ge": 1}),
                "speeds": (list[float], "m/s", "normal impact speeds", pos),
                "seeds": (int | list[int], "", "number of seeds, or the seeds", nonneg),
            },
        ),
        "params": _section(
            par,
            {
                "young": (num_or_pair, "Pa", "Young's modulus (or [carrier, API])", pos),
                "poisson": (
                    num_or_pair,
                    "",
                    "Poisson ratio (or [carrier, API])",
                    {"gt": -1, "lt": 0.5},
                ),
                "young_wall": (float | None, "Pa", "wall Young's modulus (default: carrier)", pos),
                "poisson_wall": (
                    float | None,
                    "",
                    "wall Poisson ratio (default: carrier)",
                    {"gt": -1, "lt": 0.5},
                ),
                "restitution": (float, "", "coefficient of restitution", {"gt": 0, "le": 1}),
                "restitution_wall": (
                    float | None,
                    "",
                    "particle-wall restitution (default: restitution)",
                    {"gt": 0, "le": 1},
                ),
                "mu_s": (float, "", "sliding friction coefficient", nonneg),
                "mu_s_wall": (float | None, "", "wall sliding friction (default: mu_s)", nonneg),
                "mu_r": (float, "", "rolling friction coefficient", nonneg),
                "mu_r_wall": (float | None, "", "wall rolling friction (default: mu_r)", nonneg),
                "hamaker": (float, "J", "Hamaker constant", nonneg),
                "hamaker_wall": (
                    float | None,
                    "J",
                    "wall Hamaker constant (default: hamaker)",
                    nonneg,
                ),
                "s_min": (float, "m", "minimum separation of the van der Waals law", pos),
                "gravity": (
                    tuple[float, float, float],
                    "m/s^2",
                    "gravity (removed for formation and impacts)",
                    {},
                ),
            },
        ),
        "impact": _section(
            imp,
            {
                "approach_time": (float, "s", "start to nominal first contact", pos),
                "check_every": (float, "s", "time between stopping-rule checks", pos),
                "settle_checks": (
                    int,
                    "",
                    "consecutive checks the settled criteria hold",
                    {"ge": 1},
                ),
                "min_after_contact": (float, "s", "shortest run after the contact", nonneg),
                "max_time": (float, "s", "longest run", pos),
                "dt": (float, "s", "time step", pos),
                "skin": (float, "m", "Verlet skin", pos),
                "wall_cohesion": (bool, "", "particle-wall van der Waals (paper: off)", {}),
                "link_gap": (float, "m", "cluster contact criterion", nonneg),
                "cutoff": (float, "m", "FPF cut-off diameter", pos),
                "escape_gap": (float, "m", "freeze lone receding API beyond this (0: off)", nonneg),
                "settle_on_fpf": (bool, "", "also require a steady FPF to stop", {}),
                "rolling_model": (
                    str,
                    "",
                    "rolling friction model",
                    {"choices": ("cdt", "epsd2", "none")},
                ),
                "tangential_cap": (
                    str,
                    "",
                    "Coulomb cap: 'liggghts' spring-only at mu|F_n| (authors), 'total' spring+dashpot",
                    {"choices": TANGENTIAL_CAPS},
                ),
                "scale_rolling": (bool, "", "scale rolling resistance with the weight", {}),
                "api_api": (bool, "", "API-API interactions on", {}),
                "chunk_steps": (int, "", "steps per compiled call between host checks", {"ge": 1}),
            },
        ),
        "formation": _section(
            form,
            {
                "insert_gap": (tuple[float, float], "m", "API insertion gap range [lo, hi]", pos),
                "dt": (float, "s", "formation time step", pos),
                "damping_rate": (float, "1/s", "settling damping (0: none)", nonneg),
                "damping_time": (float, "s", "settling duration per round", nonneg),
                "check_every": (int, "", "steps between attachment checks", {"ge": 1}),
                "max_landing_time": (float, "s", "give up if API are still loose", pos),
                "ke_tolerance": (float, "", "kinetic energy / separation work to stop", pos),
                "max_settle_rounds": (int, "", "settling rounds at most", {"ge": 1}),
            },
        ),
        "output": _section(
            {"frames": False},
            {"frames": (bool, "", "store final particle frames + XDMF sidecars", {})},
        ),
    }


def add_parser(subparsers):
    p = subparsers.add_parser(
        "microscale",
        help="agglomerate-wall / agglomerate-agglomerate impact sweep (paper Fig. 4)",
        description=(
            "Form carrier-API agglomerates (1 x 70 um carrier + 130 x 5 um API, representative "
            "coarsening factors N), impact them on a wall or on each other at given normal "
            "speeds, and report the dispersion fraction DF and fine particle fraction FPF "
            "(mean +- std over seeds). Results go to OUT/results.h5, figures to "
            "OUT/fig4_df.png. Rerunning the same command resumes: finished points are "
            "skipped, an interrupted one continues from its last checkpoint "
            "(OUT/checkpoints/). The default sweep (wall 90/45 deg, N = 1 and 10, 3 speeds, 3 "
            "seeds) takes about 5 min on a 2-core CPU; --quick about 1-2 min."
        ),
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="Configuration: sections [agglomerate] [sweep] [params] [impact] [formation] "
        "[output]; `jaxdpi microscale --print-config` prints every key with its unit and "
        "range, examples/microscale.toml is a small sweep.",
    )
    p.add_argument(
        "--config", metavar="FILE.toml", help="TOML configuration (overrides the defaults)"
    )
    p.add_argument(
        "--print-config",
        action="store_true",
        help="print the full configuration (defaults, or --config/--quick resolved) and exit",
    )
    p.add_argument(
        "--out",
        metavar="DIR",
        default="microscale_out",
        help="output folder (default: %(default)s)",
    )
    p.add_argument(
        "--quick",
        action="store_true",
        help="small sweep (1 test, N=13, 2 seeds, 2 speeds; ~1-2 min)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--quiet", action="store_true", help="no progress bar or log lines")
    p.add_argument("--no-plot", action="store_true", help="do not write the figure")
    p.set_defaults(_rerun_resumes=True)  # no --resume: the same command resumes (Ctrl-C hint)
    return p


def resolve_config(path=None, quick=False) -> dict:
    """The checked, complete configuration: schema defaults, the built-in (or quick)
    sweep, then the TOML file. Raises ConfigError naming the key."""
    from jaxdpi.cli import config
    from jaxdpi.scenarios import microscale as ms

    return config.load(path, schema(), base=ms.QUICK if quick else ms.DEFAULT)


def main(args) -> int:
    from jaxdpi.cli import config
    from jaxdpi.scenarios import microscale as ms

    t0 = time.perf_counter()
    cfg = resolve_config(args.config, quick=args.quick)  # before anything is written
    if args.print_config:
        title = "jaxdpi microscale configuration (TOML). Every key is optional."
        sys.stdout.write(config.to_toml(cfg, schema(), title=title))
        return 0
    quiet = args.quiet
    log = (lambda m: None) if quiet else (lambda m: print(m, file=sys.stderr))
    summary = ms.run_sweep(cfg, args.out, progress=not (args.no_progress or quiet), log=log)
    print(ms.summary_table(summary))
    if not args.no_plot:
        from jaxdpi import plot
        from jaxdpi.io.hdf5_results import read_results

        path = plot.fig4(read_results(f"{args.out}/results.h5"), f"{args.out}/fig4_df.png")
        print(f"figure: {path}")
    print(f"results: {args.out}/results.h5  total {time.perf_counter() - t0:.1f} s")
    return 0
