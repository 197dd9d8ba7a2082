"""Hagen–Poiseuille refinement study in the penalised round pipe (Re = 100).

Records the centreline-velocity and pressure-drop errors against the
analytic solution (White, *Viscous Fluid Flow*, §3-3.3) for 8–24 cells
across, in experiments/results/gas_poiseuille.json, together with the
effective radii they imply, in units of the cell size h:

* ``r_flux``: the radius of the exact pipe carrying the measured flux at the
  same body force, R_Q = R (Q/Q_exact)^(1/4) = R (1 + pressure-drop error)^(1/4);
* ``r_centre``: from the centreline speed, R_c = R (1 + centreline error)^(1/2);
* ``r_area``: the area-equivalent radius of the indicator itself,
  sqrt(Σ(1 − χ) h² / π) over a cross-section of the x-faces (geometry only).

An interface of about one cell would give R_eff − R = c h with a fixed c, so
the relative errors would shrink ∝ h; the offsets in units of h show whether
c is fixed or depends on how the circle cuts the grid.

The case is :func:`jaxdpi.cfd.validation.periodic_pipe_errors`.

Usage: python experiments/gas_poiseuille.py [--cells 8 12 16 24] [--out PATH]
"""

from __future__ import annotations

import argparse
import json
import os

import numpy as np

from jaxdpi import cfd
from jaxdpi.cfd.validation import NU, D, periodic_pipe_dt, periodic_pipe_errors

RESULTS = os.path.join(os.path.dirname(__file__), "results")


def area_radius(cells_across):
    """Area-equivalent radius of the gas region of one x-face cross-section [m]."""
    params = cfd.periodic_pipe(D, cells_across, nu=NU, rho=1.0, dt=1e-4)
    h = D / cells_across
    chi = np.asarray(params.chi[0])[0]
    return float(np.sqrt((1.0 - chi).sum() * h * h / np.pi))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cells", type=int, nargs="+", default=[8, 12, 16, 24])
    ap.add_argument("--out", default=os.path.join(RESULTS, "gas_poiseuille.json"))
    ap.add_argument(
        "--dt-factor",
        type=float,
        default=1.0,
        help="scale the default step (Courant 0.4 on u_c), e.g. to compare at equal ν Δt/h²",
    )
    args = ap.parse_args(argv)
    rows = []
    r = D / 2
    for n in args.cells:
        h = D / n
        err_uc, err_dp = periodic_pipe_errors(n, args.dt_factor)
        dt = periodic_pipe_dt(n, args.dt_factor)
        r_q = r * (1 + err_dp) ** 0.25
        r_c = r * (1 + err_uc) ** 0.5
        r_a = area_radius(n)
        rows.append(
            {
                "cells_across": n,
                "dt_factor": args.dt_factor,
                "nu_dt_over_h2": NU * dt / h**2,
                "centreline_error": err_uc,
                "pressure_drop_error": err_dp,
                "r_flux_minus_r_over_h": (r_q - r) / h,
                "r_centre_minus_r_over_h": (r_c - r) / h,
                "r_area_minus_r_over_h": (r_a - r) / h,
            }
        )
        print(
            f"{n:3d} cells across, nu dt/h^2 = {NU * dt / h**2:.4f}: centreline {100 * err_uc:+.2f} %, "
            f"pressure drop {100 * err_dp:+.2f} %; (R_eff - R)/h: flux {(r_q - r) / h:+.3f}, "
            f"centre {(r_c - r) / h:+.3f}, indicator area {(r_a - r) / h:+.3f}",
            flush=True,
        )
    os.makedirs(os.path.dirname(args.out), exist_ok=True)
    with open(args.out + ".tmp", "w") as f:
        json.dump(rows, f, indent=2)
    os.replace(args.out + ".tmp", args.out)


if __name__ == "__main__":
    main()
