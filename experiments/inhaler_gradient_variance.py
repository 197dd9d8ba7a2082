"""Is the derivative of a smooth DF/FPF wrt ln A through a coupled inhaler rollout
usable? Its scatter across microstates against the rollout length and the surrogate
width, and whether it is the derivative of the function evaluated (issue 12).

Start: the last checkpoint of a ``jaxdpi inhaler`` run (``RUN``), i.e. a dose in flight.
Members: that state and ``--members - 1`` copies with every particle moved by a random
``--jitter`` (m, default 1e-12: far below the ~1 nm cohesive overlaps), the microstates
of one macrostate. Each member is advanced from the checkpoint by coupled steps
(:func:`jaxdpi.coupling.coupled_step`, the inhaler's step without the exit bookkeeping,
the DEM forces first refreshed at the member's A) with the tangent d state / d ln A
carried along (``equinox.filter_jvp``; the window starts at the checkpoint, so the state
there has no tangent: a shortened differentiated window). After ``--lengths`` coupled
steps (each K DEM steps) it records, for every surrogate ``--widths`` (m,
:func:`jaxdpi.metrics.smooth_dispersion` over the API still in the DEM domain):

* the tangent d DF_s / d ln A and d FPF_s / d ln A of every member; their mean over
  members, sample std and std / |mean|; the fraction whose sign differs from the mean's;
* the central finite difference of the member-mean surrogate with ``--fd-steps`` (small:
  is the tangent the derivative of what is evaluated?; 0.2: the smoothed-in-parameter
  estimator of calibrate.smoothed_surrogate), from forward runs at ln A +- h.

Output: JSON (``--out``) with every figure, the run, the machine and the wall times; a
table on stdout.

Usage::

    jaxdpi inhaler --out /tmp/n10_5ms --end-time 5e-3      # a dose in flight at 5 ms
    python experiments/inhaler_gradient_variance.py /tmp/n10_5ms \\
        --out experiments/results/inhaler_gradient_variance.json
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import platform
import sys
import time

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

import jaxdpi  # noqa: F401  (float64)
from jaxdpi import coupling, metrics
from jaxdpi.cli import inhaler as cli
from jaxdpi.dem import integrate
from jaxdpi.io.atomic import atomic_write_text


def at_hamaker(setup, log_a):
    return eqx.tree_at(lambda q: q.dem.hamaker, setup, jnp.exp(log_a))


def refreshed(setup, state):
    """``state`` with its DEM forces recomputed for ``setup``'s parameters."""
    dem = integrate.refresh_forces(
        setup.dem, setup.dem_config, setup.walls, state.dem, setup.dt_dem
    )
    return eqx.tree_at(lambda s: s.dem, state, dem)


def float_zeros(tree):
    """Zero tangents for the inexact array leaves of ``tree``, None elsewhere."""
    return jax.tree.map(lambda x: jnp.zeros_like(x) if eqx.is_inexact_array(x) else None, tree)


def make_steps(setup):
    """Compiled ``(log_a, state, tangent) -> (state, tangent)`` (one coupled step, jvp)
    and ``(log_a, state) -> state`` (one coupled step, forward)."""

    def one(log_a, s):
        return coupling.coupled_step(at_hamaker(setup, log_a), s)

    @eqx.filter_jit
    def step_jvp(log_a, s, ts):
        return eqx.filter_jvp(one, (log_a, s), (jnp.ones(()), ts))

    return step_jvp, eqx.filter_jit(one)


def make_observable(widths):
    """``state -> (n_widths, 2)`` smooth (DF, FPF) over the active API, and its jvp."""

    def obs(s):
        p = s.dem.particles
        rows = []
        for w in widths:
            sd = metrics.smooth_dispersion(
                p.x, p.radius, p.species, s.primaries, w, active=p.active
            )
            rows.append(jnp.stack([sd.df, sd.fpf]))
        return jnp.stack(rows)

    @eqx.filter_jit
    def obs_jvp(s, ts):
        return eqx.filter_jvp(obs, (s,), (ts,))

    return eqx.filter_jit(obs), obs_jvp


