"""The LES default (issue 13): van Leer + Euler against central + AB2 on the screen-haler.

Both schemes run the same case: the screen-haler on the 70 L/min plateau (clock
started at t_ramp, gas at rest, so the flow starts impulsively), dynamic
Germano–Lilly model, the default step of each scheme (0.9 × its own safe step
for twice the inlet speed). Over the second half of the run, at ``--samples``
equally spaced times, the script records

* the resolved flow: time-mean cell velocity on the mid-plane y = 0, axial
  velocity profiles u_x(z) at x = 10, 20, 30 mm, Δp inlet–outlet, the outlet
  flux, the peak speed;
* the wall shear: the momentum balance (dp/dx) D/4 of the section-mean
  pressure between x = 10 and 30 mm, and the resolved viscous shear μ|u|/d of
  the gas cells within 1.5 cells of the wall (as experiments/gas_screen_haler.py);
* the kinetic-energy dissipation of the spatial operators
  (:func:`jaxdpi.cfd._diagnostics.dissipation_rates`): molecular (resolved
  viscous), sub-grid (the model's ν_t) and numerical (configured advection minus
  the central discretisation of the same fluxes). The ratio numerical / sub-grid
  says whether the limiter does the model's job. On the central run the
  van Leer limiter's dissipation *would* have on the same fields is recorded too.

Results: experiments/results/gas_les_scheme_<h>mm/{summary.json, les_scheme.png}.

Usage: python experiments/gas_les_scheme.py [--spacing 5e-4] [--time 5e-3] [--samples 10]
       [--schemes van_leer:euler central:ab2] [--model dynamic]
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
from gas_screen_haler import PROFILE_X_MM, snapshot_wall_figures  # noqa: E402

import jaxdpi  # noqa: E402,F401  (x64)
from jaxdpi import cfd  # noqa: E402
from jaxdpi.cfd import _diagnostics, _run  # noqa: E402

RESULTS = os.path.join(os.path.dirname(__file__), "results")
PROFILE_AT_MM = (10.0, 20.0, 30.0)
PLATEAU_START_S = 0.2


def run_scheme(scheme, spacing, duration, samples, model, log=print):
    """One screen-haler run; returns (row of figures, time-mean fields)."""
    advection, time_scheme = scheme.split(":")
    params = cfd.screen_haler(
        spacing, peak_flow_lpm=70.0, model=model, advection=advection, time_scheme=time_scheme
    )
    cfg = params.config
    dt = float(params.dt)
    n_total = int(math.ceil(duration / dt))
    per_sample = max(1, (n_total // 2) // samples)
    warm = n_total - per_sample * samples
    state = cfd.init_state(params)
    state = dataclasses.replace(state, t=state.t + PLATEAU_START_S)
    t0 = time.time()
    state = cfd.advance_jit(params, state, warm)
    _run.check_stable(params, state)
    other = None
    if advection == "central":
        other = dataclasses.replace(params, config=dataclasses.replace(cfg, advection="van_leer"))
    acc = {"velocity": 0.0, "pressure": 0.0}
    rows = []
    for k in range(samples):
        state = cfd.advance_jit(params, state, per_sample)
        diag = _run.check_stable(params, state)
        fields = _diagnostics.cell_fields(params, state)
        acc["velocity"] = acc["velocity"] + fields["velocity"] / samples
        acc["pressure"] = acc["pressure"] + fields["pressure"] / samples
        _, shear = snapshot_wall_figures(
            fields["velocity"], fields["pressure"], spacing, cfg.origin
        )
        rates = _diagnostics.dissipation_rates(params, state)
        if other is not None:
            rates["van_leer_on_these_fields"] = _diagnostics.dissipation_rates(other, state)[
                "numerical_advection"
            ]
        rows.append({"t": float(state.t), **diag, "resolved_shear": shear, **rates})
        log(
            f"{scheme:16s} sample {k + 1}/{samples} t = {1e3 * (float(state.t) - 0.2):.3f} ms "
            f"dp {diag['dp']:.0f} Pa max|u| {diag['max_speed']:.1f} m/s  dissipation [mW]: "
            f"viscous {1e3 * rates['resolved_viscous']:.2f} sgs {1e3 * rates['subgrid']:.2f} "
            f"numerical {1e3 * rates['numerical_advection']:.2f}"
        )
    wall = time.time() - t0
    profile, _ = snapshot_wall_figures(acc["velocity"], acc["pressure"], spacing, cfg.origin)
    p_at = dict(zip(PROFILE_X_MM, profile, strict=True))

    def mean(key):
        return float(np.mean([r[key] for r in rows]))

    row = {
        "scheme": scheme,
        "model": model,
        "dt_s": dt,
        "steps": n_total,
        "samples": samples,
        "averaged_from_ms": 1e3 * warm * dt,
        "wall_s": wall,
        "seconds_per_step": wall / n_total,
        "inlet_speed": float(params.inlet_peak),
        "dp_pa": mean("dp"),
        "q_out_over_in": mean("q_out") / mean("q_in"),
        "max_speed": float(np.max([r["max_speed"] for r in rows])),
        "wall_shear_momentum_balance_pa": float(
            (p_at[30] - p_at[10]) / 20e-3 * cfd.ScreenHaler().diameter / 4
        ),
        "wall_shear_resolved_pa": mean("resolved_shear"),
        "dissipation_w": {
            key: mean(key)
            for key in ("resolved_viscous", "subgrid", "numerical_advection")
            + (("van_leer_on_these_fields",) if other is not None else ())
        },
        "pressure_profile_pa": profile,
        "samples_rows": rows,
    }
    d = row["dissipation_w"]
    row["numerical_over_subgrid"] = d["numerical_advection"] / d["subgrid"]
    row["numerical_over_molecular"] = d["numerical_advection"] / d["resolved_viscous"]
    return row, acc, params


def midplane(params, field):
    """Index of the cell row nearest y = 0 and the (x, z) cell-centre coordinates [mm]."""
    cfg = params.config
    h = cfg.spacing
    nx, ny, nz = cfg.shape
    ys = cfg.origin[1] + (np.arange(ny) + 0.5) * h
    xs = 1e3 * (cfg.origin[0] + (np.arange(nx) + 0.5) * h)
    zs = 1e3 * (cfg.origin[2] + (np.arange(nz) + 0.5) * h)
    return int(np.argmin(np.abs(ys))), xs, zs


def profiles(params, velocity):
    """u_x(z) on the mid-plane at ``PROFILE_AT_MM`` [m/s] (flow towards −x: sign kept)."""
    j, xs, zs = midplane(params, velocity)
    return zs, {x: velocity[int(np.argmin(np.abs(xs - x))), j, :, 0] for x in PROFILE_AT_MM}


def compare(runs, fields, params):
    """Differences of the time-mean resolved flow between the first two schemes."""
    (a, b) = list(runs)[:2]
    va, vb = fields[a]["velocity"], fields[b]["velocity"]
    gas = np.asarray(params[a].chi_c) < 0.5
    u_in = runs[a]["inlet_speed"]
    diff = np.linalg.norm(va - vb, axis=-1)[gas]
    zs, pa = profiles(params[a], va)
    _, pb = profiles(params[b], vb)
    return {
        "schemes": [a, b],
        "rms_mean_velocity_difference_over_inlet": float(np.sqrt(np.mean(diff**2)) / u_in),
        "max_mean_velocity_difference_over_inlet": float(diff.max() / u_in),
        "profile_rms_difference_over_inlet": {
            str(x): float(np.sqrt(np.mean((pa[x] - pb[x]) ** 2)) / u_in) for x in PROFILE_AT_MM
        },
        "dp_ratio": runs[b]["dp_pa"] / runs[a]["dp_pa"],
        "resolved_shear_ratio": runs[b]["wall_shear_resolved_pa"]
        / runs[a]["wall_shear_resolved_pa"],
    }


def figure(runs, fields, params, path):
    from jaxdpi.plot._mpl import use_file_backend

    use_file_backend()
    import matplotlib.pyplot as plt

    names = list(runs)
    fig, axes = plt.subplots(len(names) + 1, 1, figsize=(9, 3.0 * (len(names) + 1)))
    vmax = max(np.linalg.norm(fields[n]["velocity"], axis=-1).max() for n in names)
    for ax, n in zip(axes, names, strict=False):
        j, xs, zs = midplane(params[n], fields[n]["velocity"])
        speed = np.linalg.norm(fields[n]["velocity"][:, j, :, :], axis=-1)
        solid = np.asarray(params[n].chi_c)[:, j, :] > 0.5
        im = ax.pcolormesh(xs, zs, np.ma.masked_where(solid, speed).T, vmin=0, vmax=vmax)
        r = runs[n]
        ax.set_title(
            f"{n}: time-mean speed, y = 0 (Δp {r['dp_pa']:.0f} Pa, numerical/sub-grid "
            f"dissipation {r['numerical_over_subgrid']:.2f})",
            fontsize=9,
        )
        ax.set_aspect("equal")
        ax.set_ylabel("z [mm]")
        fig.colorbar(im, ax=ax, label="|u| [m/s]")
    ax = axes[-1]
    for n, style in zip(names, ("-", "--", ":"), strict=False):
        zs, prof = profiles(params[n], fields[n]["velocity"])
        for x, colour in zip(PROFILE_AT_MM, ("C0", "C1", "C2"), strict=True):
            ax.plot(zs, -prof[x], style, color=colour, label=f"{n}, x = {x:g} mm")
    ax.set_xlabel("z [mm]")
    ax.set_ylabel("−u_x [m/s] (towards the outlet)")
    ax.set_xlim(-0.5, 7.5)  # the tube: floor at z = 0, roof at 7 mm
    ax.legend(fontsize=7, ncol=2)
    axes[0].set_xlabel("x [mm]")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--spacing", type=float, default=0.5e-3, help="cell size [m]")
    ap.add_argument("--time", type=float, default=5e-3, help="simulated time [s] per scheme")
    ap.add_argument("--samples", type=int, default=10, help="samples in the second half")
    ap.add_argument("--schemes", nargs="+", default=["van_leer:euler", "central:ab2"])
    ap.add_argument("--model", default="dynamic", choices=["dynamic", "smagorinsky", "none"])
    args = ap.parse_args(argv)
    out = os.path.join(RESULTS, f"gas_les_scheme_{args.spacing * 1e3:.2g}mm")
    os.makedirs(out, exist_ok=True)
    runs, fields, params = {}, {}, {}
    for scheme in args.schemes:
        runs[scheme], fields[scheme], params[scheme] = run_scheme(
            scheme, args.spacing, args.time, args.samples, args.model
        )
        r = runs[scheme]
        print(
            f"{scheme}: dt {r['dt_s']:.3g} s, {r['steps']} steps, {r['wall_s']:.0f} s; "
            f"dp {r['dp_pa']:.0f} Pa, shear resolved {r['wall_shear_resolved_pa']:.3f} / "
            f"balance {r['wall_shear_momentum_balance_pa']:.3f} Pa; dissipation "
            f"{json.dumps({k: round(1e3 * v, 3) for k, v in r['dissipation_w'].items()})} mW; "
            f"numerical/sub-grid {r['numerical_over_subgrid']:.3f}",
            flush=True,
        )
    summary = {
        "spacing_m": args.spacing,
        "time_s": args.time,
        "jaxdpi": jaxdpi.__version__,
        "runs": runs,
    }
    if len(runs) >= 2:
        summary["comparison"] = compare(runs, fields, params)
        print(json.dumps(summary["comparison"], indent=1))
    tmp = os.path.join(out, ".summary.json.tmp")
    with open(tmp, "w") as f:
        json.dump(summary, f, indent=1)
    os.replace(tmp, os.path.join(out, "summary.json"))
    figure(runs, fields, params, os.path.join(out, "les_scheme.png"))
    print(f"written {out}/summary.json, les_scheme.png")


if __name__ == "__main__":
    main()
