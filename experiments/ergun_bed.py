"""Packed and fluidised bed: CFDEMcoupling's ErgunTestMPI tutorial (issue 9).

The case (CFDEMcoupling-PUBLIC, tutorials/cfdemSolverPiso/ErgunTestMPI): spheres of
d = 1 mm and ρ_p = 2000 kg/m³ (Hertz, E = 5e6 Pa, ν = 0.45, e = 0.3, μ = 0.5, no
cohesion, no rolling friction), gas ρ_f = 10 kg/m³ and ν_f = 1.5e-4 m²/s, a bed about
15.6 mm deep at ε ≈ 0.45, superficial velocity ramped linearly 0.002 → 0.02 m/s over
0.1 s, Δt_DEM = 1e-5 s. Differences from the tutorial, all deliberate:

* **Column**: a square column (``cfd.vertical_column``: wall box faces, uniform inlet
  on the bottom face, pressure outlet on top) instead of the tutorial's cylinder of
  radius 13.85 mm, and with no-slip instead of slip gas walls (the wall shear is
  < 1e-3 of the bed's drag); default cross-section 10 mm × 10 mm (4 × 4 cells of
  2.5 mm), so ~1 640 particles instead of 10 000 (CPU budget).
* **Distributor**: the DEM floor (a ``PlaneWall`` the gas does not see, like a porous
  distributor plate) sits ``--below-cells`` cells above the gas inlet, so that the
  pressure *below* the bed is the mean over a layer of gas-only cells; the pressure
  *above* is the mean over a layer of cells above the bed's highest particle.
* **Drag law**: Wen–Yu (the paper's; the tutorial used Koch–Hill), model A
  (gas: −ε∇p and the drag, particles: drag and −V_p∇p), implicit drag in the gas.
* **Buoyancy**: the gas solver has no gravity, so p carries no hydrostatic part and
  the particles feel no Archimedes force; as in CFDEMcoupling's ``Archimedes`` force
  model the particles' weight is corrected by giving the DEM the reduced gravity
  g (1 − ρ_f/ρ_p) (exactly the Archimedes force for a uniform g;
  ``--buoyancy none`` keeps the full g).
* **Ramp**: the gas inlet speed is ``min(rate t, U₁)``; the ramp from U₀ is obtained
  by starting the gas clock at t₀ = U₀ / rate. A hold at U₁ follows (``--t-hold``).

Fill: ``--n-particles`` spheres (default: the count for the target depth at ε = 0.45)
are placed by random sequential insertion (no overlaps) in the column between the
floor and the top, given a downward speed of ``--v-insert``, and settled by DEM alone
(gas at rest, not coupled) until the mean kinetic energy per particle is below
``--ke-tol`` × m g d (or ``--settle-max`` s have passed).

References (N spheres, cross-section A, U the superficial velocity, ε the bed's gas
volume fraction = the mean of the gas's own ε over the cell layers that lie wholly
inside the bed, L = N V_p / (A (1 − ε)) the bed depth at that ε):

(a) Wen–Yu, the drag law's own value for a fixed bed: each sphere feels the drag
    F = 3π μ d (U/ε) F̂, F̂ = (1 + 0.15 Re^0.687) ε^−2.65, Re = ε d (U/ε)/ν = d U/ν;
    the gas balance −ε ∂p/∂z = n F (model A) gives Δp = N F / (ε A), which equals the
    total fluid force (drag + pressure-gradient force) on the spheres per area.
(b) Ergun: Δp = L [150 (1−ε)² μ U / (ε³ d²) + 1.75 (1−ε) ρ_f U² / (ε³ d)].
(c) Fluidised: Δp = W/A = N V_p (ρ_p − ρ_f) g / A (buoyancy-corrected weight).

Also printed: Σ (fluid force on the particles)_z / A, which the discrete scheme makes
equal to the cell-layer Δp up to the gas-only parts of the column (a consistency check).

Usage::

    python experiments/ergun_bed.py [--out experiments/results/ergun] [--width 12.5e-3]
        [--spacing 2.5e-3] [--t-ramp 0.1] [--t-hold 0.05] [--substeps 50]
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import time

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from jaxdpi import cfd
from jaxdpi.coupling import step as cs
from jaxdpi.coupling._gas import with_variable_eps
from jaxdpi.dem import DEMConfig, DEMParams, Simulation, box_walls, make_particles
from jaxdpi.dem.integrate import rebuild_if_needed, rebuild_lists, verlet_step
from jaxdpi.dem.neighbors import resize_wall_list
from jaxdpi.dem.neighbors.sizing import _resize

RESULTS = os.path.join(os.path.dirname(__file__), "results", "ergun")
G = 9.81
log = logging.getLogger("ergun")


# --- references ------------------------------------------------------------------


def wen_yu_fixed_bed(n, d, eps, u, rho, nu, area):
    """Δp [Pa] = N F / (ε A) of a uniform fixed bed under the Wen–Yu law (see module doc)."""
    re = d * u / nu
    fhat = np.where(re < 1000, 1 + 0.15 * re**0.687, 0.44 / 24 * re) * eps**-2.65
    force = 3 * np.pi * rho * nu * d * (u / eps) * fhat
    return n * force / (eps * area)


def ergun(depth, eps, u, d, rho, nu):
    """Ergun's Δp [Pa] over a bed of ``depth`` [m]."""
    mu = rho * nu
    return depth * (
        150 * (1 - eps) ** 2 / eps**3 * mu * u / d**2 + 1.75 * (1 - eps) / eps**3 * rho * u**2 / d
    )


