"""Laminar pipe-flow validation cases of the gas solver, measured against Hagen–Poiseuille.

Each function builds one case, runs it to a steady state and returns its errors; the
tests assert on them and the experiments tabulate them (``experiments/gas_poiseuille.py``,
``gas_poiseuille_inlet.py``, ``gas_diagonal_pipe.py``; GAS_VALIDATION_NOTES.md):

* :func:`periodic_pipe_errors`: periodic round pipe along x driven by a body force;
* :func:`inlet_pipe`: straight pipe behind the screen-haler's uniform inlet and outlet;
* :func:`diagonal_pipe_case`: periodic round pipe along the lattice diagonal (1, 1, 1)/√3.

Reference for all three (F. M. White, *Viscous Fluid Flow*, 3rd ed., §3-3.3): for a
body acceleration G along a pipe of radius R, u(r) = G (R² − r²)/(4ν), u_c = G R²/(4ν),
Q = π G R⁴/(8ν); for an imposed bulk speed U, u_c = 2U and −dp/dx = 32 μ U / D².

Every case uses D = 1 m and ν = 0.01 m²/s (:data:`D`, :data:`NU`). No files are
written; ``log`` callables receive one summary line where a function takes one.
"""

from __future__ import annotations

import math
import time

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from jaxdpi.cfd import _diagnostics
from jaxdpi.cfd import _geometry as geo
from jaxdpi.cfd._setup import diagonal_pipe, periodic_pipe, safe_time_step, straight_pipe
from jaxdpi.cfd._step import GasForcing, advance_jit, init_state, step

__all__ = ["D", "NU", "diagonal_pipe_case", "inlet_pipe", "periodic_pipe_errors"]

D, NU = 1.0, 0.01  # pipe diameter [m], kinematic viscosity [m²/s]
R = D / 2

# periodic pipe: Re = 100 on the bulk speed
PERIODIC_RE = 100.0
PERIODIC_U_C = 2 * (PERIODIC_RE * NU / D)  # centreline speed [m/s]
PERIODIC_G = 4 * NU * PERIODIC_U_C / R**2  # body acceleration that gives u_c [m/s²]

# inlet pipe: ρ = 1 kg/m³, U = 1 m/s (Re = 100), entrance length ≈ 0.06 Re D = 6 D
INLET_RHO, INLET_U = 1.0, 1.0
INLET_LENGTH = 15.0  # in D
INLET_WINDOW = (10.0, 14.0)  # developed part, in D


def periodic_pipe_dt(cells_across: int, dt_factor: float = 1.0) -> float:
    """Step of :func:`periodic_pipe_errors` [s]: ``dt_factor`` × min(0.4 h/u_c, 0.15 h²/ν)."""
    h = D / cells_across
    return dt_factor * min(0.4 * h / PERIODIC_U_C, 0.15 * h * h / NU)


def periodic_pipe_errors(cells_across: int, dt_factor: float = 1.0) -> tuple[float, float]:
    """(centreline error, pressure-drop error) of the developed periodic pipe flow at Re = 100.

    The pipe (:func:`jaxdpi.cfd.periodic_pipe`, ``cells_across`` cells per D) starts at
    rest and runs 2 R²/ν under the body acceleration that gives u_c = 2 m/s (the slowest
    mode decays like exp(−5.78 ν t / R²), so < 1e-5 is left). The centreline speed is the
    mean of the four x-faces around the axis; the pressure-drop error is that of the
    Δp = 8 μ L Q / (π R⁴) which would drive the measured flux Q, against G. Both relative.

    ``dt_factor`` scales the default step (Courant 0.4 on u_c,
    :func:`periodic_pipe_dt`); the steady state must not depend on it (the wall
    penalisation time is fixed, :func:`jaxdpi.cfd._setup.wall_time`).
    """
    h = D / cells_across
    dt = periodic_pipe_dt(cells_across, dt_factor)
    params = periodic_pipe(D, cells_across, nu=NU, rho=1.0, dt=dt)
    cfg = params.config
    state = init_state(params)
    force = tuple(jnp.full(cfg.face_shape(d), PERIODIC_G if d == 0 else 0.0) for d in range(3))
    forcing = GasForcing(eps=state.eps, force=force)
    n_steps = int(2.0 * R**2 / NU / dt)
    run = jax.jit(lambda s: jax.lax.fori_loop(0, n_steps, lambda i, s: step(params, s, forcing), s))
    ux = np.asarray(run(state).u[0])[0]
    q = ux.sum() * h * h
    j = cfg.shape[1] // 2  # even cell count: centreline between four faces
    u_c = ux[j - 1 : j + 1, j - 1 : j + 1].mean()
    dp_needed = 8 * NU * q / (np.pi * R**4)  # per unit length and density
    return u_c / PERIODIC_U_C - 1, dp_needed / PERIODIC_G - 1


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
    length=INLET_LENGTH,
    window=INLET_WINDOW,
    log=print,
):
    """Developed-flow errors of the inlet/outlet pipe at ``cells_across`` cells per D.

    Straight penalised pipe (:func:`jaxdpi.cfd.straight_pipe`, D = 1 m, ``length`` in D,
    ν = 0.01 m²/s, ρ = 1 kg/m³, U = 1 m/s, Re = 100, sub-grid ``model``) from rest for
    ``t_end`` [D/U] in ``n_chunks`` equal chunks. In ``window`` [D] (the developed part)
    the centreline speed (four faces around the axis, and the r = 0 value of a fit
    u = a + b r² over r ≤ R/2) and −dp/dx (slope over the cells whose centres lie in the
    window) are compared with Hagen–Poiseuille for the imposed flux.

    Returns a dict with the centreline and pressure-gradient errors (relative), the
    change over the last chunk, the fluxes, the axis profiles and the wall time [s];
    ``log`` (``None``: silent) receives a one-line summary.
    """
    geom = geo.StraightPipe(diameter=D, length=length * D)
    params = straight_pipe(
        cells_across, geometry=geom, mean_speed=INLET_U, nu=NU, rho=INLET_RHO, model=model
    )
    dt = float(params.dt)
    per_chunk = int(math.ceil(t_end / dt / n_chunks))
    state = init_state(params)
    t0 = time.perf_counter()
    history = []
    for _ in range(n_chunks):
        state = advance_jit(params, state, per_chunk)
        jax.block_until_ready(state.u)
        history.append((float(state.t),) + _window_values(params, state, window))
    wall = time.perf_counter() - t0
    u_c, grad, u_fit = history[-1][1:]
    u_prev, g_prev, _ = history[-2][1:]
    diag = _diagnostics.inlet_outlet(params, state)
    uc_exact = 2 * INLET_U
    grad_exact = 32 * INLET_RHO * NU * INLET_U / D**2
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
        "q_imposed": INLET_U * np.pi * D**2 / 4,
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


