"""``jaxdpi sweep``: batched parameter sweeps (Hamaker constant, API size and density,
s_min, impact speed, N, seed) on the microscale impact problem.

The configuration (TOML) is checked against :func:`schema` before the output folder is
created; ``--print-config`` prints every key with its unit and range;
``examples/sweep_hamaker.toml`` and ``examples/sweep_table6.toml`` are sweeps to start
from. Results go to OUT/sweep.h5 (:mod:`jaxdpi.io.sweep_results`, written after every
group), the seed-averaged table to OUT/summary.txt and stdout, and one figure per pair
of swept axes to OUT/sweep_<a>_by_<b>.png (DF and FPF against axis a, one line per
value of b).

Resume: rerun the same command. Finished groups are skipped; the group that was running
continues from its checkpoint (OUT/checkpoints/group_<k>.json, written after every
stopping-rule check; inhaler points: OUT/points/<name>/checkpoint.json), bit for bit,
and the checkpoint is removed once the group is in sweep.h5. Ctrl-C exits with status
130 and one line naming the group and its last checkpoint.
"""

from __future__ import annotations

import argparse
import sys
import time

from jaxdpi.cli.config import Key, Schema

# The built-in sweep: a Hamaker scan of coarse (N = 13, 10 simulated API) wall impacts;
# about 2-4 min on a 2-core CPU.
DEFAULT = {
    "sweep": {"problem": "microscale", "test": "wall_90", "factor": 13},
    "grid": {"hamaker": [1e-20, 3e-20, 1e-19, 3e-19], "speed": [0.5, 1.0], "seed": [0, 1]},
    "impact": {"min_after_contact": 60e-6, "max_time": 150e-6},
}


def schema(problem: str = "microscale") -> Schema:
    """The sweep schema: [sweep], [grid], [list], [output] and the problem's own sections
    (its base configuration): microscale [agglomerate], [params], [impact], [formation];
    inhaler [dose], [params], [gas], [coupling], [run] (as `jaxdpi inhaler`)."""
    from jaxdpi.cli import inhaler, microscale
    from jaxdpi.scenarios.microscale import TEST_TYPES
    from jaxdpi.sweep import AXES, PROBLEMS

    if problem == "inhaler":
        base = inhaler.schema()
        sections = ("dose", "params", "gas", "coupling", "run")
        names = PROBLEMS["inhaler"].axes
    else:
        base = microscale.schema()
        sections = ("agglomerate", "params", "impact", "formation")
        names = PROBLEMS["microscale"].axes
    axis_keys = {}
    for name, axis in AXES.items():
        if name not in names:
            continue
        t = list[int] if axis.integer else list[float]
        bounds = {"gt": 0} if not axis.integer else ({"ge": 1} if name == "factor" else {"ge": 0})
        axis_keys[name] = Key(None, t | None, axis.unit, axis.help, **bounds)
    rows = dict(axis_keys)
    rows["label"] = Key(None, list[str] | None, "", "a name per row (e.g. Table 6 group)")
    return {
        "sweep": {
            "problem": Key(
                "microscale", str, "", "the problem swept", choices=tuple(sorted(PROBLEMS))
            ),
            "test": Key(
                "wall_90", str, "", "microscale impact test type", choices=tuple(TEST_TYPES)
            ),
            "speed": Key(1.0, float, "m/s", "base normal impact speed", gt=0),
            "factor": Key(1, int, "", "base coarsening factor N", ge=1),
            "seed": Key(0, int, "", "base formation seed", ge=0),
            "time_step": Key(
                "fixed",
                str,
                "",
                "fixed: impact.dt everywhere; recommended: per layout the smaller of impact.dt "
                "and t_c/20 of its stiffest contact",
                choices=("fixed", "recommended"),
            ),
            "mass_fraction": Key(
                None,
                float | None,
                "",
                "API count per carrier from this API mass fraction (paper Table 6: 0.045); "
                "unset: agglomerate.n_api",
                gt=0,
                lt=1,
            ),
            "representatives": Key(
                None,
                int | None,
                "",
                "simulated API per carrier (N = API count / this; instead of a factor axis)",
                ge=1,
            ),
        },
        "grid": axis_keys,
        "list": rows,
        **{name: base[name] for name in sections},
        "output": {"figures": Key(True, bool, "", "write one figure per pair of swept axes")},
    }


