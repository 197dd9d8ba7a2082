"""Numerical sensitivity of the built-in inhaler run, in the spirit of the paper's Table 3.

Usage::

    python experiments/inhaler_sensitivity.py [--variants drag_substep cfd_dt_half ...]
        [--seeds 0 1 2] [--jobs 1] [--out experiments/results/inhaler_sensitivity]
        [--baseline experiments/results/inhaler_methods] [--table-only]

The baseline is the built-in default (representative, N = 10) as run by
``experiments/inhaler_methods.py`` (its ``representative_N10_s<seed>`` folders in
``--baseline``). Each variant changes one numerical setting and reruns the same pile seeds
through ``inhaler_methods.py`` (same runner, same skip/resume rules) with a TOML written to
``OUT/<variant>/variant.toml``:

* ``drag_substep`` — the drag re-evaluated against the frozen gas at every DEM step
  instead of held over the block (``[coupling] drag_mode``);
* ``cfd_dt_half`` — the gas step, hence the coupling interval, halved: half the baseline
  seed 0's ``dt_cfd``, so K halves too (the DEM step is the advisor's either way);
* ``cfd_dt_quarter`` — the same with a quarter of it (K 158), to tell the gas's own
  step error (the default step is 1.1–1.5x the scheme's stable one at the jet's peak)
  from the coupling interval's;
* ``grid_0.2mm`` — the paper's 0.2 mm gas cells instead of 0.5 mm, over the first
  ``GRID_WINDOW`` of the inhalation only: a whole run costs ~1200 s per simulated ms of
  gas on the 2-core CPU (``benchmarks/INHALER_BENCH.md``), some 5 h.

The pile seed fixes the pile, so variant and baseline of one seed share their initial
state; the runs are chaotic, though (trajectories part within milliseconds), so the seeds
are compared as independent samples of each setting. For each variant and seed the table gives DF
and FPF of the API that left (runs that reach the stop) and the DF inside the device and the
API exited at the common output times; the differences to the baseline of the same seed
are given in units of their standard error over the seeds (|z| < 2: not resolved by
this many seeds). Writes ``OUT/table.md``, ``OUT/table.json`` and
``OUT/sensitivity.png`` (API exited and DF inside over time, every run).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import inhaler_methods as methods  # noqa: E402  (the runner of every inhaler study)

GRID_WINDOW = 3e-3  # s of inhalation simulated at 0.2 mm
BASE_RUN = ("representative", 10)


def variant_toml(name: str, baseline_dt_cfd: float) -> str:
    """The TOML (on top of the built-in default) of variant ``name``."""
    if name == "drag_substep":
        return '[coupling]\ndrag_mode = "substep"\n'
    if name == "cfd_dt_half":
        return f"[coupling]\ncfd_dt = {baseline_dt_cfd / 2:.10g}\n"
    if name == "cfd_dt_quarter":
        return f"[coupling]\ncfd_dt = {baseline_dt_cfd / 4:.10g}\n"
    if name == "grid_0.2mm":
        return f"[gas]\nspacing = 0.2e-3\n[run]\nend_time = {GRID_WINDOW:g}\n"
    raise ValueError(f"unknown variant {name!r}; choose from {', '.join(VARIANTS)}")


VARIANTS = {
    "drag_substep": "drag re-evaluated every DEM step (baseline: held over the K steps)",
    "cfd_dt_half": "gas step and coupling interval halved (K 631 -> 316)",
    "cfd_dt_quarter": "gas step and coupling interval quartered (K 631 -> 158)",
    "grid_0.2mm": f"0.2 mm gas cells (baseline 0.5 mm), first {1e3 * GRID_WINDOW:g} ms only",
}


# variants run over a window of the inhalation, not to the default's stop rule: their DF/FPF
# of what left is not comparable (only the time series up to the window's end are)
WINDOW_ONLY = {"grid_0.2mm"}


def run_dir(root: str, seed: int) -> str:
    return os.path.join(root, methods.run_name(*BASE_RUN, seed))


def load_run(d: str) -> dict | None:
    """Summary and time series of the run in ``d`` (None when it has not finished)."""
    from jaxdpi.io.inhaler_results import read_results

    path = os.path.join(d, "summary.json")
    if not os.path.exists(path):
        return None
    with open(path) as f:
        summary = json.load(f)
    ts = read_results(os.path.join(d, "inhaler.h5"))["timeseries"]
    return {"summary": summary, "ts": {k: np.asarray(v) for k, v in ts.items()}}


def at_times(run: dict, key: str, times) -> list[float]:
    """``run``'s time series ``key`` at the output nearest to each of ``times`` [s]
    (outputs are 1 ms apart; NaN past the run's last output)."""
    t = run["ts"]["time"]
    out = []
    for tt in times:
        i = int(np.argmin(np.abs(t - tt)))
        out.append(float(run["ts"][key][i]) if abs(t[i] - tt) < 0.25e-3 else math.nan)
    return out


def _series(run: dict) -> dict:
    """Output times [ms], API exited / dose and DF inside of one run (lists)."""
    ts = run["ts"]
    return {
        "t_ms": [1e3 * float(t) for t in ts["time"]],
        "api_exited": [float(x) for x in ts["api_exited"]],
        "df_inside": [float(x) for x in ts["df_inside"]],
    }


def compare(baseline_root: str, out_root: str, variants, seeds) -> dict:
    """Per variant: per-seed figures, paired differences to the baseline and the
    baseline's seed std (see the module docstring)."""
    base = {s: load_run(run_dir(baseline_root, s)) for s in seeds}
    base_ok = [b for b in base.values() if b is not None]
    base_std = {
        k: float(np.std([b["summary"][k] for b in base_ok], ddof=1))
        if len(base_ok) > 1
        else math.nan
        for k in ("df_exit", "fpf_exit")
    }
    result = {"baseline_seed_std": base_std, "variants": {}}
    for name in variants:
        rows = []
        for s in seeds:
            v, b = load_run(run_dir(os.path.join(out_root, name), s)), base[s]
            if v is None or b is None:
                continue
            times = list(v["ts"]["time"][: len(b["ts"]["time"])])
            row = {
                "seed": s,
                "stop_ms": 1e3 * v["summary"]["time"],
                "base_stop_ms": 1e3 * b["summary"]["time"],
                "wall_s_per_simulated_ms": v["summary"]["wall_s_per_simulated_ms"],
                "base_wall_s_per_simulated_ms": b["summary"]["wall_s_per_simulated_ms"],
                "times_ms": [1e3 * t for t in times],
                "df_inside": at_times(v, "df_inside", times),
                "base_df_inside": at_times(b, "df_inside", times),
                "api_exited": at_times(v, "api_exited", times),
                "base_api_exited": at_times(b, "api_exited", times),
                # each run's whole series, for the figure
                "series": _series(v),
                "base_series": _series(b),
            }
            # DF/FPF of what left compare only when the variant ran to the same stop rule
            whole = name not in WINDOW_ONLY
            for k in ("df_exit", "fpf_exit"):
                row[k] = v["summary"][k] if whole else math.nan
                row["base_" + k] = b["summary"][k]
            rows.append(row)
        entry = {"what": VARIANTS[name], "seeds": rows}
        for k in ("df_exit", "fpf_exit"):
            entry.update(_seed_statistics(k, [r for r in rows if r[k] == r[k]]))
        result["variants"][name] = entry
    return result


def _seed_statistics(key: str, rows: list[dict]) -> dict:
    """Over the seeds both ran: variant and baseline mean and sample std of ``key``, the
    difference of the means, and that difference in units of its standard error
    (``z_<key>``). The pile seed fixes the initial state, but the runs are chaotic: the
    same pile gives trajectories that part within milliseconds, so the seeds are treated
    as independent samples of each setting rather than as pairs."""
    var = np.array([r[key] for r in rows])
    base = np.array([r["base_" + key] for r in rows])
    n = len(rows)
    sd = (lambda a: float(np.std(a, ddof=1))) if n > 1 else (lambda a: math.nan)
    out = {
        f"mean_{key}": float(var.mean()) if n else math.nan,
        f"std_{key}": sd(var),
        f"base_mean_{key}": float(base.mean()) if n else math.nan,
        f"base_std_{key}": sd(base),
    }
    out[f"mean_diff_{key}"] = out[f"mean_{key}"] - out[f"base_mean_{key}"]
    se = (
        math.sqrt((out[f"std_{key}"] ** 2 + out[f"base_std_{key}"] ** 2) / n) if n > 1 else math.nan
    )
    out[f"z_{key}"] = out[f"mean_diff_{key}"] / se if se > 0 else math.nan
    return out


def markdown(result: dict) -> str:
    def f(x, fmt=".3f"):
        return "—" if x != x else format(x, fmt)

    std = result["baseline_seed_std"]
    lines = [
        "Baseline: the built-in default (representative N = 10, held drag, 0.5 mm, dt_CFD "
        "3.33e-6 s). Baseline seed std over its seeds: DF "
        f"{f(std['df_exit'])}, FPF {f(std['fpf_exit'])}.",
        "",
        "| variant | seed | DF of what left (base) | FPF of what left (base) | "
        "DF inside at 1/2/3 ms (base) | API exited at the last common output (base) | stop [ms] (base) | "
        "s per simulated ms (base) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, v in result["variants"].items():
        for r in v["seeds"]:
            di = "/".join(f(x, ".2f") for x in r["df_inside"][:3])
            bdi = "/".join(f(x, ".2f") for x in r["base_df_inside"][:3])
            lines.append(
                f"| {name} | {r['seed']} | {f(r['df_exit'])} ({f(r['base_df_exit'])}) | "
                f"{f(r['fpf_exit'])} ({f(r['base_fpf_exit'])}) | {di} ({bdi}) | "
                f"{f(r['api_exited'][-1], '.2f')} ({f(r['base_api_exited'][-1], '.2f')}) | "
                f"{r['stop_ms']:.0f} ({r['base_stop_ms']:.0f}) | "
                f"{r['wall_s_per_simulated_ms']:.0f} ({r['base_wall_s_per_simulated_ms']:.0f}) |"
            )
    lines += [
        "",
        "| variant | what | seeds | DF of what left: variant / base (mean ± std) | "
        "difference [standard errors] | FPF of what left: variant / base | difference |",
        "|---|---|---|---|---|---|---|",
    ]
    for name, v in result["variants"].items():
        n = sum(1 for r in v["seeds"] if r["df_exit"] == r["df_exit"])
        cells = []
        for k in ("df_exit", "fpf_exit"):
            cells.append(
                f"{f(v['mean_' + k])} ± {f(v['std_' + k])} / "
                f"{f(v['base_mean_' + k])} ± {f(v['base_std_' + k])}"
            )
            cells.append(f"{f(v['mean_diff_' + k], '+.3f')} [{f(v['z_' + k], '+.1f')}]")
        lines.append(f"| {name} | {v['what']} | {n} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def figure(result: dict, path: str) -> None:
    """API exited and DF inside against time, baseline and every variant, one line per run
    (each run to its own stop)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2))
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    base_done = set()
    for i, (name, v) in enumerate(result["variants"].items()):
        for j, r in enumerate(v["seeds"]):
            for ax, key in zip(axes, ("api_exited", "df_inside"), strict=True):
                s = r["series"]
                label = name if j == 0 else None
                ax.plot(s["t_ms"], s[key], "-o", ms=3, color=colours[i % 10], label=label)
                if (key, r["seed"]) not in base_done:  # one baseline line per seed
                    b = r["base_series"]
                    label = "baseline (held, 0.5 mm, K 631)" if not base_done else None
                    ax.plot(b["t_ms"], b[key], "--", color="k", lw=0.9, label=label)
                    base_done.add((key, r["seed"]))
    axes[0].set_ylabel("API exited / dose")
    axes[1].set_ylabel("DF of the API inside the device")
    for ax in axes:
        ax.set_xlabel("time [ms]")
        ax.grid(alpha=0.3)
    if base_done:
        axes[0].legend(fontsize=8)
    fig.suptitle("Inhaler sensitivity (built-in dose, N = 10): one line per pile seed and setting")
    fig.tight_layout()
    fig.savefig(path + ".tmp.png", dpi=120)
    os.replace(path + ".tmp.png", path)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--variants", nargs="+", choices=list(VARIANTS), default=list(VARIANTS))
    ap.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2], help="pile seeds")
    ap.add_argument("--jobs", type=int, default=1, help="runs at once (>= 1)")
    ap.add_argument("--baseline", default="experiments/results/inhaler_methods")
    ap.add_argument("--out", default="experiments/results/inhaler_sensitivity")
    ap.add_argument("--table-only", action="store_true", help="no runs: compare what finished")
    args = ap.parse_args(argv)
    if args.jobs < 1:
        ap.error(f"--jobs must be >= 1, got {args.jobs}")
    base0 = load_run(run_dir(args.baseline, min(args.seeds)))
    if base0 is None:
        ap.error(
            f"no finished baseline run in {run_dir(args.baseline, min(args.seeds))}: run "
            f"`python experiments/inhaler_methods.py --runs representative:10` first"
        )
    from jaxdpi.io.atomic import atomic_write_text

    os.makedirs(args.out, exist_ok=True)
    failed = []
    if not args.table_only:
        for name in args.variants:
            root = os.path.join(args.out, name)
            os.makedirs(root, exist_ok=True)
            toml = os.path.join(root, "variant.toml")
            atomic_write_text(toml, variant_toml(name, base0["summary"]["dt_cfd"]))
            argv_m = ["--runs", "representative:10", "--seeds", *map(str, args.seeds)]
            argv_m += ["--jobs", str(args.jobs), "--config", toml, "--out", root]
            if methods.main(argv_m) != 0:
                failed.append(name)
    result = compare(args.baseline, args.out, args.variants, args.seeds)
    md = markdown(result)
    print(md)
    atomic_write_text(os.path.join(args.out, "table.md"), md)
    atomic_write_text(os.path.join(args.out, "table.json"), json.dumps(result, indent=1) + "\n")
    figure(result, os.path.join(args.out, "sensitivity.png"))
    if failed:
        print(f"[sensitivity] variants with failed runs: {', '.join(failed)}")
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
