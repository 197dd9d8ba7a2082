"""The paper's Fig. 14 on the microscale impact or the inhaler problem: DF and FPF of the
Table 6 groups against the cohesive acceleration, and how well they collapse.

    python experiments/fig14_collapse.py [--config examples/sweep_table6.toml]
        [--out experiments/results/fig14_microscale]
    python experiments/fig14_collapse.py --config examples/sweep_table6_inhaler.toml
        --out experiments/results/fig14_inhaler

Runs (or resumes) the sweep into OUT/sweep.h5 with the library's sweep runner (the same
one as `jaxdpi sweep`), then per group and Hamaker constant averages DF and FPF over
seeds and impact speeds, and measures the collapse (jaxdpi.sweep.collapse_quality):
the RMS scatter of all groups about one monotone curve against the abscissa, compared
with the spread between groups at equal A. Three abscissae are compared:

* ``A``: the Hamaker constant alone (the null hypothesis: no collapse needed);
* ``a_coh``: the maximum carrier-API cohesive force per API mass (the paper's);
* ``a_coh / (v^2 / d_c)``: made dimensionless with the impact's own acceleration scale
  (mean squared impact speed over the carrier diameter), the microscale counterpart of
  the paper's attempt with the ramp rate. Gravity is removed in microscale impacts, so
  the paper's g cannot be tested here.
* ``a_coh / ramp`` (inhaler points, which carry their inlet ramp rate): the paper's own
  attempt to make the abscissa dimensionless.

The problem (``[sweep] problem``) is read from the config; inhaler points are whole
``jaxdpi inhaler`` runs in OUT/points/<name>/, resumable inside each run.

Writes OUT/fig14_collapse.png, OUT/collapse.json and OUT/collapse.md, from the points
finished so far (also after Ctrl-C, which keeps them; rerun to continue, or pass
``--report-only`` to redraw from OUT/sweep.h5 without running anything).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default=str(ROOT / "examples" / "sweep_table6.toml"))
    ap.add_argument("--out", default=str(ROOT / "experiments" / "results" / "fig14_microscale"))
    ap.add_argument("--no-progress", action="store_true")
    ap.add_argument("--title", default=None, help="figure title (default: by problem)")
    ap.add_argument(
        "--report-only",
        action="store_true",
        help="run nothing: the table and figure of the points OUT/sweep.h5 holds",
    )
    ap.add_argument(
        "--jobs", type=int, default=1, help="inhaler points run at once (separate processes)"
    )
    ap.add_argument(
        "--accept-added-keys",
        action="store_true",
        help="resume an OUT/sweep.h5 whose configuration lacks only options added since "
        "(at their defaults; recorded in the file)",
    )
    args = ap.parse_args(argv)

    from jaxdpi import sweep
    from jaxdpi.cli.sweep import open_store, resolve_config
    from jaxdpi.io.hdf5_results import check_writable
    from jaxdpi.io.sweep_results import read_sweep
    from jaxdpi.plot.sweep import collapse_figure
    from jaxdpi.runner.shard import local_mesh

    t0 = time.perf_counter()
    cfg = resolve_config(args.config)
    problem = cfg["sweep"]["problem"]
    # every point is checked before anything is written; inhaler points run in OUT/points/
    plan = sweep.plan(cfg, workdir=Path(args.out))
    sweep.check_jobs(plan.problem, args.jobs)
    if args.report_only and not (Path(args.out) / "sweep.h5").exists():
        print(f"fig14_collapse: {args.out}/sweep.h5 does not exist: nothing to report")
        return 1
    out = check_writable(args.out)
    store = open_store(cfg, plan, out, args.accept_added_keys)
    code, finished_before = 0, len(store.finished())
    if not args.report_only:
        try:
            sweep.run(
                cfg,
                store,
                mesh=local_mesh(),
                progress=not args.no_progress,
                log=lambda m: print(m, file=sys.stderr, flush=True),
                workdir=out,
                jobs=args.jobs,
            )
        except KeyboardInterrupt as exc:  # Ctrl-C: report what is finished, then stop
            detail = getattr(exc, "detail", "interrupted")
            print(f"fig14_collapse: {detail}; run the same command to continue", file=sys.stderr)
            code = 130
    if not store.finished():
        print("fig14_collapse: no finished points yet, nothing to report", file=sys.stderr)
        return code or 1
    data = read_sweep(out / "sweep.h5")
    curves = sweep.collapse_curves(data["points"], data["results"])
    # the impact-speed abscissa needs the carrier diameter; inhaler points have ramps instead
    d_carrier = cfg["agglomerate"]["carrier_diameter"] if problem == "microscale" else None
    quality = sweep.collapse_report(curves, d_carrier)
    fig_groups = {
        g: tuple(
            np.array([c[k] for c in by_a.values()]) for k in ("x", "df", "df_std", "fpf", "fpf_std")
        )
        for g, by_a in curves.items()
    }
    fig = collapse_figure(
        fig_groups,
        out / "fig14_collapse.png",
        title=args.title
        or (
            "Microscale wall impacts, Table 6 groups (mean over 2 seeds x 2 speeds)"
            if problem == "microscale"
            else "Inhaler (small dose), Table 6 groups (mean over seeds)"
        ),
        quality={"DF": quality["df"]["a_coh"], "FPF": quality["fpf"]["a_coh"]},
    )
    wall = time.perf_counter() - t0
    result = {
        "config": args.config,
        "points": len(data["points"]),
        "ran": len(data["points"]) - finished_before,
        "planned": len(plan.points),
        "wall_time_s_this_call": wall,
        "point_wall_time_s_sum": float(sum(float(r["wall_time_s"]) for r in data["results"])),
        "quality": quality,
        "curves": {g: {f"{a:.3g}": c for a, c in by_a.items()} for g, by_a in curves.items()},
    }
    (out / "collapse.json").write_text(json.dumps(result, indent=1, default=float))
    table = sweep.collapse_markdown(quality)
    (out / "collapse.md").write_text(table + "\n")
    print(table)
    print(
        f"figure: {fig}; {len(data['points'])} of {len(plan.points)} points finished, "
        f"{len(data['points']) - finished_before} run this call in {wall:.0f} s"
    )
    return code


if __name__ == "__main__":
    try:
        sys.exit(main())
    except ValueError as exc:  # a bad config or value: one line, nothing written
        print(f"fig14_collapse: error: {exc}", file=sys.stderr)
        sys.exit(2)
