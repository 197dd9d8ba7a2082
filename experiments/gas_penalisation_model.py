"""Steady 2-D model of the penalised pipe wall: where does the no-slip surface sit?

Fully developed laminar flow in a round pipe along x has u = u_x(y, z) only:
advection vanishes and the projection does nothing, so the 3-D step's steady
state solves, on the x-face cross-section of the MAC grid,

    ν ∇²_h u − K(χ) u + G = 0,    K = χ/(η + τ_w (1 − χ)) + χ₂/(η + τ_w (1 − χ₂)),

with ∇²_h the 5-point Laplacian (zero velocity on the box walls), χ the
linear-ramp indicator of ``jaxdpi.cfd._geometry.smooth_indicator`` on the
face centres and χ₂ = clip(2χ − 1, 0, 1) the second penalisation pass of
``jaxdpi.cfd._step.step``. The flux Q gives the effective radius
R_Q = (8 ν Q / (π G))^¼ (Hagen–Poiseuille), and (R_Q − R)/h is the wall
offset in cells. Only the dimensionless κ = ν τ_w / h² matters.

What it is for:

1. ``--check``: with τ_w = Δt (the former rule) it reproduces the offsets the
   3-D solver measured (experiments/results/gas_poiseuille_tau_dt*.json,
   recorded before this model was written), so the model is the 3-D steady state;
2. ``--calibrate``: the offset averaged over random positions of the pipe
   axis in the cell (where the wall cuts the grid) as a function of κ; the
   default ``WALL_VISCOUS_NUMBER`` is the κ where it is ≈ 0;
3. ``--predict``: the offsets and pressure-drop errors for 8–64 cells across
   with the current rule ``jaxdpi.cfd._setup.wall_time``.

Usage: python experiments/gas_penalisation_model.py [--check] [--calibrate] [--predict]
"""

from __future__ import annotations

import argparse
import json
import os

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

RESULTS = os.path.join(os.path.dirname(__file__), "results")


def ramp_indicator(cells_across, margin_cells=2, axis_shift=(0.0, 0.0)):
    """χ on the x-faces of a pipe ``cells_across`` cells wide, h = 1.

    Returns an (n, n) array, n = cells_across + 2 margin_cells; the pipe axis
    is at the box centre plus ``axis_shift`` (in cells).
    """
    n = int(cells_across + 2 * margin_cells)
    c = np.arange(n) - n / 2 + 0.5
    y, z = np.meshgrid(c - axis_shift[0], c - axis_shift[1], indexing="ij")
    phi = np.hypot(y, z) - cells_across / 2
    return np.clip(0.5 + phi, 0.0, 1.0)


def wall_offset(kappa, cells_across, axis_shift=(0.0, 0.0), eta_over_tau=1e-6):
    """(R_Q − R)/h of the steady penalised pipe for κ = ν τ_w / h²."""
    chi = ramp_indicator(cells_across, axis_shift=axis_shift)
    n = chi.shape[0]
    chi2 = np.clip(2 * chi - 1, 0.0, 1.0)
    eta = eta_over_tau * kappa
    k = chi / (eta + kappa * (1 - chi)) + chi2 / (eta + kappa * (1 - chi2))
    ones = np.ones(n)
    lap1 = sp.diags([ones[:-1], -2 * ones, ones[:-1]], [-1, 0, 1])
    eye = sp.identity(n)
    a = sp.kron(lap1, eye) + sp.kron(eye, lap1) - sp.diags(k.ravel())
    u = spla.spsolve(a.tocsc(), -np.ones(n * n))  # ν = G = h = 1
    r_q = (8 * u.sum() / np.pi) ** 0.25
    return r_q - cells_across / 2


def pressure_drop_error(offset, cells_across):
    """Relative pressure-drop error for a measured flux at offset (R_Q − R)/h."""
    return (1 + 2 * offset / cells_across) ** 4 - 1


