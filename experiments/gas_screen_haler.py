"""The screen-haler at 70 L/min: mid-plane speed (paper Fig. 5 style), Δp, s/step.

Runs ``jaxdpi gas`` on the plateau of the inhalation (clock started at
t_ramp, gas at rest, so the flow starts impulsively at the peak flow) for a
few flow-through times, then records in experiments/results/:
``gas_screen_haler_<h>mm/summary.json`` (Δp inlet–outlet, inlet and outlet
gas fluxes, s/step, grid), the HDF5/XDMF snapshots and
``midplane_speed.png``. Also prints the near-wall resolution (first gas
face distance in wall units) estimated from the friction velocity of the
Blasius correlation for the pipe Reynolds number.

Usage: python experiments/gas_screen_haler.py [--spacing 5e-4] [--time 5e-3] [--resume]

An interrupted run continues with the same command plus ``--resume``.
"""

from __future__ import annotations

import argparse
import json
import os

import numpy as np

from jaxdpi.cli import main as jaxdpi_main

RESULTS = os.path.join(os.path.dirname(__file__), "results")


def wall_units(spacing, mean_speed=30.3, diameter=7e-3, nu=1.5e-5):
    """y+ of a cell (h ν⁻¹ u_τ) for Blasius' friction factor f = 0.316 Re^-¼."""
    re = mean_speed * diameter / nu
    f = 0.316 * re**-0.25
    u_tau = mean_speed * np.sqrt(f / 8)
    return {
        "re": re,
        "u_tau": u_tau,
        "h_plus": spacing * u_tau / nu,
        "tau_wall_blasius_pa": 1.2 * u_tau**2,
    }


PROFILE_X_MM = (0, 2, 5, 10, 15, 20, 25, 30, 35, 40)


def snapshot_wall_figures(velocity, pressure, spacing, origin, nu=1.5e-5, rho=1.2):
    """Section-mean pressures at ``PROFILE_X_MM`` [Pa] and the resolved viscous wall
    shear [Pa] of one cell-centred snapshot (velocity (nx, ny, nz, 3) [m/s],
    pressure (nx, ny, nz) [Pa]); see :func:`wall_shear`."""
    from jaxdpi.cfd import ScreenHaler

    geom = ScreenHaler()
    nx, ny, nz = pressure.shape
    x0, y0, z0 = origin
    xs = x0 + (np.arange(nx) + 0.5) * spacing
    ys = y0 + (np.arange(ny) + 0.5) * spacing
    zs = z0 + (np.arange(nz) + 0.5) * spacing
    x, y, z = np.meshgrid(xs, ys, zs, indexing="ij")
    phi = np.asarray(geom.sdf(x, y, z))
    gas = phi < 0
    rows = [int(np.argmin(np.abs(xs - xc * 1e-3))) for xc in PROFILE_X_MM]
    profile = [float(pressure[i][gas[i]].mean()) for i in rows]
    band = gas & (phi > -1.5 * spacing) & (x > 10e-3) & (x < 30e-3)
    speed = np.linalg.norm(velocity, axis=-1)
    return profile, float((rho * nu * speed[band] / (-phi[band])).mean())


def wall_shear(out, spacing, nu=1.5e-5, rho=1.2):
    """Wall shear in the straight tube [Pa], averaged over the last half of the snapshots.

    ``momentum_balance``: (dp/dx) D/4 between x = 10 and 30 mm (what the
    penalised wall must exert on developed flow; the flow runs towards −x);
    meaningful only where the section-mean pressure falls linearly, which the
    recorded ``pressure_profile_pa`` (section means at ``PROFILE_X_MM``) shows
    or refutes. ``resolved_viscous``: mean of μ |u| / d over gas cells within
    1.5 cells of the wall between x = 10 and 30 mm, d from the signed
    distance — the shear the grid resolves with no wall model (``_std``: its
    spread over the snapshots).
    """
    import glob

    from jaxdpi.cfd import ScreenHaler
    from jaxdpi.io import hdf5_fields

    files = sorted(glob.glob(os.path.join(out, "gas_*.h5")))
    files = files[len(files) // 2 :]
    geom = ScreenHaler()
    profiles, shears = [], []
    for path in files:
        snap = hdf5_fields.read_snapshot(path)
        a = snap["attrs"]
        profile, shear = snapshot_wall_figures(
            snap["velocity"], snap["pressure"], spacing, a["origin"], nu=nu, rho=rho
        )
        profiles.append(profile)
        shears.append(shear)
    profile = np.mean(profiles, axis=0)
    p_at = dict(zip(PROFILE_X_MM, profile, strict=True))
    dpdx = (p_at[30] - p_at[10]) / 20e-3
    return {
        "snapshots_averaged": len(files),
        "momentum_balance": float(dpdx * geom.diameter / 4),
        "resolved_viscous": float(np.mean(shears)),
        "resolved_viscous_std": float(np.std(shears)),
        "pressure_profile_x_mm": list(PROFILE_X_MM),
        "pressure_profile_pa": [float(v) for v in profile],
    }


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--spacing", type=float, default=0.5e-3)
    ap.add_argument("--time", type=float, default=5e-3)
    ap.add_argument("--model", default="dynamic")
    ap.add_argument("--snapshots", type=int, default=5)
    ap.add_argument(
        "--resume", action="store_true", help="continue an interrupted run from its checkpoint"
    )
    ap.add_argument(
        "--analyse-only",
        action="store_true",
        help="recompute the summary's wall figures from the snapshots of a finished run",
    )
    args = ap.parse_args(argv)
    out = os.path.join(RESULTS, f"gas_screen_haler_{args.spacing * 1e3:.2g}mm")
    gas_argv = [
        "gas",
        "--spacing",
        str(args.spacing),
        "--time",
        str(args.time),
        "--start-time",
        "0.2",
        "--flow-lpm",
        "70",
        "--model",
        args.model,
        "--snapshots",
        str(args.snapshots),
        "--out",
        out,
        *(["--resume"] if args.resume else []),
    ]
    rc = 0 if args.analyse_only else jaxdpi_main(gas_argv)
    if rc != 0:
        return rc
    with open(os.path.join(out, "summary.json")) as f:
        summary = json.load(f)
    summary["wall_resolution"] = wall_units(args.spacing)
    summary["wall_shear"] = wall_shear(out, args.spacing)
    summary["flux_out_over_in"] = summary["q_out"] / summary["q_in"]
    tmp = os.path.join(out, ".summary.json.tmp")
    with open(tmp, "w") as f:
        json.dump(summary, f, indent=2)
    os.replace(tmp, os.path.join(out, "summary.json"))
    print(json.dumps(summary["wall_resolution"], indent=2))
    return rc


if __name__ == "__main__":
    raise SystemExit(main())
