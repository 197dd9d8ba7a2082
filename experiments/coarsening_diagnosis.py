"""Why does N = 10 give a different wall-impact DF than N = 1? (diagnostic)

Runs wall-90 impacts at 1 m/s for N = 1 and N = 10 (same seeds) and reports, per N:
the carrier's rebound speed (final v_z / impact speed), the DF of API that started in
the bottom cap (within one API diameter of the wall plane at contact: they are
sandwiched between carrier and wall) and of the rest, and the DF with the rolling
torque model changed (--rolling none, --unscaled-rolling) or API-API interactions
removed (--no-api-api).

Usage: python experiments/coarsening_diagnosis.py [--seeds 3] [--speed 1.0]
"""

import argparse

import numpy as np

from jaxdpi.scenarios.agglomerate import AgglomerateSpec, form_agglomerates
from jaxdpi.scenarios.impact import ImpactSpec, run_impacts


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--speed", type=float, default=1.0)
    ap.add_argument("--factors", type=int, nargs="+", default=[1, 10])
    ap.add_argument("--rolling", default="cdt", help="cdt | epsd2 | none")
    ap.add_argument("--unscaled-rolling", action="store_true")
    ap.add_argument("--no-api-api", action="store_true", help="remove API-API interactions")
    args = ap.parse_args(argv)
    imp = ImpactSpec(
        rolling_model=args.rolling,
        scale_rolling=not args.unscaled_rolling,
        api_api=not args.no_api_api,
    )
    print(
        f"rolling_model={imp.rolling_model} scale_rolling={imp.scale_rolling} "
        f"api_api={imp.api_api} speed={args.speed}"
    )
    for factor in args.factors:
        spec = AgglomerateSpec(factor=factor)
        f = form_agglomerates(spec, range(args.seeds))
        r = run_impacts(spec, imp, f.api_positions, [args.speed], keep_positions=True)
        rebound = r.final_v[:, 0, 2] / args.speed
        pos = f.api_positions  # (S, n, 3) relative to the carrier
        low = np.array(
            [min(spec.carrier_radius, (-p[:, 2] + spec.sim_api_radius).max()) for p in pos]
        )
        # height of each API's bottom above the agglomerate's lowest point at contact
        height = pos[:, :, 2] - spec.sim_api_radius + low[:, None]
        bottom = height < 2 * spec.sim_api_radius
        x = r.final_x
        gap_c = (
            np.linalg.norm(x[:, 1:] - x[:, :1], axis=-1) - spec.carrier_radius - spec.sim_api_radius
        )
        off = gap_c > 1e-9  # not on the carrier at the end (approximation of detached)
        print(
            f"N={factor}: DF {r.df.mean():.3f} +- {r.df.std():.3f}; carrier rebound v_z/v = "
            f"{rebound.mean():.3f} +- {rebound.std():.3f}; bottom-cap API per agglomerate "
            f"{bottom.sum(1).mean():.1f} (off: {off[bottom].mean() if bottom.any() else float('nan'):.2f}); "
            f"other API off: {off[~bottom].mean():.3f}; "
            f"off by polar band (cos theta from -z: 1..0.5, 0.5..0, 0..-0.5, -0.5..-1): "
            + ", ".join(
                f"{off[(c <= hi) & (c > lo)].mean():.2f}"
                for c in [-pos[:, :, 2] / np.linalg.norm(pos, axis=-1)]
                for hi, lo in ((1.01, 0.5), (0.5, 0.0), (0.0, -0.5), (-0.5, -1.01))
            )
        )


if __name__ == "__main__":
    main()