def wen_yu_cell_network(eps_field, u, d, rho, nu, h, vp):
    """Δp [Pa] of Wen–Yu applied cell by cell to the gas's own ε field: every column of
    cells a series of layers (−dp/dz = n F / ε with n = (1 − ε)/V_p), the columns in
    parallel at a common Δp (Re at the mean U). Separates the bed's lateral and vertical
    non-uniformity from the interpolation at the particles."""
    eps = np.asarray(eps_field)
    re = d * np.asarray(u) / nu
    corr = np.where(re < 1000, 1 + 0.15 * re**0.687, 0.44 / 24 * re)
    c = (1 - eps) / vp * 3 * np.pi * rho * nu * d * eps**-4.65  # −dp/dz per unit U / corr
    columns = np.sum(h * c, axis=2)
    return np.asarray(u) * corr / np.mean(1 / columns)


def minimum_fluidisation(dp_of_u, weight_dp, lo=1e-5, hi=1.0):
    """U where a fixed-bed Δp(U) reaches the weight per area (bisection)."""
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if dp_of_u(mid) < weight_dp else (lo, mid)
    return 0.5 * (lo + hi)


# --- filling -----------------------------------------------------------------------


def random_insertion(n, r, lo, hi, rng, max_tries=200):
    """``n`` non-overlapping sphere centres of radius r in the box [lo, hi] (RSA)."""
    lo = np.asarray(lo) + r
    hi = np.asarray(hi) - r
    pts = np.empty((n, 3))
    k = 0
    for _ in range(max_tries):
        cand = rng.uniform(lo, hi, (4 * n, 3))
        for c in cand:
            if k and np.min(np.sum((pts[:k] - c) ** 2, axis=1)) < (2 * r * 1.0001) ** 2:
                continue
            pts[k] = c
            k += 1
            if k == n:
                return pts
    raise ValueError(f"random insertion placed only {k} of {n} spheres: enlarge the region")


