"""Cost of the coupled screen-haler run (``jaxdpi inhaler``): where the time goes, and
the projected cost of the paper's Table 4 case.

Part 1 — the default case (the settled pile of ``jaxdpi inhaler``'s defaults: 10
carriers, representative N = 10; built with the CLI's own helpers, or read from
``--pile PATH``, a ``pile.npz`` written by ``jaxdpi inhaler``). Each piece of one
coupling step is timed as its own jitted function on the same state (compile excluded,
median over ``--repeats``):

* ``dem``       the K-step DEM block (:func:`jaxdpi.coupling.step._dem_block`);
* ``gas``       ``cfd.step`` with the coupling forcing (timed over a whole
                ``dynamic_every`` cycle of the dynamic LES coefficient, per step);
* ``coupling``  ``gas_exchange`` + ``particle_fluid_force`` + the hand-over to the next
                block (``_next_block``) + the in-loop bookkeeping ``inhaler.record``;
* ``total``     ``inhaler.step`` (the three together).

K (DEM steps per gas step) is what the run uses: ceil(Δt_CFD / Δt_DEM,advisor), 1026
for the defaults (Δt_CFD is set by the run's top inlet speed, so a short ``end_time``
gives a far longer K). The block is timed at K DEM steps by default; ``--block-steps``
times a shorter block (same Δt_DEM, fewer scan iterations) and scales it by
K / block-steps (a ``lax.scan`` of identical steps is linear in K). ``total`` is then a
step with the short block, projected as total(short) + (K − short) × (DEM cost per
step). The ratio (dem + gas + coupling) / total checks the split. In ``substep``
drag mode the per-DEM-step drag evaluation is inside the block: it is measured as
block(substep) − block(held) and counted as coupling.

Part 2 — the paper's Table 4 case (3.5 mg: 1.3e4 carriers of 70 µm, 130 API of 5 µm
each; representative N = 1, 10, 26). A synthetic pile of the right composition
(agglomerates: a carrier with its API on its surface on a Fibonacci spiral, touching it,
no overlaps, placed on a cubic lattice inside a cone of the paper's shape sized for the
dose, at x = 39 mm on the tube floor; not settled) is timed for ``--paper-steps`` DEM
steps of the coupled block at growing sizes (``--paper-sizes`` particles, capped at the
case's own count). The DEM cost of the full case is extrapolated from the two largest
sizes by a power law in the particle count, for 0.07 s simulated at the advisor's DEM
step for the real stiffness (1e9 Pa) and a strongly softened one (1e7 Pa; the CLI
default, 3e8 Pa, is not projected here);
gas (``cfd.step`` on the ``--paper-spacing`` grid at the gas scheme's own stable Δt_CFD for
a run to 0.07 s; the authors' implicit 1e-5 s is beyond the explicit scheme's limit) and
coupling (measured at each size, extrapolated linearly in the particle count) are added.

    python benchmarks/bench_inhaler.py [--pile PATH] [--quick] [--skip-paper]

Ends with ``RESULT name=value`` lines.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import platform
import statistics
import sys
import time

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

import jaxdpi  # noqa: F401  (x64)
from jaxdpi import cfd
from jaxdpi import materials as mat
from jaxdpi.coupling import step as cstep
from jaxdpi.scenarios import inhaler as inh

PAPER_TIME = 0.07  # s simulated (paper)
PAPER_DT_CFD = 1e-5  # s (authors, implicit PISO); ours is the explicit scheme's own step
STIFFNESS = {"E1e9": 1e9, "E1e7": 1e7}  # real, strongly softened (CLI default: 3e8)


def _parse(argv):
    ap = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    ap.add_argument("--pile", default=None, help="pile.npz of a `jaxdpi inhaler` run to time")
    ap.add_argument(
        "--config",
        default=None,
        metavar="FILE.toml",
        help="`jaxdpi inhaler` settings for part 1 instead of the defaults (e.g. another gas scheme)",
    )
    ap.add_argument(
        "--settle-time",
        type=float,
        default=None,
        help="settling time [s] when the pile is built here (default: the CLI's, 1e-3)",
    )
    ap.add_argument("--save-pile", default=None, help="write the pile built here to this npz")
    ap.add_argument("--repeats", type=int, default=5, help="timed calls per piece (median)")
    ap.add_argument(
        "--block-steps",
        type=int,
        default=None,
        help="DEM steps of the timed block (default: K, the run's own block)",
    )
    ap.add_argument("--skip-paper", action="store_true", help="only part 1")
    ap.add_argument("--skip-default", action="store_true", help="only part 2")
    ap.add_argument(
        "--paper-factors", default="1,10,26", help="coarsening factors N of the projection"
    )
    ap.add_argument(
        "--paper-sizes",
        default="1000,10000,100000",
        help="particle counts of the synthetic piles timed (capped at the case's count)",
    )
    ap.add_argument("--paper-steps", type=int, default=200, help="timed DEM steps per size")
    ap.add_argument(
        "--paper-spacing", type=float, default=0.2e-3, help="gas cell size of the paper case [m]"
    )
    ap.add_argument(
        "--paper-gas-step-s",
        type=float,
        default=None,
        help="use this cfd.step cost [s] on the paper grid instead of timing it",
    )
    ap.add_argument(
        "--quick",
        action="store_true",
        help="short smoke run (short blocks, 2 repeats, N = 10 at 300 and 1000 particles, 0.5 mm paper grid)",
    )
    args = ap.parse_args(argv)
    if args.quick:
        args.repeats = min(args.repeats, 2)
        args.block_steps = min(args.block_steps or 50, 50)
        args.paper_steps = min(args.paper_steps, 20)
        args.paper_sizes = "300,1000"
        args.paper_factors = "10"
        args.paper_spacing = max(args.paper_spacing, 0.5e-3)
        if args.settle_time is None:
            args.settle_time = 2e-5
    return args


def _short(setup: cstep.CoupledSetup, n_steps: int) -> cstep.CoupledSetup:
    """The same set-up with a block of ``n_steps`` DEM steps of the same Δt_DEM."""
    dt_dem = float(setup.dt_dem)
    cc = dataclasses.replace(setup.config, substeps=int(n_steps))
    s = eqx.tree_at(lambda q: q.gas.dt, setup, jnp.asarray(n_steps * dt_dem))
    return cstep.CoupledSetup(
        dem=s.dem,
        gas=s.gas,
        coupling=s.coupling,
        walls=s.walls,
        dem_config=s.dem_config,
        config=cc,
    )


# --- the pieces of one coupling step ------------------------------------------------


def _coupling_part(setup, rec, st: inh.InhalerState, dem, last_fluid, delivered):
    """Everything of ``inhaler.step`` after the DEM block except ``cfd.step``."""
    c = st.coupled
    substep = setup.config.drag_mode == "substep" and setup.config.drag
    correction = delivered - c.booked if substep else None
    ex = cstep.gas_exchange(setup, c.gas, dem.particles, c.primaries, correction)
    # The gas after the step is the one the particles are forced by; its cost is not
    # ours, so the pre-step gas (same shapes) stands in for it.
    drag_force, press = cstep.particle_fluid_force(setup, c.gas, dem.particles, ex)
    nxt = cstep._next_block(setup, dem, c.gas, c.primaries, last_fluid, drag_force, press, c.n + 1)
    out = inh.record(eqx.tree_at(lambda s: s.coupled, st, nxt), rec)
    return out, ex.forcing


def _gas_cycle(setup, n):
    def f(gas, forcing):
        def one(g, _):
            return cfd.step(setup.gas, g, forcing), None

        return jax.lax.scan(one, gas, None, length=n)[0]

    return eqx.filter_jit(f)


def prepare_pieces(setup, rec, state: inh.InhalerState, block_steps, whole=True):
    """``name -> (jitted fn, args, steps it stands for)`` of the pieces of one coupling
    step on ``state``, each compiled (by one untimed call): ``block`` (the DEM block at
    the short length), ``coupling``, and with ``whole`` also ``gas`` (a ``dynamic_every``
    cycle) and ``total`` (``inhaler.step`` with the short block)."""
    short = _short(setup, block_steps)
    c = state.coupled
    block = eqx.filter_jit(lambda s: cstep._dem_block(short, s))
    dem, last, delivered = jax.block_until_ready(block(c))
    coup = eqx.filter_jit(lambda s, d, la, de: _coupling_part(setup, rec, s, d, la, de))
    _, forcing = jax.block_until_ready(coup(state, dem, last, delivered))
    pieces = {
        "block": (block, (c,), block_steps),
        "coupling": (coup, (state, dem, last, delivered), 1),
    }
    if whole:
        n_dyn = int(setup.gas.config.dynamic_every)
        gas_fn = _gas_cycle(setup, n_dyn)
        jax.block_until_ready(gas_fn(c.gas, forcing))
        total = eqx.filter_jit(lambda s: inh.step(short, rec, s))
        jax.block_until_ready(total(state))
        pieces["gas"] = (gas_fn, (c.gas, forcing), n_dyn)
        pieces["total"] = (total, (state,), 1)
    return pieces


def interleaved(cases: dict, repeats: int) -> dict:
    """Every case timed once per round, ``repeats`` rounds (the load of a shared machine
    spreads over all cases alike); ``name -> median seconds per unit`` (a call divided
    by the steps it stands for) and ``name -> [(wall, process CPU) per unit]``."""
    samples = {k: [] for k in cases}
    for _ in range(repeats):
        for name, (fn, a, units) in cases.items():
            t, c = time.perf_counter(), time.process_time()
            jax.block_until_ready(fn(*a))
            samples[name].append(
                ((time.perf_counter() - t) / units, (time.process_time() - c) / units)
            )
    return {k: statistics.median(w for w, _ in v) for k, v in samples.items()}, samples


def cpu_median(samples, name):
    return statistics.median(c for _, c in samples[name])


# --- part 1: the default case -----------------------------------------------------


def default_case(args, say):
    from jaxdpi.cli import inhaler as cli
    from jaxdpi.geometry import ScreenHalerGeometry

    cfg = cli.resolve_settings(argparse.Namespace(config=args.config))
    if args.settle_time is not None:
        cfg["run"]["settle_time"] = args.settle_time
    dose = cli._dose(cfg)
    dem_params = cli._dem_params(cfg)
    gas = cli._gas(cfg)
    geom = ScreenHalerGeometry()
    walls = geom.dem_walls(cohesive=cfg["params"]["wall_cohesion"])
    if args.pile:
        particles, primaries, _ = cli._load_pile(args.pile)
        source = f"read from {args.pile}"
    else:
        t0 = time.perf_counter()
        pile = cli._build_pile(cfg, dose, walls, dem_params, say)
        particles, primaries = pile.particles, pile.primaries
        particles = eqx.tree_at(
            lambda q: (q.v, q.omega), particles, (0 * particles.v, 0 * particles.omega)
        )
        if args.save_pile:
            cli._save_pile(args.save_pile, pile)
        source = (
            f"built here with the CLI's helpers (settle_time {cfg['run']['settle_time']:g} s, "
            f"{time.perf_counter() - t0:.0f} s)"
        )
    rec = inh.Recorder(outlet_x=geom.outlet_x, exit_x=geom.dem_exit_x, cutoff=cfg["run"]["cutoff"])
    # The run's own set-up (its DEM config, skin included); both modes share one DEM start.
    setups, sims = {}, {}
    for mode in ("held", "substep"):
        setups[mode], sims[mode] = cli.coupled_start(
            cfg, particles, dem_params, gas, walls, drag_mode=mode
        )
    s0, sim = setups["held"], sims["held"]
    dem0 = sim.init_state()
    n = int(particles.x.shape[0])
    k = int(s0.config.substeps)
    args.block_steps = min(args.block_steps or k, k)
    gas_dt = float(s0.gas.dt)
    species = np.asarray(particles.species)
    say(
        f"default case: pile {source}; {int((species == mat.CARRIER).sum())} carriers + "
        f"{int((species == mat.API).sum())} API = {n} particles; gas grid "
        f"{s0.gas.config.shape} at {cfg['gas']['spacing'] * 1e3:g} mm, dt_CFD = {gas_dt:.4g} s, "
        f"K = {k} DEM steps of {float(s0.dt_dem):.4g} s; block timed over {args.block_steps} "
        f"steps and scaled by K/{args.block_steps}; CLI drag_mode default "
        f"{cfg['coupling']['drag_mode']!r}"
    )
    cases = {}
    for mode, setup in setups.items():
        state = inh.init_state(setup, dem0, primaries)
        for name, case in prepare_pieces(setup, rec, state, args.block_steps).items():
            cases[f"{mode}/{name}"] = case
    say(f"compiled; timing {len(cases)} pieces interleaved, {args.repeats} rounds")
    med, samples = interleaved(cases, args.repeats)
    spread = {name: (min(w for w, _ in v), max(w for w, _ in v)) for name, v in samples.items()}
    res = {}
    for mode in setups:
        per_step = med[f"{mode}/block"]
        block = per_step * k
        short_total = med[f"{mode}/total"]
        total = short_total + (k - args.block_steps) * per_step
        gas_s, coup_s = med[f"{mode}/gas"], med[f"{mode}/coupling"]
        res[mode] = {"block": block, "gas": gas_s, "coupling": coup_s, "total": total}
        res[mode]["cpu"] = {
            p: cpu_median(samples, f"{mode}/{p}") for p in ("block", "gas", "coupling", "total")
        }
        res[mode]["cpu"]["block"] *= k  # per DEM step -> per block
        res[mode]["cpu"]["total"] += (k - args.block_steps) * res[mode]["cpu"]["block"] / k
        check = (per_step * args.block_steps + gas_s + coup_s) / short_total
        say(
            f"[{mode}] per coupling step: DEM block {block:.4g} s ({per_step * 1e3:.4g} ms/DEM "
            f"step, runs {spread[mode + '/block'][0] * 1e3:.3g}-{spread[mode + '/block'][1] * 1e3:.3g}),"
            f" gas {gas_s:.4g} s, coupling {coup_s:.4g} s, total {total:.4g} s; at the short "
            f"block (dem+gas+coupling)/total = {check:.3f}; process CPU s per call (median): "
            + ", ".join(f"{p} {v:.4g}" for p, v in res[mode]["cpu"].items())
        )
    held, sub = res["held"], res["substep"]
    per_ms = 1e-3 / gas_dt  # coupling steps per simulated ms
    drag_in_block = max(sub["block"] - held["block"], 0.0)
    out = {
        "default_particles": n,
        "default_substeps_K": k,
        "default_dt_cfd_s": gas_dt,
        "default_dt_dem_s": float(s0.dt_dem),
    }
    for mode, r in res.items():
        # substep: the drag evaluated inside the block is coupling, not DEM.
        extra = drag_in_block if mode == "substep" else 0.0
        out[f"default_{mode}_s_per_sim_ms_dem"] = (r["block"] - extra) * per_ms
        out[f"default_{mode}_s_per_sim_ms_gas"] = r["gas"] * per_ms
        coupling = r["coupling"] + extra
        out[f"default_{mode}_s_per_sim_ms_coupling"] = coupling * per_ms
        out[f"default_{mode}_s_per_sim_ms_total"] = r["total"] * per_ms
        out[f"default_{mode}_dem_particle_steps_per_s"] = n * k / r["block"]
        out[f"coupling_fraction_{mode}"] = coupling / held["block"]
    out["substep_drag_over_dem_step"] = drag_in_block / held["block"]
    # The same shares from process CPU time (less disturbed by other processes' load).
    hc, sc = held["cpu"], sub["cpu"]
    drag_cpu = max(sc["block"] - hc["block"], 0.0)
    out["coupling_fraction_held_cpu_time"] = hc["coupling"] / hc["block"]
    out["coupling_fraction_substep_cpu_time"] = (sc["coupling"] + drag_cpu) / hc["block"]
    out["coupling_fraction"] = out[f"coupling_fraction_{cfg['coupling']['drag_mode']}"]
    return out


# --- part 2: the paper's case ------------------------------------------------------


def _fibonacci_sphere(n):
    """(n, 3) unit vectors spread evenly on the sphere (golden-angle spiral)."""
    i = np.arange(n) + 0.5
    z = 1.0 - 2.0 * i / n
    rho = np.sqrt(1.0 - z**2)
    phi = i * math.pi * (3.0 - math.sqrt(5.0))
    return np.stack([rho * np.cos(phi), rho * np.sin(phi), z], axis=1)


def synthetic_pile(dose, n_agglomerates, geom, gap=0.5e-6):
    """Agglomerates (carrier + API touching its surface) on a cubic lattice in a cone.

    The cone has the paper's shape (height / base radius 1.25), is sized for the whole
    dose (:func:`jaxdpi.scenarios.pile.fitted_cone` at the lattice's packing fraction),
    stands at x = 39 mm, and is filled from the bottom (lowest lattice sites first, the
    curved floor respected); only the first ``n_agglomerates`` sites are used.
    """
    from jaxdpi.dem import make_particles
    from jaxdpi.scenarios.pile import fitted_cone

    big = 0.5 * dose.carrier_sim_diameter
    small = 0.5 * dose.api_sim_diameter
    n_api = dose.api_per_carrier_sim
    env = big + 2 * small
    a = 2 * env + gap
    lattice_fill = 4.0 / 3.0 * math.pi * env**3 / a**3
    cone = fitted_cone(dose.carrier_entities, env, fill=0.9 * lattice_fill)
    c = np.asarray(cone.base_centre)
    reach = cone.base_radius
    ax = np.arange(-reach, reach + a, a)
    az = np.arange(0.0, cone.height + 3 * a, a)
    gx, gy, gz = np.meshgrid(ax + c[0], ax, az, indexing="ij")
    pts = np.stack([gx.ravel(), gy.ravel(), gz.ravel()], axis=1)
    r_tube = geom.radius
    floor = r_tube - np.sqrt(np.maximum(r_tube**2 - pts[:, 1] ** 2, 0.0))
    pts[:, 2] += floor + env + gap  # every column starts on the curved floor
    rho = np.hypot(pts[:, 0] - c[0], pts[:, 1])
    h = pts[:, 2] - floor
    inside = rho <= cone.base_radius * (1.0 - h / cone.height) + a
    inside &= np.hypot(pts[:, 1], pts[:, 2] - r_tube) <= r_tube - env - gap
    pts = pts[inside]
    order = np.lexsort((rho[inside], pts[:, 2]))
    pts = pts[order]
    if pts.shape[0] < n_agglomerates:
        raise ValueError(f"cone lattice holds {pts.shape[0]} sites, need {n_agglomerates}")
    pts = pts[:n_agglomerates]
    shell = _fibonacci_sphere(n_api) * (big + small)
    x = np.concatenate([np.vstack([p, p + shell]) for p in pts])
    per = 1 + n_api
    radius = np.tile(np.r_[big, np.full(n_api, small)], n_agglomerates)
    species = np.tile(np.r_[mat.CARRIER, np.full(n_api, mat.API)], n_agglomerates).astype(np.int32)
    density = np.where(species == mat.CARRIER, dose.density_carrier, dose.density_api)
    weight = np.where(species == mat.API, dose.api_weight, 1.0)
    particles = make_particles(x, radius, density, species=species, weight=weight)
    primaries = np.where(species == mat.API, dose.api_primaries, dose.carrier_primaries)
    assert x.shape[0] == n_agglomerates * per
    return particles, primaries, cone


def paper_case(args, say):
    from jaxdpi.cli import inhaler as cli
    from jaxdpi.dem import DEMConfig, DEMParams, Simulation, advise
    from jaxdpi.dem.softening import soften
    from jaxdpi.geometry import ScreenHalerGeometry
    from jaxdpi.scenarios.dose import DoseSpec

    geom = ScreenHalerGeometry()
    walls = geom.dem_walls()
    dem_config = DEMConfig()
    base = DEMParams.create(hamaker=1e-19, hamaker_wall=1e-19, s_min=1e-9)
    params = {
        name: base if e == float(base.young[1]) else soften(base, e)
        for name, e in STIFFNESS.items()
    }
    cfg = cli.resolve_settings(argparse.Namespace(config=None))
    cfg["gas"]["spacing"] = args.paper_spacing
    # Gas at its own stable step for the run (0.9 x safe at the top speed of a run to
    # end_time): the authors' 1e-5 s (implicit) is refused by the explicit scheme.
    gas = cli._gas(cfg)
    say(
        f"paper gas step {float(gas.dt):.3g} s ({gas.config.advection} + "
        f"{gas.config.time_scheme}; authors {PAPER_DT_CFD:g} s)"
    )
    sizes = sorted(int(float(s)) for s in args.paper_sizes.split(","))
    out = {}
    gas_step_s = args.paper_gas_step_s
    for factor in [int(f) for f in args.paper_factors.split(",")]:
        dose = DoseSpec(
            dose_mg=3.5,
            carrier_diameter=70e-6,
            api_diameter=5e-6,
            mass_fraction=0.045,
            api_per_carrier=130,
            method="full" if factor == 1 else "representative",
            factor=factor,
        )
        per = 1 + dose.api_per_carrier_sim
        n_case = dose.carrier_entities * per
        meas = []
        for size in sorted({min(s, n_case) for s in sizes}):
            n_agg = max(1, round(size / per))
            particles, primaries, cone = synthetic_pile(dose, n_agg, geom)
            p_soft = params["E1e7"]
            dts = {k: advise(particles, p, 1.0)["recommended_dt"] for k, p in params.items()}
            setup = inh.build_setup(gas, p_soft, dem_config, walls, dts["E1e7"], drag_mode="held")
            sim = Simulation(
                particles,
                p_soft,
                walls=walls,
                config=dem_config,
                dt=float(setup.dt_dem),
                overlap_tolerance=0.05,
            )
            t0 = time.perf_counter()
            dem0 = sim.init_state()
            state = inh.init_state(setup, dem0, primaries)
            rec = inh.Recorder(outlet_x=geom.outlet_x, exit_x=geom.dem_exit_x)
            if gas_step_s is None:
                # One gas cycle with this pile's forcing (the grid, not the pile, sets it).
                ex = cstep.gas_exchange(
                    setup, state.coupled.gas, state.coupled.dem.particles, state.coupled.primaries
                )
                n_dyn = int(setup.gas.config.dynamic_every)
                gas_fn = _gas_cycle(setup, n_dyn)
                jax.block_until_ready(gas_fn(state.coupled.gas, ex.forcing))
                g, _ = interleaved(
                    {"gas": (gas_fn, (state.coupled.gas, ex.forcing), n_dyn)}, args.repeats
                )
                gas_step_s = g["gas"]
                say(
                    f"paper gas grid {setup.gas.config.shape} at {args.paper_spacing * 1e3:g} mm: "
                    f"{gas_step_s:.4g} s per cfd.step"
                )
            pieces = prepare_pieces(setup, rec, state, args.paper_steps, whole=False)
            t, _ = interleaved(pieces, max(1, min(args.repeats, 3)))
            n = int(particles.x.shape[0])
            meas.append((n, t["block"], t["coupling"]))
            say(
                f"paper N = {factor}: {n_agg} agglomerates, {n} particles (cone R "
                f"{cone.base_radius * 1e3:.2f} mm for the whole dose): {t['block'] * 1e3:.4g} "
                f"ms/DEM step = {n / t['block']:.4g} particle-steps/s, coupling "
                f"{t['coupling']:.4g} s per gas step; set-up + compile "
                f"{time.perf_counter() - t0:.0f} s; advisor dt {dts}"
            )
            out[f"paper_N{factor}_pps_at_{n}"] = n / t["block"]
        # Power law through the two largest sizes (one size: linear in N).
        if len(meas) >= 2:
            (n1, t1, _), (n2, t2, c2) = meas[-2], meas[-1]
            b = math.log(t2 / t1) / math.log(n2 / n1)
        else:
            (n2, t2, c2), b = meas[-1], 1.0
        # Never below linear: small piles are overhead-bound (their cost per particle
        # step falls with size), which says nothing about larger ones.
        b = max(b, 1.0)
        t_case = t2 * (n_case / n2) ** b
        c_case = c2 * n_case / n2
        gas_steps = PAPER_TIME / float(gas.dt)
        extrap = "measured" if n2 == n_case else f"extrapolated from {n2} particles"
        if args.quick:
            extrap += "; SMOKE RUN, tiny piles: not a projection"
        for name in STIFFNESS:
            steps = PAPER_TIME / dts[name]
            hours = (steps * t_case + gas_steps * (gas_step_s + c_case)) / 3600.0
            out[f"paper_case_cpu_hours_per_0.07s_N{factor}_{name}"] = hours
            say(
                f"paper N = {factor} ({n_case} particles, {extrap}, exponent {b:.3f}), {name}: "
                f"dt_DEM {dts[name]:.3g} s -> {steps:.3g} DEM steps x {t_case:.4g} s "
                f"= {steps * t_case / 3600:.4g} h DEM, + {gas_steps:.0f} gas steps x "
                f"({gas_step_s:.3g} s gas + {c_case:.3g} s coupling) = "
                f"{gas_steps * (gas_step_s + c_case) / 3600:.3g} h -> {hours:.4g} CPU hours"
            )
        out[f"paper_case_cpu_hours_per_0.07s_N{factor}"] = out[
            f"paper_case_cpu_hours_per_0.07s_N{factor}_E1e7"
        ]
        out[f"paper_N{factor}_particles"] = n_case
        out[f"paper_N{factor}_size_exponent"] = b
    return out


def main(argv=None) -> int:
    args = _parse(argv)
    print(
        f"device: {jax.devices()[0].device_kind} ({jax.default_backend()}), JAX {jax.__version__}, "
        f"{platform.processor() or platform.machine()}, nproc {os.cpu_count()}, "
        f"load average {' '.join(f'{v:.2f}' for v in os.getloadavg())}",
        flush=True,
    )
    say = lambda *a: print(*a, flush=True)  # noqa: E731
    results = {}
    if not args.skip_default:
        results.update(default_case(args, say))
    if not args.skip_paper:
        results.update(paper_case(args, say))
    print(f"load average at the end: {' '.join(f'{v:.2f}' for v in os.getloadavg())}")
    for name, value in results.items():
        print(f"RESULT {name}={value:.6g}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
