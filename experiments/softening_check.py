"""Softened stiffness with the Gu et al. correction: does the microscale wall-impact DF
move beyond the seed scatter, and what does it save? (issue 11, issue 9)

Wall impact at 90 deg of carrier + API agglomerates (70 um + 130 x 5 um, A = 1e-19 J,
representative N = 1 and 10) at normal speeds ``--speeds``, for each Young's modulus in
``--young`` (Pa, API and carrier and wall scaled together; 1e9 is the paper's, the
reference) with the Gu et al. correction (:func:`jaxdpi.dem.softening.soften`), and for
each modulus in ``--uncorrected`` without it (moduli scaled, cohesion left as it is).
Each stiffness runs at the time step the advisor recommends for it
(:func:`jaxdpi.dem.timestep.advise`, t_c/20 at ``--advise-speed``, default 1 m/s, or
the largest of ``--speeds`` if higher; ``--dt-real`` overrides the reference's).

Same configurations for every stiffness: the agglomerates are formed once per
(N, seed) with the *real* stiffness (:func:`form_agglomerates`, shortened protocol,
dt = 2 ns) and stored in ``formed_N{N}.npz``. Before a softened impact they are
re-equilibrated under the softened parameters (:func:`resettle_agglomerates`: 4 us of
damped settling, the formation's own settling stage), because a softened cohesive
contact rests at a deeper overlap (1.04 nm real; ~2.6 nm at 1e8, ~6.5 nm at 1e7
corrected, ~22 nm at 1e7 uncorrected); the API move radially by that change only. The
re-settling is not counted in the impact wall time.

Output (``--out``, default experiments/results/softening): ``results.json`` (per point
and seed: DF, FPF, carrier rebound v_z/v per speed, settled flags, steps; per batch:
members, steps, wall time, compile time, load average), ``table.md``,
``softening_df.png`` and ``commands.log`` (each invocation with its wall time).
Resumable per (point, seed): a rerun with more seeds only runs the missing ones.
``--report`` only rewrites the table and the figure from ``results.json``.

Usage::

    python experiments/softening_check.py --factors 10 --seeds 5
    python experiments/softening_check.py --factors 1 --young 1e9 --seeds 5
    python experiments/softening_check.py --report
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import sys
import time
from pathlib import Path

import equinox as eqx
import numpy as np

from jaxdpi.dem import DEMParams
from jaxdpi.dem.softening import soften
from jaxdpi.dem.timestep import advise
from jaxdpi.scenarios.agglomerate import (
    AgglomerateSpec,
    form_agglomerates,
    formation_params,
    resettle_agglomerates,
)
from jaxdpi.scenarios.impact import (
    ImpactSpec,
    _impact_simulation,
    _stiffness_key,
    run_impacts,
    wall_impact_particles,
)

YOUNG_REAL = 1e9
HAMAKER = 1e-19


# ------------------------------------------------------------------ configuration
def point_key(factor, young, corrected):
    return f"N{factor}_E{young:.0e}_{'gu' if corrected else 'nocorr'}"


def point_params(young, corrected):
    """Impact parameters (no gravity) for one stiffness."""
    real = formation_params(DEMParams.create(hamaker=HAMAKER))
    if young == YOUNG_REAL:
        return real
    if corrected:
        return soften(real, young)
    ratio = young / YOUNG_REAL
    return eqx.tree_at(
        lambda p: (p.young, p.young_wall), real, (real.young * ratio, real.young_wall * ratio)
    )


def advised_dt(spec, params, advise_speed):
    p = wall_impact_particles(spec, ImpactSpec(), np.zeros((spec.n_sim, 3)) + [0, 0, 40e-6], 1.0)
    return advise(p, params, float(advise_speed))


# ------------------------------------------------------------------ storage
def load_json(path):
    if path.exists():
        return json.loads(path.read_text())
    return {"points": {}}


def save_json(path, data):
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(data, indent=1))
    os.replace(tmp, path)


def formed_positions(out, spec, seeds, log):
    """API positions (S, n, 3) formed at the real stiffness, cached per seed."""
    path = out / f"formed_N{spec.factor}.npz"
    have = dict(np.load(path)) if path.exists() else {}
    missing = [s for s in seeds if f"seed{s}" not in have]
    if missing:
        t0 = time.perf_counter()
        f = form_agglomerates(spec, missing, formation_params(DEMParams.create(hamaker=HAMAKER)))
        for s, pos in zip(missing, f.api_positions, strict=True):
            have[f"seed{s}"] = pos
        np.savez(path, **have)
        log(
            f"formed N={spec.factor} seeds {missing} at the real stiffness in "
            f"{time.perf_counter() - t0:.1f} s (mean overlap "
            f"{1e9 * f.stats['mean_overlap'].mean():.3f} nm)"
        )
    return np.stack([have[f"seed{s}"] for s in seeds])


# ------------------------------------------------------------------ one point
def run_point(out, data, factor, young, corrected, seeds, speeds, dt_real, advise_speed, log):
    key = point_key(factor, young, corrected)
    spec = AgglomerateSpec(factor=factor)
    params = point_params(young, corrected)
    timing = advised_dt(spec, params, max(advise_speed, max(speeds)))
    dt = timing["recommended_dt"] if (young != YOUNG_REAL or dt_real is None) else dt_real
    pt = data["points"].setdefault(
        key,
        {
            "factor": factor,
            "young": young,
            "corrected": corrected,
            "dt": dt,
            "theta": float(params.soft_theta),
            "s_shift": float(params.soft_shift),
            "s_soft": float(params.soft_gap),
            "advisor": timing,
            "runs": {},
            "batches": [],
        },
    )
    if abs(pt["dt"] - dt) > 1e-3 * dt:
        raise SystemExit(
            f"{key}: stored dt {pt['dt']:g} s differs from {dt:g} s; use another --out"
        )
    done = pt["runs"]
    todo_seeds = [s for s in seeds if any(f"{s}:{v:g}" not in done for v in speeds)]
    if not todo_seeds:
        log(f"{key}: every seed and speed done earlier, skipped")
        return
    todo_speeds = [v for v in speeds if any(f"{s}:{v:g}" not in done for s in todo_seeds)]
    pos = formed_positions(out, spec, todo_seeds, log)
    resettle = None
    if young != YOUNG_REAL:
        t0 = time.perf_counter()
        g = resettle_agglomerates(spec, pos, params)
        pos = g.api_positions
        resettle = {
            "wall_s": time.perf_counter() - t0,
            "max_shift_m": float(g.stats["max_shift"].max()),
            "mean_overlap_m": float(g.stats["mean_overlap"].mean()),
        }
        log(
            f"{key}: re-settled seeds {todo_seeds} under E = {young:g} Pa in "
            f"{resettle['wall_s']:.1f} s: mean API-carrier overlap "
            f"{1e9 * resettle['mean_overlap_m']:.2f} nm, largest shift "
            f"{1e9 * resettle['max_shift_m']:.2f} nm"
        )
    imp = ImpactSpec(target="wall", angle_deg=90.0, dt=dt)
    # Warm-up (compilation only, not timed as impact): same members, one check interval
    # (which also compiles the stopping-rule observer: it is cached by the ImpactSpec
    # fields it reads, which the warm-up shares).
    t0 = time.perf_counter()
    warm = dataclasses.replace(imp, max_time=imp.check_every)
    run_impacts(spec, warm, pos, todo_speeds, params)
    b = len(todo_seeds) * len(todo_speeds)
    compile_s = time.perf_counter() - t0
    # the cached Simulation run_impacts uses (for its list rebuild / regrow counters)
    sim = _impact_simulation(
        spec,
        "wall",
        imp.skin,
        dt,
        False,
        float(np.ceil(max(todo_speeds) * 10) / 10),
        imp.rolling_model,
        imp.scale_rolling,
        imp.api_api,
        _stiffness_key(params),
    )
    counts0 = (sim.rebuild_count, sim.regrow_count)
    load0 = os.getloadavg()
    t0 = time.perf_counter()
    r = run_impacts(spec, imp, pos, todo_speeds, params, keep_positions=True)
    wall = time.perf_counter() - t0
    load1 = os.getloadavg()
    rebuilds, regrows = sim.rebuild_count - counts0[0], sim.regrow_count - counts0[1]
    for k in range(b):
        s, v = todo_seeds[int(r.seed[k])], float(r.speed[k])
        name = f"{s}:{v:g}"
        if name in done:
            continue
        done[name] = {
            "seed": s,
            "speed": v,
            "df": float(r.df[k]),
            "fpf": float(r.fpf[k]),
            "rebound": float(r.final_v[k, 0, 2] / v),
            "settled": bool(r.settled[k]),
            "t_settled": None if np.isnan(r.t_settled[k]) else float(r.t_settled[k]),
            "t_end": float(r.t_end[k]),
            "steps": int(r.steps[k]),
        }
    pt["batches"].append(
        {
            "seeds": todo_seeds,
            "speeds": todo_speeds,
            "members": b,
            "steps": int(r.steps.max()),
            "simulated_s": float(r.t_end.max()),
            "wall_s": wall,
            "compile_s": compile_s,
            "resettle": resettle,
            "loadavg_start": load0[0],
            "loadavg_end": load1[0],
            "list_rebuilds": rebuilds,
            "list_regrows": regrows,
        }
    )
    save_json(out / "results.json", data)
    log(
        f"{key}: dt = {dt:.3g} s, {b} impacts, {int(r.steps.max())} steps "
        f"({1e6 * r.t_end.max():.0f} us) in {wall:.1f} s (+ {compile_s:.1f} s warm-up), "
        f"load {load0[0]:.1f}-{load1[0]:.1f}; settled {r.settled.mean():.2f}; list rebuilds "
        f"{rebuilds}, of which regrown {regrows}"
    )


# ------------------------------------------------------------------ report
def _stats(pt, seeds, speed, field):
    vals = [pt["runs"][f"{s}:{speed:g}"][field] for s in seeds if f"{s}:{speed:g}" in pt["runs"]]
    return np.asarray(vals, float)


def _z(a, b):
    """(mean a - mean b) / combined standard error (sample std, ddof = 1)."""
    if len(a) < 2 or len(b) < 2:
        return float("nan")
    se = np.sqrt(a.var(ddof=1) / len(a) + b.var(ddof=1) / len(b))
    diff = a.mean() - b.mean()
    if se == 0:
        return 0.0 if diff == 0 else float(np.sign(diff) * np.inf)
    return float(diff / se)


def _corr(p):
    return "real" if p["young"] == YOUNG_REAL else ("Gu" if p["corrected"] else "none")


def _common_seeds(pts, speed):
    sets = [{r["seed"] for r in p["runs"].values() if r["speed"] == speed} for p in pts]
    return sorted(set.intersection(*sets)) if sets else []


def report(out, data, log):
    pts = data["points"]
    lines = [
        "Softened stiffness (Gu et al. correction) vs the real stiffness: microscale wall "
        "impact, 90 deg, 70 um carrier + 130 x 5 um API (representative N), A = 1e-19 J.",
        "",
        f"Machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores "
        "(shared with other jobs; load average per batch below), Python "
        f"{platform.python_version()}. Formation: real stiffness for every point (same "
        "configurations per seed); softened points re-settled under their own stiffness "
        "before the impact.",
        "",
        "z = (DF - DF_real) / sqrt(s^2/n + s_real^2/n) (combined standard error, sample std "
        "over the seeds common to both); z_pair = mean per-seed difference / its standard "
        "error (same configurations). |z| < 2: within the scatter.",
        "",
        "| N | v (m/s) | E_sim (Pa) | correction | dt (ns) | seeds | DF mean ± std | z | "
        "z_pair | FPF mean ± std | carrier rebound v_z/v | settled |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    order = sorted(pts.values(), key=lambda p: (p["factor"], -p["young"], not p["corrected"]))
    speeds = sorted({r["speed"] for p in order for r in p["runs"].values()})
    for factor in sorted({p["factor"] for p in order}):
        ref = pts.get(point_key(factor, YOUNG_REAL, True))
        for v in speeds:
            for p in (q for q in order if q["factor"] == factor):
                group = [p] + ([ref] if ref is not None else [])
                seeds = _common_seeds(group, v)
                if not seeds:
                    continue
                df = _stats(p, seeds, v, "df")
                fpf = _stats(p, seeds, v, "fpf")
                reb = _stats(p, seeds, v, "rebound")
                settled = _stats(p, seeds, v, "settled")
                if ref is not None and p is not ref:
                    df_r = _stats(ref, seeds, v, "df")
                    z = _z(df, df_r)
                    d = df - df_r
                    sd = d.std(ddof=1) if len(d) > 1 else np.nan
                    zp = 0.0 if sd == 0 and d.mean() == 0 else d.mean() / (sd / np.sqrt(len(d)))
                    zs, zps = f"{z:+.2f}", f"{zp:+.2f}"
                    zf = f" (z {_z(fpf, _stats(ref, seeds, v, 'fpf')):+.1f})"
                    zr = f" (z {_z(reb, _stats(ref, seeds, v, 'rebound')):+.1f})"
                else:
                    zs = zps = "ref"
                    zf = zr = ""
                lines.append(
                    f"| {factor} | {v:g} | {p['young']:.0e} | {_corr(p)} | "
                    f"{1e9 * p['dt']:.2f} | {len(seeds)} | {df.mean():.3f} ± {df.std(ddof=1):.3f} | "
                    f"{zs} | {zps} | {fpf.mean():.3f} ± {fpf.std(ddof=1):.3f}{zf} | "
                    f"{reb.mean():.3f} ± {reb.std(ddof=1):.3f}{zr} | {settled.mean():.2f} |"
                )
    lines += [
        "",
        "Cost: each timed impact batch (one batch per run of the script: seeds x speeds, the "
        "same for every point of one N; compilation excluded, done in a warm-up call). "
        "Speed-up = the reference's wall time for the same batch / the point's (a batch runs until its slowest member has "
        "settled, so this includes differences of the stopping time); per simulated us: the "
        "same at equal simulated time; steps: the load-independent ratio of step counts.",
        "",
        "| N | E_sim (Pa) | correction | dt (ns) | seeds | impacts | steps | simulated (us) "
        "| wall (s) | warm-up (s) | load avg | list regrowths | speed-up (wall) "
        "| speed-up (per simulated us) | speed-up (steps) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for p in order:
        ref = pts.get(point_key(p["factor"], YOUNG_REAL, True))
        for k, b in enumerate(p["batches"]):
            rb = ref["batches"][k] if ref and k < len(ref["batches"]) else None
            same = rb is not None and rb["seeds"] == b["seeds"] and rb["speeds"] == b["speeds"]
            sw = f"{rb['wall_s'] / b['wall_s']:.2f}" if same else "-"
            ss = f"{rb['steps'] / b['steps']:.2f}" if same else "-"
            su = (
                f"{(rb['wall_s'] / rb['simulated_s']) / (b['wall_s'] / b['simulated_s']):.2f}"
                if same
                else "-"
            )
            seeds = f"{b['seeds'][0]}-{b['seeds'][-1]}"
            lines.append(
                f"| {p['factor']} | {p['young']:.0e} | {_corr(p)} | {1e9 * p['dt']:.2f} | "
                f"{seeds} | {b['members']} | {b['steps']} | {1e6 * b['simulated_s']:.0f} | "
                f"{b['wall_s']:.1f} | {b['compile_s']:.1f} | {b['loadavg_start']:.1f}-"
                f"{b['loadavg_end']:.1f} | {b.get('list_regrows', '-')} | {sw} | {su} | {ss} |"
            )
    text = "\n".join(lines) + "\n"
    (out / "table.md").write_text(text)
    figure(out, data)
    log(text)


def figure(out, data):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pts = data["points"]
    factors = sorted({p["factor"] for p in pts.values()})
    if not factors:
        return
    speeds = sorted({r["speed"] for p in pts.values() for r in p["runs"].values()})
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    fig, axes = plt.subplots(
        2, len(factors), figsize=(5.0 * len(factors), 7.6), squeeze=False, sharex=True
    )
    for c, factor in enumerate(factors):
        for row, field, label in ((0, "df", "DF"), (1, "rebound", "carrier rebound $v_z/v$")):
            ax = axes[row, c]
            for i, v in enumerate(speeds):
                col = colours[i % len(colours)]
                for corrected, marker, ls in ((True, "o", "-"), (False, "x", "none")):
                    sel = sorted(
                        (
                            p
                            for p in pts.values()
                            if p["factor"] == factor
                            and (p["corrected"] == corrected or p["young"] == YOUNG_REAL)
                        ),
                        key=lambda p: p["young"],
                    )
                    if not corrected:
                        sel = [p for p in sel if not p["corrected"]]
                    xs, ms, es = [], [], []
                    for p in sel:
                        vals = np.asarray(
                            [r[field] for r in p["runs"].values() if r["speed"] == v], float
                        )
                        if vals.size:  # speeds side by side (log offset) for legibility
                            xs.append(p["young"] * 10 ** (0.04 * (i - (len(speeds) - 1) / 2)))
                            ms.append(vals.mean())
                            es.append(vals.std(ddof=1) if vals.size > 1 else 0.0)
                    if xs:
                        ax.errorbar(
                            xs,
                            ms,
                            yerr=es,
                            marker=marker,
                            ls=ls,
                            color=col,
                            capsize=3,
                            ms=7 if corrected else 10,
                            label=f"v = {v:g} m/s" + ("" if corrected else ", no correction"),
                        )
            ax.set_xscale("log")
            ax.set_ylabel(label)
            if row == 0:
                ax.set_title(f"wall 90°, N = {factor} (mean ± std over seeds)")
                ax.set_ylim(bottom=0)
            else:
                ax.set_xlabel("$E_{sim}$ (Pa)   (1e9 = real)")
            ax.grid(alpha=0.3)
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=3, fontsize=8)
    fig.tight_layout(rect=(0, 0.07, 1, 1))
    fig.savefig(out / "softening_df.png", dpi=120)
    plt.close(fig)


# ------------------------------------------------------------------ main
def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--young", type=float, nargs="+", default=[1e9, 1e8, 1e7], help="Pa, Gu")
    ap.add_argument(
        "--uncorrected", type=float, nargs="*", default=[1e7], help="Pa, without correction"
    )
    ap.add_argument("--speeds", type=float, nargs="+", default=[0.5, 1.0], help="m/s, normal")
    ap.add_argument("--factors", type=int, nargs="+", default=[1, 10], help="coarsening N")
    ap.add_argument("--seeds", type=int, nargs="+", default=[5], help="a count, or a list")
    ap.add_argument("--dt-real", type=float, default=None, help="dt (s) of the 1e9 reference")
    ap.add_argument("--out", default="experiments/results/softening")
    ap.add_argument("--report", action="store_true", help="only rewrite table and figure")
    ap.add_argument(
        "--advise-speed",
        type=float,
        default=1.0,
        help="impact speed (m/s) the time step is advised for (at least the largest of "
        "--speeds), so that a point keeps one dt when speeds are added later",
    )
    args = ap.parse_args(argv)
    adv = args.advise_speed
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    seeds = list(range(args.seeds[0])) if len(args.seeds) == 1 else list(args.seeds)
    command = "python experiments/softening_check.py " + " ".join(
        argv if argv is not None else sys.argv[1:]
    )

    def log(msg):
        print(msg, flush=True)

    data = load_json(out / "results.json")
    t0 = time.perf_counter()
    if not args.report:
        for bad in [y for y in args.young + list(args.uncorrected) if not 0 < y <= YOUNG_REAL]:
            raise SystemExit(f"--young / --uncorrected: {bad} Pa is not in (0, {YOUNG_REAL:g}]")
        for factor in args.factors:
            for young in args.young:
                run_point(
                    out, data, factor, young, True, seeds, args.speeds, args.dt_real, adv, log
                )
            for young in args.uncorrected:
                if young != YOUNG_REAL:
                    run_point(
                        out, data, factor, young, False, seeds, args.speeds, args.dt_real, adv, log
                    )
    report(out, data, lambda m: None)
    wall = time.perf_counter() - t0
    with open(out / "commands.log", "a") as fh:
        fh.write(
            f"{time.strftime('%Y-%m-%d %H:%M:%S')}  {command}  -> {wall:.0f} s wall, "
            f"load average {os.getloadavg()[0]:.1f} at the end\n"
        )
    log(f"total {wall:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
