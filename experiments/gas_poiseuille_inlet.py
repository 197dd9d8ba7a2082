"""Hagen–Poiseuille flow behind a uniform inlet in a penalised round pipe (Re = 100).

A straight pipe (D = 1 m, length ``--length`` = 15 D along x, ν = 0.01 m²/s,
ρ = 1 kg/m³, bulk speed U = 1 m/s, so Re = U D / ν = 100) is built with the
screen-haler's boundary machinery (:func:`jaxdpi.cfd.straight_pipe`): a
uniform-velocity inlet on the open part of the x = 0 box face, the
zero-gradient / p = 0 outlet at x = 15 D, the pipe wall as the penalised
indicator; van Leer advection, forward Euler, no sub-grid model (the
defaults of the screen-haler set-up, laminar). The gas starts at rest, the
inlet ramps up over 10 steps, and the run lasts ``--t-end`` (default
20 D/U: > 1 flow-through time and ≈ 4.6 time constants R²/(5.78 ν) of the
slowest viscous mode; the change of the window values over the last tenth of
the run is recorded).

Entrance length ≈ 0.06 Re D = 6 D (Durst et al., J. Fluids Eng. 127 (2005)
1154: 5.8 D at Re = 100, where the centreline speed is within 1 % of 2U), so
the window is x ∈ [10 D, 14 D] (``--window``), 1 D before the outlet. There
the centreline speed and the axial pressure gradient are compared with the
Hagen–Poiseuille solution for the imposed flux (e.g. F. M. White, *Viscous
Fluid Flow*, 3rd ed., §3-3.3): u_c = 2 U, −dp/dx = 32 μ U / D².

* centreline speed: mean over the window's x-faces of the four face values
  around the axis (the axis falls between four faces, at r = h/√2, so for a
  parabola this reads u_c (1 − h²/(2R²)): −0.78 % at 16 cells across, as in
  the periodic test); also reported: ``centreline_fit``, the r = 0 value of
  a least-squares fit u = a + b r² to the window-averaged x-faces with
  r ≤ R/2 (no sampling offset);
* pressure gradient: least-squares slope of the mean of the four cells
  around the axis, over the cells whose centres lie in the window.

Also recorded: u_c(x) and p(x) along the axis, the inlet flux and the gas
flux (faces with χ < ½) through the outlet.

Usage: python experiments/gas_poiseuille_inlet.py [--cells 8 16 24] [--out PATH]
"""

from __future__ import annotations

import argparse
import json
import math
import os
import time

import jax
import numpy as np

from jaxdpi import cfd
from jaxdpi.cfd import _diagnostics

RESULTS = os.path.join(os.path.dirname(__file__), "results")
D, NU, RHO, U = 1.0, 0.01, 1.0, 1.0
LENGTH = 15.0  # in D
WINDOW = (10.0, 14.0)  # developed part, in D (entrance length ≈ 6 D)


def _axis_profiles(params, state):
    """(x_faces, u_c(x)) and (x_cells, p(x)) on the pipe axis."""
    cfg = params.config
    h = cfg.spacing
    j = cfg.shape[1] // 2  # even cell count: axis between cells j − 1 and j
    ux = np.asarray(state.u[0])[:, j - 1 : j + 1, j - 1 : j + 1].mean(axis=(1, 2))
    p = np.asarray(state.p)[:, j - 1 : j + 1, j - 1 : j + 1].mean(axis=(1, 2))
    x_f = np.arange(cfg.shape[0] + 1) * h
    x_c = (np.arange(cfg.shape[0]) + 0.5) * h
    return x_f, ux, x_c, p


def _window_values(params, state, window):
    """(centreline speed, −dp/dx, fitted centreline speed) over ``window`` [D]."""
    x_f, ux, x_c, p = _axis_profiles(params, state)
    lo, hi = window[0] * D, window[1] * D
    in_f = (x_f >= lo - 1e-9) & (x_f <= hi + 1e-9)
    in_c = (x_c >= lo) & (x_c <= hi)
    u_c = float(ux[in_f].mean())
    slope = float(np.polyfit(x_c[in_c], p[in_c], 1)[0])
    cfg = params.config
    yc = cfg.origin[1] + (np.arange(cfg.shape[1]) + 0.5) * cfg.spacing
    r2 = (yc[:, None] ** 2 + yc[None, :] ** 2).ravel()
    u_mean = np.asarray(state.u[0])[in_f].mean(axis=0).ravel()
    near = r2 <= (0.25 * D) ** 2
    fit = np.polyfit(r2[near], u_mean[near], 1)
    return u_c, -slope, float(fit[1])


