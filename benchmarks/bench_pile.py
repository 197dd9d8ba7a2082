"""Cost of building a dose pile: formation, insertion, DEM settling (host CPU times).

    python benchmarks/bench_pile.py --carriers 50 --api 130 --factor 10 --young 1e7 \
        --max-time 10e-3 --out /tmp/pile_n10.npz

Reports the wall time of each stage, the DEM step rate (particle-steps/s, the first
chunk -- compilation -- excluded) and whether the KE criterion was met by --max-time.
"""

from __future__ import annotations

import argparse
import time

import jax
import numpy as np

jax.config.update("jax_enable_x64", True)

from jaxdpi.dem import DEMParams  # noqa: E402
from jaxdpi.dem.softening import soften  # noqa: E402
from jaxdpi.scenarios import pile as pl  # noqa: E402
from jaxdpi.scenarios.dose import DoseSpec  # noqa: E402


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--carriers", type=int, default=50)
    ap.add_argument("--api", type=int, default=130)
    ap.add_argument("--factor", type=int, default=1)
    ap.add_argument("--method", default=None, help="default: full if factor 1 else representative")
    ap.add_argument("--young", type=float, default=1e7, help="softened modulus (Pa)")
    ap.add_argument("--templates", type=int, default=4)
    ap.add_argument("--max-time", type=float, default=10e-3)
    ap.add_argument("--floor-only", action="store_true")
    ap.add_argument("--fitted-cone", type=float, default=None, help="fill fraction")
    ap.add_argument("--out", default=None)
    a = ap.parse_args()
    method = a.method or ("full" if a.factor == 1 else "representative")
    dose = DoseSpec(n_carriers=a.carriers, api_per_carrier=a.api, method=method, factor=a.factor)
    params = DEMParams.create()
    if a.young < float(params.young[1]):
        params = soften(params, a.young)
    walls = (pl.tube_walls()[0],) if a.floor_only else pl.tube_walls()
    cone = None
    if a.fitted_cone:
        spec = pl.template_spec(dose)
        env = spec.carrier_radius + 2 * spec.sim_api_radius
        cone = pl.fitted_cone(dose.carrier_entities, env, a.fitted_cone)
        print(f"fitted cone: base radius {cone.base_radius * 1e3:.3f} mm", flush=True)
    p = pl.build_pile(dose, cone=cone, walls=walls, n_templates=a.templates, settle=False)
    n = p.particles.x.shape[0]
    print(
        f"{method} N={a.factor}: {n} particles; form {p.stats['wall_form']:.1f} s "
        f"({p.stats['n_templates']} templates), insert {p.stats['wall_insert']:.1f} s, "
        f"inserted height {p.inserted[:, 2].max() * 1e3:.3f} mm",
        flush=True,
    )
    t0 = time.perf_counter()
    q, st = pl.settle_pile(
        p.particles, dose, walls, params=params, max_settle_time=a.max_time, return_unsettled=True
    )
    wall = time.perf_counter() - t0
    hist = st["ke_history"]
    print(
        f"settled={st['settled']} at t={st['settle_time'] * 1e3:.3f} ms, {st['settle_steps']} "
        f"steps of {st['dt']:.3g} s, KE {st['ke_stop']:.3g} J = "
        f"{st['ke_stop'] / st['ke_reference']:.2e} E_ref; settle wall {wall:.1f} s "
        f"({n * st['settle_steps'] / wall:.3g} particle-steps/s incl. compile; "
        f"{st['wall_per_step'] * 1e3:.3g} ms/step = {n / st['wall_per_step']:.3g} "
        "particle-steps/s without)",
        flush=True,
    )
    if a.out:
        np.savez(
            a.out,
            x=np.asarray(q.x),
            v=np.asarray(q.v),
            r=np.asarray(q.radius),
            species=np.asarray(q.species),
            agg=p.agglomerate,
            inserted=p.inserted,
            ke=hist,
        )


if __name__ == "__main__":
    main()