def sized_state(sim: Simulation, particles, capacity_per_particle=8, per_column=12):
    """DEM state whose lists have room for a dense bed (no overflow inside compiled loops)."""
    state = sim.init_state(particles)
    n = particles.x.shape[0]
    lists = tuple(
        _resize(pl, n, capacity_per_particle * n, max(per_column, pl.per_column))
        for pl in state.pair_lists
    )
    walls = tuple(resize_wall_list(wl, n, max(64, n // 4)) for wl in state.wall_lists)
    state = eqx.tree_at(lambda s: (s.pair_lists, s.wall_lists), state, (lists, walls))
    state = jax.jit(rebuild_lists)(sim.walls, state)
    return sim.prepare(state)


def settle(sim: Simulation, state, dt, chunk, max_time, ke_tol, d):
    """DEM-only settling under gravity until the mean KE per particle < ke_tol m g d."""

    @eqx.filter_jit
    def run(s):
        def one(s, _):
            s = rebuild_if_needed(sim.config, sim.walls, s, dt)
            return verlet_step(sim.params, sim.config, sim.walls, s, dt), None

        return jax.lax.scan(one, s, None, length=chunk)[0]

    m = float(state.particles.mass[0])
    history = []
    while True:
        state = run(state)
        if bool(state.overflow):
            raise RuntimeError("neighbour list overflow during settling: raise the capacity")
        v = np.asarray(state.particles.v)
        ke = 0.5 * m * np.mean(np.sum(v**2, axis=1))
        t = float(state.time)
        history.append((t, ke / (m * G * d)))
        log.info(
            "settle t=%.4f s  KE/(m g d)=%.3e  z_max=%.2f mm",
            t,
            history[-1][1],
            1e3 * float(np.max(state.particles.x[:, 2])),
        )
        if history[-1][1] < ke_tol or t >= max_time:
            return state, history


# --- measurement ---------------------------------------------------------------------


def layer_mean(field, k):
    return float(np.mean(np.asarray(field)[:, :, k]))


def bed_eps(eps_field, k_floor, z_top, h):
    """Mean ε over the cell layers wholly inside the bed (floor layer k_floor up to z_top)."""
    k_hi = int(np.floor(z_top / h))  # first layer the top surface cuts
    layers = list(range(k_floor + 1, k_hi - 1)) or [k_floor]
    return float(np.mean(np.asarray(eps_field)[:, :, layers])), layers


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default=RESULTS)
    ap.add_argument("--width", type=float, default=10e-3, help="column edge [m]")
    ap.add_argument("--spacing", type=float, default=2.5e-3, help="gas cell edge [m]")
    ap.add_argument("--cells-z", type=int, default=16, help="gas cells along z")
    ap.add_argument("--below-cells", type=int, default=2, help="gas-only layers below floor")
    ap.add_argument("--depth", type=float, default=15.6e-3, help="target bed depth [m]")
    ap.add_argument("--n-particles", type=int, default=None)
    ap.add_argument("--d", type=float, default=1e-3)
    ap.add_argument("--rho-p", type=float, default=2000.0)
    ap.add_argument("--rho-f", type=float, default=10.0)
    ap.add_argument("--nu-f", type=float, default=1.5e-4)
    ap.add_argument("--u0", type=float, default=0.002)
    ap.add_argument("--u1", type=float, default=0.02)
    ap.add_argument("--t-ramp", type=float, default=0.1)
    ap.add_argument("--t-hold", type=float, default=0.05)
    ap.add_argument("--dt-dem", type=float, default=1e-5)
    ap.add_argument("--substeps", type=int, default=50, help="DEM steps per gas step")
    ap.add_argument("--drag-mode", default="substep", choices=cs.DRAG_MODES)
    ap.add_argument("--record-every", type=int, default=4, help="gas steps per record")
    ap.add_argument("--buoyancy", default="reduced-gravity", choices=("reduced-gravity", "none"))
    ap.add_argument("--v-insert", type=float, default=0.5, help="downward insertion speed")
    ap.add_argument("--insert-fraction", type=float, default=0.3)
    ap.add_argument("--ke-tol", type=float, default=1e-5)
    ap.add_argument("--settle-max", type=float, default=0.4, help="settling time cap [s]")
    ap.add_argument("--seed", type=int, default=100001)
    ap.add_argument("--settled", default=None, help="settled.npz of an earlier run: skip the fill")
    ap.add_argument("--skin", type=float, default=0.3e-3)
    args = ap.parse_args(argv)

    os.makedirs(args.out, exist_ok=True)
    logging.basicConfig(
        level=logging.INFO,
        format="%(asctime)s %(message)s",
        handlers=[
            logging.FileHandler(os.path.join(args.out, "ergun_bed.log"), mode="w"),
            logging.StreamHandler(),
        ],
    )
    log.info("args %s", vars(args))
    t_wall0 = time.time()
    h, w, r, d = args.spacing, args.width, args.d / 2, args.d
    area = w * w
    vp = np.pi / 6 * d**3
    n = args.n_particles or int(round(0.55 * area * args.depth / vp))
    z_floor = args.below_cells * h
    z_top_box = args.cells_z * h
    g_eff = G * (1 - args.rho_f / args.rho_p) if args.buoyancy == "reduced-gravity" else G
    log.info(
        "N=%d spheres, column %.2f x %.2f x %.1f mm, floor at %.1f mm, g_eff=%.4f",
        n,
        1e3 * w,
        1e3 * w,
        1e3 * z_top_box,
        1e3 * z_floor,
        g_eff,
    )

    # --- fill: random insertion, DEM settling -------------------------------------
    rng = np.random.default_rng(args.seed)
    # Insertion region: the column above the floor, tall enough for a solid fraction of
    # args.insert_fraction (random sequential insertion jams near 0.38).
    z_ins = min(z_top_box, z_floor + n * vp / (args.insert_fraction * area))
    x0 = random_insertion(n, r, (0, 0, z_floor), (w, w, z_ins), rng)
    v0 = np.zeros_like(x0)
    v0[:, 2] = -args.v_insert
    particles = make_particles(x=x0, radius=r, density=args.rho_p, species=0, v=v0)
    dem_params = DEMParams.create(
        young=5e6, poisson=0.45, restitution=0.3, mu_s=0.5, mu_r=0.0, gravity=(0, 0, -g_eff)
    )
    dem_config = DEMConfig(
        rolling_model="none",
        cohesion=False,
        skin=args.skin,
        interactions=((0, 0),),
        neighbor_method="cell",
    )
    walls = box_walls((0, 0, z_floor), (w, w, z_top_box))
    sim = Simulation(
        particles,
        dem_params,
        walls=walls,
        config=dem_config,
        dt=args.dt_dem,
        max_speed=2.0,
        overlap_tolerance=0.1,
    )
    t0 = time.time()
    if args.settled:
        saved = np.load(args.settled)
        settle_hist, t_settle_sim = saved["history"].tolist(), float(saved["time"])
        if saved["x"].shape != x0.shape:
            raise ValueError(f"--settled {args.settled} holds {len(saved['x'])} spheres, not {n}")
        state = sized_state(sim, eqx.tree_at(lambda p: p.x, particles, jnp.asarray(saved["x"])))
        log.info("settled bed read from %s", args.settled)
    else:
        state = sized_state(sim, particles)
        state, settle_hist = settle(sim, state, args.dt_dem, 2000, args.settle_max, args.ke_tol, d)
        t_settle_sim = float(state.time)
    t_settle = time.time() - t0
    log.info("settled in %.3f s simulated, %.1f s wall", t_settle_sim, t_settle)
    xs = np.asarray(state.particles.x)
    np.savez(
        os.path.join(args.out, "settled.npz"),
        x=xs,
        history=np.array(settle_hist),
        time=t_settle_sim,
    )

    # --- coupled run ----------------------------------------------------------------
    dt_gas = args.dt_dem * args.substeps
    rate = (args.u1 - args.u0) / args.t_ramp
    gp = with_variable_eps(
        cfd.vertical_column(
            w,
            z_top_box,
            h,
            superficial_speed=args.u1,
            ramp_rate=rate,
            nu=args.nu_f,
            rho=args.rho_f,
            dt=dt_gas,
        )
    )
    setup = cs.CoupledSetup(
        dem=dem_params,
        gas=gp,
        coupling=cs.CouplingParams.create(),
        walls=walls,
        dem_config=dem_config,
        config=cs.CouplingConfig(substeps=args.substeps, drag_mode=args.drag_mode),
    )
    # Fresh lists for the packed bed, particles at rest as settled.
    settled = eqx.tree_at(lambda p: p.v, state.particles, jnp.zeros_like(state.particles.v))
    dem_state = sized_state(sim, settled)
    gas0 = cfd.init_state(gp)
    t_start = args.u0 / rate
    # A strongly typed t (cfd.init_state gives a weak-typed 0.0, which would recompile).
    gas0 = eqx.tree_at(lambda g: g.t, gas0, jnp.asarray(t_start, dtype=jnp.float64))
    cstate = cs.init_state(setup, dem_state, gas0)

    k_below = args.below_cells - 1
    z_top0 = float(np.max(xs[:, 2]) + r)
    eps_field0 = np.asarray(cstate.gas.eps)
    eps0, layers = bed_eps(eps_field0, args.below_cells, z_top0, h)
    depth0 = n * vp / (area * (1 - eps0))
    log.info(
        "settled bed: top %.2f mm above floor, interior eps %.4f (layers %s), "
        "depth at that eps %.2f mm",
        1e3 * (z_top0 - z_floor),
        eps0,
        layers,
        1e3 * depth0,
    )

    n_gas = int(round((args.t_ramp + args.t_hold) / dt_gas))
    chunk = args.record_every
    run = eqx.filter_jit(lambda s: cs.advance(setup, s, chunk))
    records = []
    t0 = time.time()
    steps = 0
    while steps < n_gas:
        cstate = run(cstate)
        steps += chunk
        if bool(cstate.dem.overflow):
            raise RuntimeError("neighbour list overflow in the coupled run")
        g, p = cstate.gas, cstate.dem.particles
        zp = np.asarray(p.x[:, 2])
        z_max = float(zp.max() + r)
        k_above = min(int(np.floor(z_max / h)) + 1, args.cells_z - 1)
        u_in = float(cfd.inlet_speed(gp, g.t))
        dp = layer_mean(g.p, k_below) - layer_mean(g.p, k_above)
        force_z = float(np.sum(np.asarray(cstate.booked[:, 2])))
        rec = dict(
            t=float(g.t) - t_start,
            u=u_in,
            dp=dp,
            k_above=k_above,
            force_dp=force_z / area,
            z_max=z_max - z_floor,
            z_mean=float(zp.mean()) - z_floor,
            vz_mean=float(np.asarray(p.v[:, 2]).mean()),
        )
        records.append(rec)
        log.info(
            "t=%.4f U=%.5f dp=%.3f Pa  F_z/A=%.3f Pa  z_mean=%.3f mm z_max=%.2f mm",
            rec["t"],
            u_in,
            dp,
            rec["force_dp"],
            1e3 * rec["z_mean"],
            1e3 * rec["z_max"],
        )
        if not np.isfinite(dp):
            raise FloatingPointError("non-finite pressure")
    t_coupled = time.time() - t0

    # --- comparison -------------------------------------------------------------------
    u = np.array([q["u"] for q in records])
    dp = np.array([q["dp"] for q in records])
    weight = n * vp * (args.rho_p - args.rho_f) * G / area
    weight_full = n * vp * args.rho_p * G / area
    wy = wen_yu_fixed_bed(n, d, eps0, u, args.rho_f, args.nu_f, area)
    er = ergun(depth0, eps0, u, d, args.rho_f, args.nu_f)
    umf_wy = minimum_fluidisation(
        lambda q: wen_yu_fixed_bed(n, d, eps0, q, args.rho_f, args.nu_f, area), weight
    )
    umf_er = minimum_fluidisation(
        lambda q: ergun(depth0, eps0, q, d, args.rho_f, args.nu_f), weight
    )
    net = wen_yu_cell_network(eps_field0, u, d, args.rho_f, args.nu_f, h, vp)
    # Fixed bed: past the start-up (U >= 2 U0) and below 0.8 of the Wen–Yu U_mf.
    fixed = (u >= 2 * args.u0) & (u < 0.8 * umf_wy)

    def ratio(ref):
        q = dp[fixed] / ref[fixed]
        # least-squares slope of dp against ref, and the spread of the pointwise ratio
        return dict(
            lsq=float(np.sum(dp[fixed] * ref[fixed]) / np.sum(ref[fixed] ** 2)),
            median=float(np.median(q)),
            min=float(q.min()),
            max=float(q.max()),
        )

    ratio_wy, ratio_er, ratio_net = ratio(wy), ratio(er), ratio(net)
    hold = np.array([q["t"] for q in records]) > args.t_ramp + 0.5 * args.t_hold
    dp_hold = float(np.mean(dp[hold])) if hold.any() else float("nan")
    summary = dict(
        n_particles=n,
        width=w,
        spacing=h,
        eps_bed=eps0,
        depth_at_eps=depth0,
        top_above_floor=z_top0 - z_floor,
        weight_per_area=weight,
        weight_per_area_no_buoyancy=weight_full,
        umf_wen_yu=umf_wy,
        umf_ergun=umf_er,
        fixed_bed_ratio_to_wen_yu=ratio_wy,
        fixed_bed_ratio_to_ergun=ratio_er,
        fixed_bed_ratio_to_wen_yu_cell_network=ratio_net,
        wen_yu_over_ergun=float(np.mean(wy[fixed] / er[fixed])),
        hold_dp=dp_hold,
        hold_dp_over_weight=dp_hold / weight,
        hold_force_over_weight=float(np.mean([q["force_dp"] for q, k in zip(records, hold) if k]))
        / weight
        if hold.any()
        else float("nan"),
        settle_sim_time=t_settle_sim,
        settle_wall_s=t_settle,
        coupled_wall_s=t_coupled,
        total_wall_s=time.time() - t_wall0,
    )
    log.info("summary %s", json.dumps(summary, indent=1))
    with open(os.path.join(args.out, "ergun_bed.json"), "w") as f:
        json.dump(
            dict(args=vars(args), summary=summary, records=records, settle=settle_hist), f, indent=1
        )
    plot(args, records, summary, eps_field0, os.path.join(args.out, "ergun_bed.png"))


def plot(args, records, summary, eps_field, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    u = np.array([q["u"] for q in records])
    dp = np.array([q["dp"] for q in records])
    uu = np.linspace(1e-5, args.u1, 200)
    n, eps, area = summary["n_particles"], summary["eps_bed"], summary["width"] ** 2
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4.2))
    ramp = np.array([q["t"] for q in records]) <= args.t_ramp + 1e-12
    a.plot(u[ramp], dp[ramp], "k.-", ms=3, lw=1, label="simulation (ramp)")
    a.plot(u[~ramp], dp[~ramp], "o", mfc="none", color="0.4", ms=4, label="simulation (hold)")
    a.plot(
        uu,
        wen_yu_fixed_bed(n, args.d, eps, uu, args.rho_f, args.nu_f, area),
        "C0--",
        label=f"Wen–Yu fixed bed, ε = {eps:.3f}",
    )
    a.plot(
        uu,
        wen_yu_cell_network(
            eps_field, uu, args.d, args.rho_f, args.nu_f, args.spacing, np.pi / 6 * args.d**3
        ),
        "C0-.",
        lw=1,
        label="Wen–Yu on the cell ε field",
    )
    a.plot(
        uu,
        ergun(summary["depth_at_eps"], eps, uu, args.d, args.rho_f, args.nu_f),
        "C1:",
        label="Ergun",
    )
    a.axhline(
        summary["weight_per_area"], color="C2", lw=1, label="bed weight / area (buoyancy-corrected)"
    )
    a.set_xlabel("superficial velocity U [m/s]")
    a.set_ylabel("Δp across the bed [Pa]")
    top = 1.3 * max(summary["weight_per_area"], float(np.nanmax(dp)))
    a.set_ylim(0, top)
    a.set_xlim(0, args.u1 * 1.02)
    a.legend(fontsize=8, loc="upper left")
    a.set_title(f"ErgunTestMPI-like bed, N = {n}")
    t = np.array([q["t"] for q in records])
    b.plot(t, 1e3 * np.array([q["z_mean"] for q in records]), "k-", label="mean height")
    b.plot(t, 1e3 * np.array([q["z_max"] for q in records]), "k--", label="top (highest sphere)")
    b.set_xlabel("time since ramp start [s]")
    b.set_ylabel("height above the floor [mm]")
    b.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=130)


if __name__ == "__main__":
    main()