def inlet_pipe(
    cells_across,
    t_end=20.0,
    n_chunks=10,
    model="none",
    length=LENGTH,
    window=WINDOW,
    log=print,
):
    """Developed-flow errors of the inlet/outlet pipe at ``cells_across`` cells per D.

    Returns a dict with the centreline and pressure-gradient errors against
    Hagen–Poiseuille (u_c = 2U, −dp/dx = 32 μ U / D²), the change over the
    last chunk, the fluxes, the axis profiles and the wall time [s]; ``log``
    (``None``: silent) receives a one-line summary.
    """
    geom = cfd.StraightPipe(diameter=D, length=length * D)
    params = cfd.straight_pipe(
        cells_across, geometry=geom, mean_speed=U, nu=NU, rho=RHO, model=model
    )
    dt = float(params.dt)
    per_chunk = int(math.ceil(t_end / dt / n_chunks))
    state = cfd.init_state(params)
    t0 = time.perf_counter()
    history = []
    for _ in range(n_chunks):
        state = cfd.advance_jit(params, state, per_chunk)
        jax.block_until_ready(state.u)
        history.append((float(state.t),) + _window_values(params, state, window))
    wall = time.perf_counter() - t0
    u_c, grad, u_fit = history[-1][1:]
    u_prev, g_prev, _ = history[-2][1:]
    diag = _diagnostics.inlet_outlet(params, state)
    uc_exact = 2 * U
    grad_exact = 32 * RHO * NU * U / D**2
    x_f, ux, x_c, p = _axis_profiles(params, state)
    out = {
        "cells_across": cells_across,
        "shape": list(params.config.shape),
        "dt": dt,
        "steps": per_chunk * n_chunks,
        "t_end": float(state.t),
        "nu_dt_over_h2": NU * dt / params.config.spacing**2,
        "model": model,
        "length_D": length,
        "window_D": list(window),
        "wall_s": wall,
        "centreline": u_c,
        "centreline_exact": uc_exact,
        "centreline_error": u_c / uc_exact - 1,
        "centreline_fit": u_fit,
        "centreline_fit_error": u_fit / uc_exact - 1,
        "dpdx": grad,
        "dpdx_exact": grad_exact,
        "dpdx_error": grad / grad_exact - 1,
        "last_chunk_change_centreline": abs(u_c / u_prev - 1),
        "last_chunk_change_dpdx": abs(grad / g_prev - 1),
        "q_imposed": U * np.pi * D**2 / 4,
        "q_in": diag["q_in"],
        "q_out_gas": diag["q_out"],
        "history": history,
        "axis_x_faces": x_f.tolist(),
        "axis_u": ux.tolist(),
        "axis_x_cells": x_c.tolist(),
        "axis_p": p.tolist(),
    }
    if log is None:
        return out
    log(
        f"{cells_across:3d} cells across, {out['steps']} steps, {wall:.1f} s: centreline "
        f"{u_c:.4f} ({100 * out['centreline_error']:+.2f} %; fit {u_fit:.4f}, "
        f"{100 * out['centreline_fit_error']:+.2f} %), -dp/dx {grad:.5f} "
        f"({100 * out['dpdx_error']:+.2f} %); last-chunk change "
        f"{out['last_chunk_change_centreline']:.1e} / {out['last_chunk_change_dpdx']:.1e}; "
        f"q_out/q_in {out['q_out_gas'] / out['q_in']:.4f}"
    )
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cells", type=int, nargs="+", default=[8, 16, 24])
    ap.add_argument("--t-end", type=float, default=20.0, help="run time in D/U")
    ap.add_argument("--model", default="none")
    ap.add_argument("--length", type=float, default=LENGTH, help="pipe length in D")
    ap.add_argument("--window", type=float, nargs=2, default=WINDOW, help="developed part, in D")
    ap.add_argument("--out", default=os.path.join(RESULTS, "gas_poiseuille_inlet.json"))
    args = ap.parse_args(argv)
    rows = []
    for n in args.cells:
        row = inlet_pipe(
            n,
            args.t_end,
            model=args.model,
            length=args.length,
            window=tuple(args.window),
            log=lambda s: print(s, flush=True),
        )
        rows.append(row)
        os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
        with open(args.out + ".tmp", "w") as f:
            json.dump(rows, f, indent=1)
        os.replace(args.out + ".tmp", args.out)
    return rows


if __name__ == "__main__":
    main()
