"""DF and FPF of the built-in inhaler dose by method and N, over seeds (issue 9, Fig. 6a).

Usage::

    python experiments/inhaler_methods.py [--runs full:1 representative:5 ...]
        [--seeds 0 1 2] [--jobs 2] [--out experiments/results/inhaler_methods]
        [--config FILE.toml]

Each (method, N, seed) is one whole ``jaxdpi inhaler`` run of the built-in default (plus
``--config``) in ``OUT/<method>_N<N>_s<seed>/``, its log in ``OUT/logs/<name>.log``. A run that
finished (``summary.json``) is skipped, one that was interrupted is continued with
``--resume``, so rerunning the command after a Ctrl-C loses at most one output interval
per run. ``--jobs`` runs go at once (each `jaxdpi inhaler` uses about one core).

At the end it pools the seeds of each (method, N) — mean and sample standard deviation of
DF and FPF of the API that left (``jaxdpi.plot.inhaler.grouped_runs``) — prints a table,
writes ``OUT/table.json`` and ``OUT/table.md`` and draws ``OUT/fig6_comparison.png``
through ``jaxdpi inhaler --compare``. The paper's question (Fig. 6): does the
representative approach stay within 10 % of the full run at N <= 10?
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

DEFAULT_RUNS = ("full:1", "representative:5", "representative:10", "representative:26", "parcel:5")


def run_name(method: str, factor: int, seed: int) -> str:
    return f"{method}_N{factor}_s{seed}"


def parse_run(text: str) -> tuple[str, int]:
    """``"representative:10"`` -> ("representative", 10)."""
    method, _, factor = text.partition(":")
    if method not in ("full", "representative", "parcel") or not factor.isdigit():
        raise argparse.ArgumentTypeError(
            f"expected METHOD:N with METHOD full, representative or parcel, got {text!r}"
        )
    return method, int(factor)


def command(method, factor, seed, out, config) -> list[str]:
    cmd = [sys.executable, "-m", "jaxdpi", "inhaler", "--out", out]
    cmd += ["--method", method, "--factor", str(factor), "--seed", str(seed)]
    if config:
        cmd += ["--config", config]
    if os.path.exists(os.path.join(out, "checkpoint.json")):
        cmd.append("--resume")
    return cmd


def run_all(jobs_list, n_jobs: int) -> list[str]:
    """Run ``[(name, cmd, out)]`` with at most ``n_jobs`` at once; names of failed runs."""
    pending, running, failed = list(jobs_list), [], []
    while pending or running:
        while pending and len(running) < n_jobs:
            name, cmd, out = pending.pop(0)
            logs = os.path.join(os.path.dirname(out), "logs")
            os.makedirs(logs, exist_ok=True)
            log = open(os.path.join(logs, name + ".log"), "a")  # noqa: SIM115 (closed below)
            print(f"[methods] start {name}: {' '.join(cmd[1:])}", flush=True)
            running.append((name, subprocess.Popen(cmd, stdout=log, stderr=log), log, time.time()))
        time.sleep(5)
        for item in list(running):
            name, proc, log, t0 = item
            if proc.poll() is None:
                continue
            log.close()
            running.remove(item)
            ok = proc.returncode == 0
            print(
                f"[methods] {name}: exit {proc.returncode} after {time.time() - t0:.0f} s",
                flush=True,
            )
            if not ok:
                failed.append(name)
    return failed


def finished_runs(out_root, runs):
    """``(method, factor, seed)`` of every finished run folder in ``out_root``
    (``<method>_N<N>_s<seed>`` with a summary.json), in the order of the default runs, then
    any other requested ``runs``, then the rest: the table covers all of them in one order,
    whichever invocation ran them."""
    import re

    found = []
    for name in os.listdir(out_root) if os.path.isdir(out_root) else ():
        m = re.fullmatch(r"([a-z]+)_N(\d+)_s(\d+)", name)
        if m and os.path.exists(os.path.join(out_root, name, "summary.json")):
            found.append((m.group(1), int(m.group(2)), int(m.group(3))))
    order = {}
    for run in [parse_run(r) for r in DEFAULT_RUNS] + list(runs):
        order.setdefault(tuple(run), len(order))
    return sorted(found, key=lambda r: (order.get((r[0], r[1]), len(order)), r[0], r[1], r[2]))


def table(out_root, runs):
    from jaxdpi.plot.inhaler import grouped_runs

    labels, summaries, dirs = [], [], []
    for method, factor, seed in finished_runs(out_root, runs):
        d = os.path.join(out_root, run_name(method, factor, seed))
        with open(os.path.join(d, "summary.json")) as f:
            s = json.load(f)
        labels.append(f"{method} N={1 if method == 'full' else factor}")
        summaries.append(s)
        dirs.append(d)
    groups = grouped_runs(labels, summaries)
    for label, g in groups.items():
        runs_here = [s for lab, s in zip(labels, summaries, strict=True) if lab == label]
        g["carriers_left"] = [s["carrier_exited_fraction"] for s in runs_here]
        g["api_left"] = [s["api_exited_fraction"] for s in runs_here]
        g["stop_time_ms"] = [1e3 * s["time"] for s in runs_here]
        g["wall_s_per_simulated_ms"] = [s["wall_s_per_simulated_ms"] for s in runs_here]
        g["particles"] = runs_here[0]["particles"]
    return groups, labels, summaries


def markdown(groups) -> str:
    def pm(g, k):
        m, s = g[k], g[k + "_std"]
        return f"{m:.3f}" + (f" ± {s:.3f}" if s == s else "")

    rows = [
        "| method | particles | runs | DF of what left | FPF of what left | carriers / API left at the stop | stop [ms] | s per simulated ms |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for label, g in groups.items():
        left = ", ".join(
            f"{c:.2f} / {a:.2f}" for c, a in zip(g["carriers_left"], g["api_left"], strict=True)
        )
        stop = ", ".join(f"{t:.0f}" for t in g["stop_time_ms"])
        cost = ", ".join(f"{w:.0f}" for w in g["wall_s_per_simulated_ms"])
        rows.append(
            f"| {label} | {g['particles']} | {g['n']} | {pm(g, 'df_exit')} | "
            f"{pm(g, 'fpf_exit')} | {left} | {stop} | {cost} |"
        )
    return "\n".join(rows) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "--runs",
        nargs="+",
        type=parse_run,
        default=[parse_run(r) for r in DEFAULT_RUNS],
        help="METHOD:N pairs (default: %(default)s)",
    )
    ap.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2], help="pile seeds")
    ap.add_argument("--jobs", type=int, default=2, help="runs at once (>= 1)")
    ap.add_argument("--config", default=None, help="TOML on top of the built-in default")
    ap.add_argument("--out", default="experiments/results/inhaler_methods")
    ap.add_argument(
        "--table-only", action="store_true", help="no runs: tabulate every finished run in OUT"
    )
    args = ap.parse_args(argv)
    if args.jobs < 1:
        ap.error(f"--jobs must be >= 1, got {args.jobs}")
    todo = []
    for seed in args.seeds:  # seed-major: every method has a run before any has two
        for method, factor in args.runs:
            name = run_name(method, factor, seed)
            out = os.path.join(args.out, name)
            if os.path.exists(os.path.join(out, "summary.json")):
                continue
            todo.append((name, command(method, factor, seed, out, args.config), out))
    failed = [] if args.table_only else run_all(todo, args.jobs)
    groups, labels, summaries = table(args.out, args.runs)
    if not groups:
        print("[methods] no finished run to tabulate")
        return 1
    md = markdown(groups)
    print(md)
    from jaxdpi.io.atomic import atomic_write_text

    atomic_write_text(os.path.join(args.out, "table.md"), md)
    atomic_write_text(os.path.join(args.out, "table.json"), json.dumps(groups, indent=1) + "\n")
    # The chart from the labels this script knows (folder names), not `jaxdpi inhaler
    # --compare`, which reads each run's inhaler.h5: only the N = 10 runs keep theirs in git.
    from jaxdpi.plot.inhaler import comparison_figure

    chart = os.path.join(args.out, "fig6_comparison.png")
    comparison_figure(labels, summaries, chart)
    print(f"[methods] {chart}")
    if failed:
        print(f"[methods] failed (see OUT/logs/): {', '.join(failed)}")
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