def recorded_nu_dt_over_h2(row, dt_factor):
    """ν Δt/h² of a run of experiments/gas_poiseuille.py (Courant 0.4 on u_c = 2 m/s,
    ν = 0.01 m²/s, D = 1 m), for rows written before the field was recorded."""
    h = 1.0 / row["cells_across"]
    return dt_factor * min(0.4 * h / 2.0, 0.15 * h * h / 0.01) * 0.01 / h**2


def check(paths):
    """Model against the 3-D runs recorded with τ_w = Δt (ν Δt/h² per row)."""
    rows = []
    for path in paths:
        with open(path) as f:
            for row in json.load(f):
                factor = row.get("dt_factor", 0.5 if "half" in os.path.basename(path) else 1.0)
                row.setdefault("nu_dt_over_h2", recorded_nu_dt_over_h2(row, factor))
                rows.append(row)
    print("cells  nu*dt/h^2  3-D offset  model offset")
    worst = 0.0
    for row in rows:
        model = wall_offset(row["nu_dt_over_h2"], row["cells_across"])
        worst = max(worst, abs(model - row["r_flux_minus_r_over_h"]))
        print(
            f"{row['cells_across']:5d}  {row['nu_dt_over_h2']:.4f}     "
            f"{row['r_flux_minus_r_over_h']:+.4f}     {model:+.4f}"
        )
    print(f"largest |model - 3-D| = {worst:.4f} h")
    return worst


def calibrate(kappas, cells=(16, 32), n_shifts=16, seed=0):
    """Offset averaged over random axis positions, per κ and grid."""
    rng = np.random.default_rng(seed)
    shifts = rng.uniform(-0.5, 0.5, (n_shifts, 2))
    out = {}
    for kappa in kappas:
        means = [float(np.mean([wall_offset(kappa, c, tuple(s)) for s in shifts])) for c in cells]
        spread = [
            float(np.std([wall_offset(kappa, c, tuple(s)) for s in shifts[:8]])) for c in cells
        ]
        out[kappa] = means
        text = ", ".join(
            f"{c} cells {m:+.4f} (std {s:.3f})"
            for c, m, s in zip(cells, means, spread, strict=True)
        )
        print(f"kappa {kappa:.3f}: mean offset {text}")
    return out


def predict(cells_list, re_centre=200.0):
    """Offsets under ``wall_time`` for a pipe with centreline cell Reynolds U_c h/ν = re/cells."""
    from jaxdpi.cfd._setup import wall_time

    rows = []
    for cells in cells_list:
        h, nu = 1.0 / cells, 1.0
        viscous_only = wall_time(h, nu) * nu / h**2
        with_speed = wall_time(h, nu, re_centre * nu) * nu / h**2  # U_c D/ν = re, D = 1
        for label, kappa in (("viscous", viscous_only), ("min(visc, adv)", with_speed)):
            o = wall_offset(kappa, cells)
            rows.append((cells, label, kappa, o, pressure_drop_error(o, cells)))
            print(
                f"{cells:3d} cells, {label:15s} kappa {kappa:.4f}: offset {o:+.4f} h, "
                f"pressure drop {100 * pressure_drop_error(o, cells):+.2f} %"
            )
    return rows


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true")
    ap.add_argument("--calibrate", action="store_true")
    ap.add_argument("--predict", action="store_true")
    ap.add_argument(
        "--recorded",
        nargs="+",
        default=[
            os.path.join(RESULTS, "gas_poiseuille_tau_dt.json"),
            os.path.join(RESULTS, "gas_poiseuille_tau_dt_half.json"),
        ],
    )
    args = ap.parse_args(argv)
    if not (args.check or args.calibrate or args.predict):
        args.check = args.calibrate = args.predict = True
    if args.check:
        check(args.recorded)
    if args.calibrate:
        calibrate([0.02, 0.025, 0.03, 0.035, 0.04])
    if args.predict:
        predict([8, 12, 16, 20, 24, 32, 48, 64])


if __name__ == "__main__":
    main()
