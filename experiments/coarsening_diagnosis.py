"""Why does N = 10 give a different wall-impact DF than N = 1? (diagnostic)

Runs wall-90 impacts (default 1 m/s) for the given coarsening factors (same seeds) and
reports, per N and speed: DF and FPF (mean +- std over seeds), the carrier's rebound
speed (final v_z / impact speed), the API that started in the bottom cap (within one
API diameter of the wall plane at contact: they are sandwiched between carrier and
wall) and the fraction of API no longer on the carrier by initial polar band. Options
change the rolling torque model (--rolling none, --unscaled-rolling), remove API-API
interactions (--no-api-api) or use Discrete Parcel Method agglomerates
(--method parcel).

Usage: python experiments/coarsening_diagnosis.py [--seeds 3] [--speeds 0.5 1.0]
       [--factors 1 10] [--method parcel] [--json out.json]
"""

import argparse
import json
import time

import numpy as np

from jaxdpi import materials as mat
from jaxdpi.dem import DEMParams
from jaxdpi.scenarios.agglomerate import AgglomerateSpec, form_agglomerates
from jaxdpi.scenarios.impact import ImpactSpec, run_impacts

BANDS = ((1.01, 0.5), (0.5, 0.0), (0.0, -0.5), (-0.5, -1.01))


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--speed", type=float, default=None, help="one speed (same as --speeds V)")
    ap.add_argument("--speeds", type=float, nargs="+", default=[1.0])
    ap.add_argument("--factors", type=int, nargs="+", default=[1, 10])
    ap.add_argument("--method", default="representative", help="representative | parcel")
    ap.add_argument("--rolling", default="cdt", help="cdt | epsd2 | none")
    ap.add_argument("--unscaled-rolling", action="store_true")
    ap.add_argument("--no-api-api", action="store_true", help="remove API-API interactions")
    ap.add_argument(
        "--mu-r-factor",
        type=float,
        default=1.0,
        help="multiply the rolling friction coefficients (particle and wall) in the impacts "
        "(formation keeps the paper's); 1/N with N = 1 mimics --unscaled-rolling at N",
    )
    ap.add_argument(
        "--min-after-contact",
        type=float,
        default=None,
        help="shortest run after contact (s), ImpactSpec default 20e-6",
    )
    ap.add_argument(
        "--clear-cap",
        type=float,
        default=None,
        metavar="COS",
        help="move the API with cos(theta) > COS (from the wall-facing pole) 1 mm above "
        "the carrier before the impact, so the carrier meets the wall itself; they fly "
        "along untouched and are left out of the band statistics (DF then counts them as "
        "released: read the bands, not DF)",
    )
    ap.add_argument("--json", help="also write the per-run numbers to this JSON file")
    args = ap.parse_args(argv)
    speeds = [args.speed] if args.speed is not None else list(args.speeds)
    imp = ImpactSpec(
        rolling_model=args.rolling,
        scale_rolling=not args.unscaled_rolling,
        api_api=not args.no_api_api,
        **({} if args.min_after_contact is None else {"min_after_contact": args.min_after_contact}),
    )
    mu_r = mat.PAPER_MU_ROLLING * args.mu_r_factor
    params = DEMParams.create(gravity=(0.0, 0.0, 0.0), mu_r=mu_r, mu_r_wall=mu_r)
    print(
        f"method={args.method} rolling_model={imp.rolling_model} "
        f"scale_rolling={imp.scale_rolling} api_api={imp.api_api} mu_r={mu_r:.4g} speeds={speeds}",
        flush=True,
    )
    record = {"args": vars(args), "runs": []}
    for factor in args.factors:
        t0 = time.perf_counter()
        spec = AgglomerateSpec(factor=factor, method=args.method)
        f = form_agglomerates(spec, range(args.seeds))
        t1 = time.perf_counter()
        pos = np.asarray(f.api_positions)  # (S, n, 3) relative to the carrier
        cos = -pos[:, :, 2] / np.linalg.norm(pos, axis=-1)
        keep = np.ones(cos.shape, bool)
        start = pos
        if args.clear_cap is not None:
            keep = cos <= args.clear_cap
            start = pos.copy()
            for s_, row in enumerate(start):
                moved = np.flatnonzero(~keep[s_])
                # a row of API 1 mm above the carrier, 20 um apart: out of every reach
                row[moved] = [[20e-6 * k, 0.0, 1e-3] for k in range(moved.size)]
            print(f"cleared cap: {(~keep).sum(1).tolist()} API moved per seed", flush=True)
        r = run_impacts(spec, imp, start, speeds, params=params, keep_positions=True)
        t2 = time.perf_counter()
        low = np.array(
            [min(spec.carrier_radius, (-p[:, 2] + spec.sim_api_radius).max()) for p in pos]
        )
        # height of each API's bottom above the agglomerate's lowest point at contact
        height = pos[:, :, 2] - spec.sim_api_radius + low[:, None]
        bottom = (height < 2 * spec.sim_api_radius) & keep
        print(
            f"N={factor} ({args.method}): formation {t1 - t0:.0f} s, impacts {t2 - t1:.0f} s "
            f"(max {int(r.steps.max())} steps, settled {r.settled.mean():.2f})",
            flush=True,
        )
        for v in speeds:
            sel = r.speed == v  # members are seed-major
            x = r.final_x[sel]
            rebound = r.final_v[sel, 0, 2] / v
            gap_c = (
                np.linalg.norm(x[:, 1:] - x[:, :1], axis=-1)
                - spec.carrier_radius
                - spec.sim_api_radius
            )
            off = gap_c > 1e-9  # not on the carrier at the end (approximation of detached)
            bands = [float(off[(cos <= hi) & (cos > lo) & keep].mean()) for hi, lo in BANDS]
            df, fpf = r.df[sel], r.fpf[sel]
            print(
                f"  v={v}: DF {df.mean():.3f} +- {df.std():.3f}; FPF {fpf.mean():.3f} +- "
                f"{fpf.std():.3f}; carrier rebound v_z/v = {rebound.mean():.3f} +- "
                f"{rebound.std():.3f}; bottom-cap API per agglomerate {bottom.sum(1).mean():.1f} "
                f"(off: {off[bottom].mean() if bottom.any() else float('nan'):.2f}); "
                f"other API off: {off[~bottom & keep].mean():.3f}; off by polar band "
                f"(cos theta from -z: 1..0.5, 0.5..0, 0..-0.5, -0.5..-1): "
                + ", ".join(f"{b:.2f}" for b in bands)
                + "; API per band per agglomerate: "
                + ", ".join(f"{((cos <= hi) & (cos > lo)).sum(1).mean():.1f}" for hi, lo in BANDS),
                flush=True,
            )
            record["runs"].append(
                {
                    "factor": factor,
                    "method": args.method,
                    "speed": v,
                    "df": df.tolist(),
                    "fpf": fpf.tolist(),
                    "rebound": rebound.tolist(),
                    "off_by_band": bands,
                    "bottom_cap_per_agglomerate": float(bottom.sum(1).mean()),
                    "steps": r.steps[sel].tolist(),
                    "t_settled": r.t_settled[sel].tolist(),
                    "t_end": r.t_end[sel].tolist(),
                    "settled": r.settled[sel].tolist(),
                    "formation_s": t1 - t0,
                    "impact_s": t2 - t1,
                }
            )
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(record, fh, indent=1)


if __name__ == "__main__":
    main()
