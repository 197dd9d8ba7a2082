"""Hagen–Poiseuille flow behind a uniform inlet in a penalised round pipe (Re = 100).

A straight pipe (D = 1 m, length 10 D along x, ν = 0.01 m²/s, ρ = 1 kg/m³,
bulk speed U = 1 m/s, so Re = U D / ν = 100) is built with the screen-haler's
boundary machinery (:func:`jaxdpi.cfd.straight_pipe`): a uniform-velocity
inlet on the open part of the x = 0 box face, the zero-gradient / p = 0
outlet at x = 10 D, the pipe wall as the penalised indicator. The gas starts
at rest, the inlet ramps up over 10 steps, and the run lasts ``--t-end``
(default 40 D/U: 4 flow-through times, ≈ 9 time constants R²/(5.78 ν) of the
slowest viscous mode).

Entrance length ≈ 0.06 Re D = 6 D (Durst et al., J. Fluids Eng. 127 (2005)
1154: 5.8 D at Re = 100), so the developed window is x ∈ [7 D, 9 D]. There the
centreline speed and the axial pressure gradient are compared with the
Hagen–Poiseuille solution for the imposed flux (e.g. F. M. White, *Viscous
Fluid Flow*, 3rd ed., §3-3.3): u_c = 2 U, −dp/dx = 32 μ U / D².

* centreline speed: mean over the window's x-faces of the four face values
  around the axis (the axis falls between four faces);
* pressure gradient: least-squares slope of the mean of the four cells
  around the axis, over the cells whose centres lie in the window.

Also recorded: u_c(x) and p(x) along the axis, and the relative change of
the window values over the last 10 % of the run (steadiness).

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

RESULTS = os.path.join(os.path.dirname(__file__), "results")
D, LENGTH, NU, RHO, U = 1.0, 10.0, 0.01, 1.0, 1.0
WINDOW = (7.0, 9.0)  # developed part, in D (entrance length ≈ 6 D)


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


def _window_values(params, state):
    x_f, ux, x_c, p = _axis_profiles(params, state)
    lo, hi = WINDOW[0] * D, WINDOW[1] * D
    in_f = (x_f >= lo - 1e-9) & (x_f <= hi + 1e-9)
    in_c = (x_c >= lo) & (x_c <= hi)
    u_c = float(ux[in_f].mean())
    slope = float(np.polyfit(x_c[in_c], p[in_c], 1)[0])
    return u_c, -slope


def inlet_pipe(cells_across, t_end=40.0, n_chunks=10, model="none", log=print):
    """Developed-flow errors of the inlet/outlet pipe at ``cells_across`` cells per D.

    Returns a dict with the centreline and pressure-gradient errors against
    Hagen–Poiseuille (u_c = 2U, −dp/dx = 32 μ U / D²), the steadiness over the
    last chunk, the axis profiles and the wall time.
    """
    geom = cfd.StraightPipe(diameter=D, length=LENGTH)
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
        history.append((float(state.t),) + _window_values(params, state))
    wall = time.perf_counter() - t0
    u_c, grad = history[-1][1:]
    u_prev, g_prev = history[-2][1:]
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
        "wall_s": wall,
        "centreline": u_c,
        "centreline_exact": uc_exact,
        "centreline_error": u_c / uc_exact - 1,
        "dpdx": grad,
        "dpdx_exact": grad_exact,
        "dpdx_error": grad / grad_exact - 1,
        "last_chunk_change_centreline": abs(u_c / u_prev - 1),
        "last_chunk_change_dpdx": abs(grad / g_prev - 1),
        "history": history,
        "axis_x_faces": x_f.tolist(),
        "axis_u": ux.tolist(),
        "axis_x_cells": x_c.tolist(),
        "axis_p": p.tolist(),
    }
    log(
        f"{cells_across:3d} cells across, {out['steps']} steps, {wall:.1f} s: centreline "
        f"{u_c:.4f} (error {100 * out['centreline_error']:+.2f} %), -dp/dx {grad:.5f} "
        f"(error {100 * out['dpdx_error']:+.2f} %); last-chunk change "
        f"{out['last_chunk_change_centreline']:.1e} / {out['last_chunk_change_dpdx']:.1e}"
    )
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cells", type=int, nargs="+", default=[8, 16, 24])
    ap.add_argument("--t-end", type=float, default=40.0, help="run time in D/U")
    ap.add_argument("--model", default="none")
    ap.add_argument("--out", default=os.path.join(RESULTS, "gas_poiseuille_inlet.json"))
    args = ap.parse_args(argv)
    rows = []
    for n in args.cells:
        rows.append(inlet_pipe(n, args.t_end, model=args.model, log=lambda s: print(s, flush=True)))
        os.makedirs(os.path.dirname(args.out), exist_ok=True)
        with open(args.out + ".tmp", "w") as f:
            json.dump(rows, f, indent=1)
        os.replace(args.out + ".tmp", args.out)
    return rows


if __name__ == "__main__":
    main()