def _diagonal_axial_samples(params):
    """(component, flat mask of faces with r ≤ R/2, r² there) for the fit."""
    cfg = params.config
    n, h = cfg.shape[0], cfg.spacing
    sdf = geo.diagonal_pipe_sdf(0.0, n * h, (0.5 * n * h,) * 3)
    out = []
    for d in range(3):
        r = sdf(*geo.face_coords(cfg, d))
        out.append((r <= 0.5 * R, r**2))
    return out


def _diagonal_measure(params, state, samples):
    """(flux Q per pipe length, fitted centreline a, curvature b) of the diagonal pipe."""
    cfg = params.config
    n, h = cfg.shape[0], cfg.spacing
    u = [np.asarray(c) for c in state.u]
    q = h * h * sum(c.sum() for c in u) / (3 * n)
    ua = np.concatenate([np.sqrt(3.0) * u[d][m] for d, (m, _) in enumerate(samples)])
    r2 = np.concatenate([rr[m] for (m, rr) in samples])
    a, b = np.linalg.lstsq(np.stack([np.ones_like(r2), r2], 1), ua, rcond=None)[0]
    return float(q), float(a), float(b)


def diagonal_pipe_case(cells, re, advection, time_scheme, dt_factor=0.9, log=print):
    """Steady Poiseuille flow in the pipe along (1, 1, 1)/√3 (:func:`jaxdpi.cfd.diagonal_pipe`).

    ``cells`` per D, Reynolds number ``re`` on the bulk speed, the ``advection`` and
    ``time_scheme`` of the solver, the step ``dt_factor`` × its safe step at u_c. Starts
    from the analytic profile, driven by G along the axis; runs until the flux changes
    by < 1e-7 relative per 0.05 R²/ν, at most 3 R²/ν.

    Returns a dict (one row of the experiment's table): the flux error Q/Q_exact − 1
    (Q = ∫ u·e dV per pipe length in the box), the centreline error from a
    least-squares fit u_ax = a + b r² over the faces with r ≤ R/2, the effective-radius
    offsets (R_Q − R)/h with R_Q = R (Q/Q_exact)^(1/4) and (R_c − R)/h with
    R_c = R (a/u_c)^(1/2), ``converged``, the step data and the wall time [s]. ``log``
    receives a one-line summary.
    """
    u_mean = re * NU / D
    g = 8 * NU * u_mean / R**2
    u_c, q_exact = 2 * u_mean, np.pi * g * R**4 / (8 * NU)
    h = D / cells
    kw = {"advection": advection, "time_scheme": time_scheme}
    safe = safe_time_step(h, np.full(3, u_c / np.sqrt(3)), NU, **kw)
    params = diagonal_pipe(D, cells, nu=NU, peak_speed=u_c, dt=dt_factor * safe, **kw)
    cfg = params.config
    samples = _diagonal_axial_samples(params)
    sdf = geo.diagonal_pipe_sdf(0.0, cfg.shape[0] * h, (0.5 * cfg.shape[0] * h,) * 3)
    u0 = []
    for d in range(3):
        r = sdf(*geo.face_coords(cfg, d))
        u0.append(np.maximum(0.0, g * (R**2 - r**2) / (4 * NU)) / np.sqrt(3.0))
    state = init_state(params, u0)
    force = tuple(np.full(cfg.face_shape(d), g / np.sqrt(3.0)) for d in range(3))
    forcing = GasForcing(eps=state.eps, force=force)
    dt = float(params.dt)
    chunk = max(1, int(round(0.05 * R**2 / NU / dt)))

    @eqx.filter_jit
    def advance(s):
        return jax.lax.fori_loop(0, chunk, lambda i, s: step(params, s, forcing), s)

    t0, q_old, steps = time.time(), None, 0
    while steps * dt < 3 * R**2 / NU:
        state = advance(state)
        steps += chunk
        q, a, b = _diagonal_measure(params, state, samples)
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