def add_parser(subparsers):
    from jaxdpi.cli.args import add_config_options

    p = subparsers.add_parser(
        "sweep",
        help="batched parameter sweep (Hamaker, API size/density, s_min, speed, N, seed)",
        description=(
            "Run a grid or list of parameter points of the microscale impact problem. Points "
            "that share array shapes run as one compiled batched call, sharded over every "
            "local device; results go to OUT/sweep.h5 (rerun the same command to resume: "
            "finished groups are skipped, the interrupted one continues from its checkpoint "
            "in OUT/checkpoints/), a "
            "seed-averaged table to OUT/summary.txt and figures to OUT/sweep_*.png. The "
            "built-in sweep (4 Hamaker constants x 2 speeds x 2 seeds, N = 13) takes a few "
            "minutes on a 2-core CPU."
        ),
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="Configuration: sections [sweep] [grid] [list] [agglomerate] [params] [impact] "
        "[formation] [output]; `jaxdpi sweep --print-config` prints every key with its unit "
        "and range. Multi-process: see the README (jax.distributed).",
    )
    add_config_options(p, "sweep_out", "TOML sweep (overrides the built-in)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--quiet", action="store_true", help="no progress bar or log lines")
    p.add_argument("--no-plot", action="store_true", help="do not write figures")
    p.add_argument(
        "--jobs",
        type=int,
        default=1,
        help="inhaler sweeps: points run at once, as separate processes (default 1; each "
        "keeps about one core busy)",
    )
    p.add_argument(
        "--accept-added-keys",
        action="store_true",
        help="resume an OUT/sweep.h5 whose configuration lacks only options added to jaxdpi "
        "since it was written (at their defaults; recorded in the file)",
    )
    p.set_defaults(_rerun_resumes=True)  # no --resume: the same command resumes (Ctrl-C hint)
    return p


def resolve_config(path=None) -> dict:
    """Schema defaults, the built-in sweep, then the TOML file (ConfigError names the key).

    A [grid] or [list] in the file replaces the built-in one (a sweep's axes are one
    thing, not a merge of two)."""
    from jaxdpi.cli import config

    user = {} if path is None else config.read_toml(path)
    problem = problem_of(user)
    base = {k: dict(v) for k, v in DEFAULT.items()} if problem == "microscale" else {}
    if "grid" in user or "list" in user:
        base.pop("grid", None)
    source = str(path) if path else "defaults"
    cfg = config.resolve(user, schema(problem), base, source=source)
    for section, keys in schema(problem).items():  # unset keys explicit (TOML has no null)
        for k in keys:
            cfg[section].setdefault(k, None)
    return cfg


def problem_of(user: dict) -> str:
    """The problem a user's tables name (default microscale), checked."""
    from jaxdpi.cli.config import ConfigError
    from jaxdpi.sweep import PROBLEMS

    problem = user.get("sweep", {}).get("problem", "microscale")
    if problem not in PROBLEMS:
        raise ConfigError(
            f"[sweep] problem: must be one of {', '.join(repr(p) for p in sorted(PROBLEMS))}, "
            f"got {problem!r}"
        )
    return problem


def open_store(cfg: dict, plan, out, accept_added_keys: bool = False):
    """The results file ``out/sweep.h5`` of the sweep ``cfg`` (resolved) laid out as
    ``plan`` (:class:`jaxdpi.io.sweep_results.SweepFile`: created, or checked against the
    configuration it holds)."""
    from jaxdpi.cli import config
    from jaxdpi.io.sweep_results import SweepFile

    problem = cfg["sweep"]["problem"]
    text = config.to_toml(cfg, schema(problem), comments=False)
    return SweepFile(
        out / "sweep.h5",
        text,
        problem,
        plan.points,
        plan.swept,
        accept_added_keys=accept_added_keys,
    )


def main(args) -> int:
    from jaxdpi import sweep
    from jaxdpi.cli import config
    from jaxdpi.io.atomic import atomic_write_text
    from jaxdpi.io.hdf5_results import check_writable
    from jaxdpi.io.sweep_results import read_sweep
    from jaxdpi.runner.shard import local_mesh

    t0 = time.perf_counter()
    cfg = resolve_config(args.config)
    if args.print_config:
        title = "jaxdpi sweep configuration (TOML). Every key is optional."
        sys.stdout.write(config.to_toml(cfg, schema(cfg["sweep"]["problem"]), title=title))
        return 0
    out_dir = args.out
    plan = sweep.plan(cfg, workdir=out_dir)  # validates every point before anything is written
    sweep.check_jobs(plan.problem, getattr(args, "jobs", 1))
    quiet = args.quiet
    log = (lambda m: None) if quiet else (lambda m: print(m, file=sys.stderr))
    out = check_writable(args.out)
    store = open_store(cfg, plan, out, getattr(args, "accept_added_keys", False))
    mesh = local_mesh()
    log(
        f"sweep: {len(plan.points)} points in {len(plan.groups)} batched group(s), "
        f"{1 if mesh is None else mesh.devices.size} device(s); results {out / 'sweep.h5'}"
    )
    info = sweep.run(
        cfg,
        store,
        mesh=mesh,
        progress=not (args.no_progress or quiet),
        log=log,
        workdir=out,
        jobs=getattr(args, "jobs", 1),
    )
    data = read_sweep(out / "sweep.h5")
    axes = (["label"] if plan.labels else []) + [a for a in plan.swept]
    rows = sweep.table(data["points"], data["results"], axes or ["hamaker"])
    table = sweep.table_text(rows, axes or ["hamaker"])
    atomic_write_text(out / "summary.txt", table + "\n")
    print(table)
    if cfg["output"]["figures"] and not args.no_plot:
        from jaxdpi.plot.sweep import pair_figures

        for path in pair_figures(data, out):
            print(f"figure: {path}")
    print(
        f"results: {out / 'sweep.h5'}  ran {len(info['ran'])}, skipped {len(info['skipped'])} "
        f"points; total {time.perf_counter() - t0:.1f} s (compile included)"
    )
    return 0