def jittered(state, jitter, seed):
    if seed == 0:
        return state
    x = state.dem.particles.x
    dx = jitter * jax.random.normal(jax.random.PRNGKey(seed), x.shape, x.dtype)
    return eqx.tree_at(lambda s: s.dem.particles.x, state, x + dx)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("run", help="a `jaxdpi inhaler` output folder with a checkpoint")
    ap.add_argument("--members", type=int, default=6)
    ap.add_argument("--jitter", type=float, default=1e-12, help="m")
    ap.add_argument("--lengths", type=int, nargs="+", default=[1, 3, 10, 30])
    ap.add_argument("--widths", type=float, nargs="+", default=[1e-7, 3e-7, 1e-6])
    ap.add_argument("--fd-steps", type=float, nargs="+", default=[1e-3, 0.2])
    ap.add_argument(
        "--rolling-model",
        choices=("cdt", "epsd2", "none"),
        help="rolling friction in the differentiated window (default: the run's own); "
        "cdt's torque direction omega_rel/|omega_rel| is singular for API at rest",
    )
    ap.add_argument("--out", default="experiments/results/inhaler_gradient_variance.json")
    args = ap.parse_args(argv)
    if args.members < 2:
        ap.error("--members must be >= 2 (a scatter needs two)")
    try:
        run = cli.load_saved_run(args.run)
    except FileNotFoundError as exc:
        ap.error(str(exc))
    setup, start = run.setup, run.state.coupled
    if args.rolling_model:
        setup = dataclasses.replace(
            setup,
            dem_config=dataclasses.replace(setup.dem_config, rolling_model=args.rolling_model),
        )
    log_a0 = math.log(float(setup.dem.hamaker))
    lengths = sorted(set(args.lengths))
    t_start = float(start.dem.time)
    k_sub = setup.config.substeps
    print(
        f"start t = {1e3 * t_start:.3f} ms, {start.dem.particles.x.shape[0]} particles, "
        f"A = {math.exp(log_a0):.3g} J, rolling model {setup.dem_config.rolling_model}, "
        f"coupled step = {k_sub} DEM steps of "
        f"{float(setup.dt_dem):.3g} s; lengths {lengths} coupled steps",
        flush=True,
    )
    step_jvp, step = make_steps(setup)
    obs, obs_jvp = make_observable(args.widths)
    t0 = time.perf_counter()
    tangents = np.zeros((args.members, len(lengths), len(args.widths), 2))
    values = np.zeros_like(tangents)
    for m in range(args.members):
        la = jnp.asarray(log_a0)
        s = refreshed(at_hamaker(setup, la), jittered(start, args.jitter, m))
        ts = float_zeros(s)
        done = 0
        for i, n in enumerate(lengths):
            while done < n:
                s, ts = step_jvp(la, s, ts)
                done += 1
            v, dv = obs_jvp(s, ts)
            values[m, i], tangents[m, i] = np.asarray(v), np.asarray(dv)
        print(f"member {m}: tangents done ({time.perf_counter() - t0:.0f} s)", flush=True)
    t_jvp = time.perf_counter() - t0
    # forward runs at ln A +- h for the finite differences of the member mean
    t0 = time.perf_counter()
    shifted = {}
    for h in args.fd_steps:
        for sign in (-1, 1):
            la = jnp.asarray(log_a0 + sign * h)
            acc = np.zeros((args.members, len(lengths), len(args.widths), 2))
            for m in range(args.members):
                s = refreshed(at_hamaker(setup, la), jittered(start, args.jitter, m))
                done = 0
                for i, n in enumerate(lengths):
                    while done < n:
                        s = step(la, s)
                        done += 1
                    acc[m, i] = np.asarray(obs(s))
            shifted[(h, sign)] = acc
        print(f"finite differences h = {h}: done ({time.perf_counter() - t0:.0f} s)", flush=True)
    t_fd = time.perf_counter() - t0
    rows = []
    for i, n in enumerate(lengths):
        for j, w in enumerate(args.widths):
            for q, name in enumerate(("df", "fpf")):
                d = tangents[:, i, j, q]
                mean, std = float(d.mean()), float(d.std(ddof=1))
                row = {
                    "coupled_steps": n,
                    "window_s": n * float(setup.config.substeps) * float(setup.dt_dem),
                    "width_m": w,
                    "quantity": name,
                    "value_mean": float(values[:, i, j, q].mean()),
                    "tangent_mean": mean,
                    "tangent_std": std,
                    "tangent_cv": std / abs(mean) if mean else float("inf"),
                    "wrong_sign_fraction": float(np.mean(np.sign(d) != np.sign(mean))),
                    "tangents": d.tolist(),
                }
                for h in args.fd_steps:
                    up, dn = shifted[(h, 1)][:, i, j, q], shifted[(h, -1)][:, i, j, q]
                    per = (up - dn) / (2 * h)
                    row[f"fd_h{h:g}_mean"] = float(per.mean())
                    row[f"fd_h{h:g}_std"] = float(per.std(ddof=1))
                rows.append(row)
    print()
    head = f"{'steps':>5} {'window us':>9} {'width m':>8} {'q':>3} {'value':>7} {'tangent':>10} {'std':>9} {'cv':>7} {'wrong':>5}"
    head += "".join(f" {'FD h=' + format(h, 'g'):>10} {'std':>9}" for h in args.fd_steps)
    print(head)
    for r in rows:
        line = (
            f"{r['coupled_steps']:>5} {1e6 * r['window_s']:>9.2f} {r['width_m']:>8.1e} "
            f"{r['quantity']:>3} {r['value_mean']:>7.4f} {r['tangent_mean']:>10.3e} "
            f"{r['tangent_std']:>9.2e} {r['tangent_cv']:>7.2f} {r['wrong_sign_fraction']:>5.2f}"
        )
        for h in args.fd_steps:
            line += f" {r[f'fd_h{h:g}_mean']:>10.3e} {r[f'fd_h{h:g}_std']:>9.2e}"
        print(line)
    result = {
        "run": os.path.abspath(args.run),
        "start_time_s": t_start,
        "hamaker_J": math.exp(log_a0),
        "members": args.members,
        "rolling_model": setup.dem_config.rolling_model,
        "jitter_m": args.jitter,
        "substeps": int(k_sub),
        "dt_dem_s": float(setup.dt_dem),
        "rows": rows,
        "wall_s_tangents": t_jvp,
        "wall_s_forward": t_fd,
        "machine": f"{platform.node()} {platform.machine()} {os.cpu_count()} CPUs, JAX {jax.__version__} {jax.default_backend()}",
        "load_average": os.getloadavg(),
        "command": "python experiments/inhaler_gradient_variance.py "
        + " ".join(argv if argv is not None else sys.argv[1:]),
    }
    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    atomic_write_text(args.out, json.dumps(result, indent=2) + "\n")
    print(f"\nresults: {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
