"""Paper Fig. 4: DF of microscale impacts against the normal impact speed.

Usage::

    python experiments/fig4_microscale.py --out fig4_out            # paper-sized sweep
    python experiments/fig4_microscale.py --smoke --out /tmp/smoke   # tiny (a quick check)
    python experiments/fig4_microscale.py --formation-check --out fc # literal vs shortened
    python experiments/fig4_microscale.py --formation-check --factor 10 --out fc  # for N = 10

The full sweep is the paper's: 1 carrier (70 um) + 130 API (5 um), A = 1e-19 J,
10 API configurations (seeds) per point, the four test types, normal speeds 0.2-1.0
m/s, coarsening factors N = 1, 10, 26. It writes ``results.h5`` (resumable: rerun the
same command after an interruption), ``fig4_df.png`` and ``table.md`` (DF/FPF mean +-
std per point, the N = 1 vs N comparisons in units of the seed scatter, 90 vs 45 deg,
the wall time and the machine).

``--formation-check`` forms agglomerates with the paper-literal protocol (insertion
0.001-0.5 um from the carrier, no damping, 0.7 ms) and with jaxdpi's shortened one
and compares contact statistics and the wall-90 DF at two speeds.

Recorded results: the full mode was rerun on 2026-12-20 with one code version (commit
eab101d, all 12 points, resumed twice; 7121 s summed over the points on the shared 2-core
CPU at load 3-15, JAX 0.10.1 CPU, float64). Results, table, figure and log are in
``experiments/results/fig4_full/``; ``results.h5`` has sha256
8fd23142e4ef9856bb2b25733056b3ed687d09f13f1b6e358ae5661ad69307c8. DF mean +- std over
10 seeds::

    test     N   v=0.2          0.4            0.6            0.8            1.0
    wall 90  1   0.011+-0.004   0.100+-0.046   0.286+-0.032   0.497+-0.037   0.697+-0.030
    wall 90  10  0.062+-0.090   0.300+-0.121   0.400+-0.141   0.400+-0.145   0.515+-0.154
    wall 90  26  0.100+-0.161   0.340+-0.128   0.440+-0.150   0.460+-0.128   0.520+-0.160
    wall 45  1   0.010+-0.005   0.104+-0.050   0.288+-0.034   0.515+-0.060   0.690+-0.038
    wall 45  10  0.062+-0.046   0.331+-0.119   0.438+-0.129   0.492+-0.115   0.569+-0.110
    wall 45  26  0.120+-0.160   0.380+-0.140   0.460+-0.201   0.500+-0.161   0.540+-0.201
    agg 90   1   0.025+-0.012   0.177+-0.064   0.312+-0.056   0.478+-0.057   0.666+-0.055
    agg 90   10  0.162+-0.077   0.281+-0.091   0.400+-0.079   0.442+-0.075   0.554+-0.081
    agg 90   26  0.150+-0.102   0.300+-0.161   0.400+-0.126   0.440+-0.120   0.490+-0.122
    agg 45   1   0.024+-0.015   0.152+-0.045   0.267+-0.057   0.384+-0.061   0.560+-0.094
    agg 45   10  0.177+-0.062   0.369+-0.085   0.446+-0.106   0.488+-0.099   0.604+-0.073
    agg 45   26  0.200+-0.100   0.400+-0.126   0.450+-0.120   0.500+-0.126   0.520+-0.117

90 and 45 deg agree at the same normal speed (wall |z| <= 0.5). N = 10 and 26 do not
follow N = 1: DF is flatter in speed (higher at 0.2-0.6 m/s, lower at 1 m/s). The
analysis (API-API knock-on at 1 m/s, the carrier's direct wall contact at low speed,
rolling scaling ruled out; tested with coarsening_diagnosis.py --clear-cap) is in
MICROSCALE_NOTES.md and coarsening_diagnosis.py.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from jaxdpi.io.hdf5_results import read_results
from jaxdpi.scenarios import microscale as ms

FULL = {
    "agglomerate": {"n_api": 130, "method": "representative"},
    "sweep": {
        "tests": ["wall_90", "wall_45", "agglomerate_90", "agglomerate_45"],
        "factors": [1, 10, 26],
        "speeds": [0.2, 0.4, 0.6, 0.8, 1.0],
        "seeds": 10,
    },
    "params": {"hamaker": 1e-19},
    "impact": {},
    "formation": {},
    "output": {"frames": False},
}

SMOKE = {
    "agglomerate": {"n_api": 130, "method": "representative"},
    "sweep": {"tests": ["wall_90"], "factors": [13], "speeds": [0.2, 1.0], "seeds": 3},
    "params": {"hamaker": 1e-19},
    "impact": {"check_every": 5e-6, "min_after_contact": 10e-6, "max_time": 80e-6},
    "formation": {},
    "output": {"frames": True},
}


def formation_check(
    out: Path, seeds=(0, 1, 2), speeds=(0.5, 1.0), factor=1, method="representative"
) -> str:
    """Literal vs shortened formation for coarsening factor ``factor`` (and ``method``).

    Writes ``formation_check.md`` (N = 1) or ``formation_check_N{factor}[_parcel].md``.
    """
    from jaxdpi.scenarios.agglomerate import AgglomerateSpec, form_agglomerates
    from jaxdpi.scenarios.impact import ImpactSpec, run_impacts

    spec = AgglomerateSpec(factor=factor, method=method)
    rows = [
        f"N = {factor} ({method}, {spec.n_sim} simulated API), seeds {list(seeds)}",
        "",
        "| protocol | wall time (s) | landing steps | attached | API-carrier contacts | API-API contacts | mean overlap (nm) | max API KE (J) | DF at "
        + ", ".join(f"{v}" for v in speeds)
        + " m/s | FPF at "
        + ", ".join(f"{v}" for v in speeds)
        + " m/s |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    formed = []
    for name, kw in (
        ("shortened (2-20 nm, damped 4 us)", {}),
        (
            "literal (1 nm-0.5 um, undamped)",
            {
                "insert_gap": (1e-9, 0.5e-6),
                "damping_rate": 0.0,
                "check_every": 5000,
                "max_landing_time": 1.5e-3,
            },
        ),
    ):
        t0 = time.perf_counter()
        f = form_agglomerates(spec, list(seeds), **kw)
        wall = time.perf_counter() - t0
        formed.append(f.api_positions)
        r = run_impacts(spec, ImpactSpec(), f.api_positions, list(speeds))
        df = r.df.reshape(len(seeds), len(speeds))
        fpf = r.fpf.reshape(len(seeds), len(speeds))
        s = f.stats
        rows.append(
            f"| {name} | {wall:.0f} | {int(s['landing_steps'].max())} | {s['attached'].mean():.3f} | "
            f"{s['api_carrier_contacts'].mean():.1f} | {s['api_api_contacts'].mean():.1f} | {1e9 * s['mean_overlap'].mean():.3f} | "
            f"{s['max_api_ke'].max():.2g} | "
            + ", ".join(
                f"{df[:, i].mean():.3f} +- {df[:, i].std():.3f}" for i in range(len(speeds))
            )
            + " | "
            + ", ".join(
                f"{fpf[:, i].mean():.3f} +- {fpf[:, i].std():.3f}" for i in range(len(speeds))
            )
            + " |"
        )
    # Same seed -> same random insertion directions in both protocols (the gap is drawn
    # after the direction), so compare the final positions directly: for each API of the
    # literal agglomerate, the distance to the nearest API of the shortened one.
    near = [
        np.linalg.norm(a[:, None, :] - b[None, :, :], axis=-1).min(axis=1)
        for a, b in zip(formed[1], formed[0], strict=True)
    ]
    near = np.concatenate(near)
    rows += [
        "",
        "Same seeds in both protocols: distance from each literal-protocol API to the nearest "
        f"shortened-protocol API: median {1e9 * np.median(near):.3g} nm, 90th percentile "
        f"{1e9 * np.quantile(near, 0.9):.3g} nm, max {1e9 * near.max():.3g} nm; fraction "
        f"farther than 0.1 API radius: {np.mean(near > 0.1 * spec.sim_api_radius):.3f}",
    ]
    text = "\n".join(rows) + "\n"
    name = (
        "formation_check"
        if factor == 1 and method == "representative"
        else (f"formation_check_N{factor}" + ("_parcel" if method == "parcel" else ""))
    )
    (out / f"{name}.md").write_text(text)
    return text


def combine(folders, out: Path, argv) -> int:
    """Table and figure of the points of several results files (names must not clash)."""
    from jaxdpi import plot

    merged: dict = {}
    for folder in folders:
        path = Path(folder)
        res = read_results(path if path.is_file() else path / "results.h5")
        clash = sorted(set(merged) & {k for k in res if not k.startswith("_")})
        if clash:
            raise SystemExit(f"--combine: point(s) {clash} appear in more than one folder")
        merged.update(res)
    plot.fig4(merged, out / "fig4_df.png")
    # wall time: the sum of the points' own recorded times (the runs were separate)
    wall = sum(
        float(d["attrs"].get("wall_time_s", 0.0))
        for k, d in merged.items()
        if not k.startswith("_")
    )
    text = ms.fig4_table(
        merged,
        wall,
        "python experiments/fig4_microscale.py " + " ".join(argv or sys.argv[1:]),
        " (sum of the points' own wall times, each including its compilation)",
    )
    (out / "table.md").write_text(text)
    print(text)
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--out", default="fig4_out")
    ap.add_argument("--smoke", action="store_true", help="tiny sweep (a quick check of the script)")
    ap.add_argument("--formation-check", action="store_true")
    ap.add_argument("--seeds", type=int, help="override the seed count")
    ap.add_argument("--factors", type=int, nargs="+", help="override the coarsening factors")
    ap.add_argument("--tests", nargs="+", help="override the test types")
    ap.add_argument(
        "--factor", type=int, default=1, help="coarsening factor N for --formation-check"
    )
    ap.add_argument(
        "--method",
        default="representative",
        help="representative | parcel (agglomerate type for --formation-check)",
    )
    ap.add_argument("--no-progress", action="store_true")
    ap.add_argument(
        "--combine",
        nargs="+",
        metavar="PATH",
        help="no run: write table.md and fig4_df.png in --out from several results "
        "files or output folders (e.g. sweeps split by coarsening factor)",
    )
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if args.combine:
        return combine(args.combine, out, argv)
    if args.formation_check:
        seeds = tuple(range(args.seeds)) if args.seeds else (0, 1, 2)
        print(formation_check(out, seeds=seeds, factor=args.factor, method=args.method))
        return 0
    cfg = ms.merge(SMOKE if args.smoke else FULL, {})
    if args.seeds:
        cfg["sweep"]["seeds"] = args.seeds
    if args.factors:
        cfg["sweep"]["factors"] = args.factors
    if args.tests:
        cfg["sweep"]["tests"] = args.tests
    t0 = time.perf_counter()
    summary = ms.run_sweep(
        cfg, out, progress=not args.no_progress, log=lambda m: print(m, file=sys.stderr)
    )
    wall = time.perf_counter() - t0
    print(ms.summary_table(summary))
    results = read_results(out / "results.h5")
    from jaxdpi import plot

    plot.fig4(results, out / "fig4_df.png")
    text = ms.fig4_table(
        results,
        wall,
        "python experiments/fig4_microscale.py "
        + " ".join(argv if argv is not None else sys.argv[1:]),
    )
    (out / "table.md").write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
