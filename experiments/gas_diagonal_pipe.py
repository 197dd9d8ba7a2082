"""Laminar Poiseuille flow in a round pipe along the lattice diagonal (issue 13).

Pipe along (1, 1, 1)/√3 in a periodic cube (:func:`jaxdpi.cfd._setup.diagonal_pipe`),
driven by a body acceleration G along the axis. Analytic solution (White,
*Viscous Fluid Flow*, §3-3.3): u(r) = G (R² − r²)/(4ν), u_c = G R²/(4ν),
Q = π G R⁴/(8ν), Re = U_mean D/ν with U_mean = G R²/(8ν).

Measured, after the flow is steady (started from the analytic profile, run
until the flux changes by < 1e-7 relative per 0.05 R²/ν, at most 3 R²/ν):

* flux Q = ∫ u·e dV / (pipe length in the box), and the effective radius
  R_Q = R (Q/Q_exact)^(1/4), offset (R_Q − R)/h;
* centreline u_c from a least-squares fit u_ax = a + b r² over all faces with
  r ≤ R/2 (u_ax = u_d √3 on the faces of component d), R_c = R (a/u_c)^(1/2);
* Δt dependence: the same case at half the step (``--dt-half``).

Usage: python experiments/gas_diagonal_pipe.py --cells 8 16 --re 1 10 100 \
           --schemes van_leer:euler central:ab2 [--dt-half] [--out PATH]
"""

from __future__ import annotations

import argparse
import json
import os
import time

import equinox as eqx
import jax
import numpy as np

from jaxdpi import cfd
from jaxdpi.cfd import _geometry as geo

RESULTS = os.path.join(os.path.dirname(__file__), "results")
D, NU = 1.0, 0.01
R = D / 2


def _axial_samples(params):
    """(component, flat mask of faces with r ≤ R/2, r² there) for the fit."""
    cfg = params.config
    n, h = cfg.shape[0], cfg.spacing
    sdf = geo.diagonal_pipe_sdf(0.0, n * h, (0.5 * n * h,) * 3)
    out = []
    for d in range(3):
        r = sdf(*geo.face_coords(cfg, d))
        out.append((r <= 0.5 * R, r**2))
    return out


def measure(params, state, samples):
    cfg = params.config
    n, h = cfg.shape[0], cfg.spacing
    u = [np.asarray(c) for c in state.u]
    q = h * h * sum(c.sum() for c in u) / (3 * n)
    ua = np.concatenate([np.sqrt(3.0) * u[d][m] for d, (m, _) in enumerate(samples)])
    r2 = np.concatenate([rr[m] for (m, rr) in samples])
    a, b = np.linalg.lstsq(np.stack([np.ones_like(r2), r2], 1), ua, rcond=None)[0]
    return float(q), float(a), float(b)


def run_case(cells, re, advection, time_scheme, dt_factor=0.9, log=print):
    u_mean = re * NU / D
    g = 8 * NU * u_mean / R**2
    u_c, q_exact = 2 * u_mean, np.pi * g * R**4 / (8 * NU)
    h = D / cells
    kw = {"advection": advection, "time_scheme": time_scheme}
    safe = cfd.safe_time_step(h, np.full(3, u_c / np.sqrt(3)), NU, **kw)
    params = cfd.diagonal_pipe(D, cells, nu=NU, peak_speed=u_c, dt=dt_factor * safe, **kw)
    cfg = params.config
    samples = _axial_samples(params)
    sdf = geo.diagonal_pipe_sdf(0.0, cfg.shape[0] * h, (0.5 * cfg.shape[0] * h,) * 3)
    u0 = []
    for d in range(3):
        r = sdf(*geo.face_coords(cfg, d))
        u0.append(np.maximum(0.0, g * (R**2 - r**2) / (4 * NU)) / np.sqrt(3.0))
    state = cfd.init_state(params, u0)
    force = tuple(np.full(cfg.face_shape(d), g / np.sqrt(3.0)) for d in range(3))
    forcing = cfd.GasForcing(eps=state.eps, force=force)
    dt = float(params.dt)
    chunk = max(1, int(round(0.05 * R**2 / NU / dt)))

    @eqx.filter_jit
    def advance(s):
        return jax.lax.fori_loop(0, chunk, lambda i, s: cfd.step(params, s, forcing), s)

    t0, q_old, steps = time.time(), None, 0
    while steps * dt < 3 * R**2 / NU:
        state = advance(state)
        steps += chunk
        q, a, b = measure(params, state, samples)
        if not np.isfinite(q):
            break
        if q_old is not None and abs(q - q_old) < 1e-7 * abs(q):
            break
        q_old = q
    row = {
        "cells": cells,
        "re": re,
        "advection": advection,
        "time_scheme": time_scheme,
        "dt_factor": dt_factor,
        "box": list(cfg.shape),
        "dt": dt,
        "courant_sum": u_c * np.sqrt(3) * dt / h,
        "nu_dt_h2": NU * dt / h**2,
        "steps": steps,
        "converged": bool(q_old is not None and abs(q - q_old) < 1e-7 * abs(q)),
        "flux_err": q / q_exact - 1,
        "centre_err": a / u_c - 1,
        "r_flux_offset_h": R * ((q / q_exact) ** 0.25 - 1) / h,
        "r_centre_offset_h": R * (max(a, 0) / u_c) ** 0.5 / h - R / h,
        "wall_s": time.time() - t0,
    }
    log(
        f"n={cells:3d} Re={re:5g} {advection:8s} {time_scheme:5s} dt×{dt_factor:.3g} "
        f"box {cfg.shape[0]}³ steps {steps:6d} ΣC {row['courant_sum']:.3f} νΔt/h² "
        f"{row['nu_dt_h2']:.4f} flux {100 * row['flux_err']:+.3f} % centre "
        f"{100 * row['centre_err']:+.3f} % offset(Q) {row['r_flux_offset_h']:+.3f} h "
        f"offset(u_c) {row['r_centre_offset_h']:+.3f} h conv {row['converged']} "
        f"{row['wall_s']:.0f} s"
    )
    return row


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cells", type=int, nargs="+", default=[8, 16])
    ap.add_argument("--re", type=float, nargs="+", default=[1.0, 10.0, 100.0])
    ap.add_argument(
        "--schemes", nargs="+", default=["van_leer:euler", "van_leer:ab2", "central:ab2"]
    )
    ap.add_argument("--dt-half", action="store_true", help="also run each case at Δt/2")
    ap.add_argument("--out", default=os.path.join(RESULTS, "gas_diagonal_pipe.json"))
    args = ap.parse_args(argv)
    logf = open(os.path.splitext(args.out)[0] + ".log", "a")

    def log(msg):
        print(msg, flush=True)
        logf.write(msg + "\n")
        logf.flush()

    rows = []
    for n in args.cells:
        for re in args.re:
            for sch in args.schemes:
                adv, ts = sch.split(":")
                for f in (0.9, 0.45) if args.dt_half else (0.9,):
                    rows.append(run_case(n, re, adv, ts, f, log))
                    with open(args.out, "w") as fh:
                        json.dump(rows, fh, indent=1)


if __name__ == "__main__":
    main()
