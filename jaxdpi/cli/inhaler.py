"""``jaxdpi inhaler``: the coupled CFD–DEM screen-haler run (the paper's main simulation).

A dose pile is formed and settled on the tube floor (pure DEM), then the inhalation
starts from rest and gas and particles are advanced together (:mod:`jaxdpi.coupling`)
until ``end_time`` or until ``stop_fraction`` of the carriers have left. What crosses the
outlet plane is recorded with its cluster (:mod:`jaxdpi.scenarios.inhaler`).

Outputs in ``--out`` (every file written atomically):

* ``inhaler.h5`` — exit records, time series, particle frames, the resolved config
  (schema in :mod:`jaxdpi.io.inhaler_results`), rewritten at every output;
* ``inhaler_particles.xdmf`` (particles) and ``gas.xdmf`` + ``gas_NNNN.h5`` (gas
  snapshots) for ParaView;
* ``pile.npz`` (the settled pile), ``fig7_pile.png``, ``fig5_midplane.png`` (gas speed with
  carriers), ``exits.png`` (exit profiles, cluster sizes, cumulative DF, DF/FPF over time),
  ``summary.json``;
* ``checkpoint.json`` + ``checkpoint.<digest>.eqx`` after every output; ``--resume``
  continues bit for bit.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from typing import NamedTuple

CHECKPOINT = "checkpoint.json"


def schema():
    """The inhaler configuration schema (``--config FILE.toml``; flags override it)."""
    from jaxdpi.cli import gas as gas_cli
    from jaxdpi.cli.config import Key
    from jaxdpi.dem.forces import TANGENTIAL_CAPS

    return {
        "dose": {
            "n_carriers": Key(10, int | None, "", "carriers in the dose (or give dose_mg)", ge=1),
            "dose_mg": Key(None, float | None, "mg", "dose mass (paper: 3.5)", gt=0),
            "carrier_diameter": Key(70e-6, float, "m", "carrier diameter", gt=0),
            "api_diameter": Key(5e-6, float, "m", "API diameter (paper: 5e-6, 2e-6)", gt=0),
            "density_carrier": Key(1520.0, float, "kg/m^3", "carrier density", gt=0),
            "density_api": Key(1520.0, float, "kg/m^3", "API density (912 in one group)", gt=0),
            "mass_fraction": Key(0.045, float, "", "API mass fraction", gt=0, lt=1),
            "api_per_carrier": Key(
                130, int | None, "", "API per carrier (paper: 130; 0.045 by mass gives 129)", ge=1
            ),
            "method": Key(
                "representative",
                str,
                "",
                "full (N = 1), representative or parcel",
                choices=("full", "representative", "parcel"),
            ),
            "factor": Key(10, int, "", "coarsening factor N (divides the API per carrier)", ge=1),
        },
        "params": {
            "hamaker": Key(1e-19, float, "J", "Hamaker constant, all pairs", gt=0),
            "s_min": Key(1e-9, float, "m", "minimum separation of the vdW law", gt=0),
            "young_sim": Key(
                3e8,
                float,
                "Pa",
                "simulated Young's modulus with the Gu correction (real 1e9; 3e8 keeps the "
                "microscale DF within the seed scatter, 1e8 and 1e7 do not: MICROSCALE_NOTES.md)",
                gt=0,
            ),
            "wall_cohesion": Key(False, bool, "", "particle-wall van der Waals"),
            "tangential_cap": Key(
                "liggghts",
                str,
                "",
                "Coulomb cap: 'liggghts' spring-only at mu|F_n| (authors), 'total' spring+dashpot",
                choices=TANGENTIAL_CAPS,
            ),
        },
        "gas": {
            "spacing": Key(0.5e-3, float, "m", "cell size (paper: 0.2e-3)", gt=0),
            # The built-in default compresses the inhalation (README, INHALER_NOTES.md): the
            # flow the paper's ramp reaches at 0.07 s (70 L/min x 0.07/0.2), in 2 ms.
            "flow_lpm": Key(
                24.5, float, "L/min", "plateau flow (paper: 70, reached at t_ramp = 0.2)", gt=0
            ),
            "ramp_rate": Key(
                None, float | None, "m/s^2", "inlet ramp rate (default: plateau at t_ramp)", gt=0
            ),
            "t_ramp": Key(2e-3, float, "s", "ramp duration, without ramp_rate (paper: 0.2)", gt=0),
            "model": Key(
                "dynamic", str, "", "sub-grid model", choices=("dynamic", "smagorinsky", "none")
            ),
            **gas_cli.scheme_keys(),
        },
        "coupling": {
            "drag_law": Key(
                "wen_yu",
                str,
                "",
                "drag law",
                choices=("wen_yu", "di_felice", "beetstra", "koch_hill"),
            ),
            "drag_mode": Key(
                "held",
                str,
                "",
                "drag held over the DEM block (CFDEMcoupling) or re-evaluated every DEM step",
                choices=("held", "substep"),
            ),
            "cfd_dt": Key(
                None,
                float | None,
                "s",
                "gas step (default: 0.9 x safe at the run's top speed)",
                gt=0,
            ),
            "pressure_force": Key(True, bool, "", "pressure-gradient force on particles"),
            "buoyancy": Key(
                False, bool, "", "Archimedes force -rho_f V g on particles in the gas (no reaction)"
            ),
            "eps_min": Key(0.3, float, "", "lower clip of the gas volume fraction", gt=0, lt=1),
            "dem_dt": Key(None, float | None, "s", "DEM step (default: advisor)", gt=0),
            "dem_skin": Key(
                5e-6,
                float,
                "m",
                "Verlet skin of the DEM neighbour lists: lists are rebuilt when a particle "
                "moved half of it (0.5e-6 rebuilt every ~2 steps once the dose flies; "
                "INHALER_NOTES.md)",
                gt=0,
            ),
            "dem_pair_kernel": Key(
                "auto",
                str,
                "",
                "pair-force kernel: 'auto' = fused C++ ('native') on a CPU with a compiler, "
                "else 'xla'; same forces to round-off",
                choices=("auto", "native", "xla"),
            ),
        },
        "run": {
            "end_time": Key(
                0.025, float, "s", "longest inhalation time simulated (paper: 0.07)", gt=0
            ),
            "stop_fraction": Key(
                0.9, float, "", "stop once this fraction of carriers left", gt=0, le=1
            ),
            "output_interval": Key(1e-3, float, "s", "time between outputs and checkpoints", gt=0),
            "gas_every": Key(5, int, "", "gas snapshot every this many outputs", ge=1),
            "seed": Key(0, int, "", "seed of the pile", ge=0),
            "settle_time": Key(1e-3, float, "s", "pile settling time before the quench", gt=0),
            "cone": Key(
                "paper",
                str,
                "",
                "dose cone: the paper's (docs/physics.md §6: r 0.8 mm, h 1 mm) or one of that shape fitted to the dose",
                choices=("paper", "fitted"),
            ),
            "cutoff": Key(5e-6, float, "m", "FPF volume-equivalent diameter cut-off", gt=0),
        },
    }


def add_parser(subparsers):
    p = subparsers.add_parser(
        "inhaler",
        help="coupled CFD-DEM run of the screen-haler: pile, inhalation, DF/FPF at the outlet",
        description="Coupled CFD-DEM screen-haler run: a dose pile settled on the floor, "
        "the inhalation from rest, and DF/FPF of what leaves. Settings: defaults, then "
        "--config FILE.toml, then the flags.",
        epilog="`jaxdpi inhaler --print-config` prints every setting with unit and range; "
        "examples/inhaler.toml is the default case, examples/inhaler_paper_*.toml the "
        "paper's Table 4 cases (too big for a CPU; see README).",
    )
    keep = argparse.SUPPRESS
    sch = schema()  # the defaults shown in the help come from the one schema

    def default(flag):
        return f"({sch[FLAG_KEYS[flag]][flag].default:g})"

    p.add_argument("--config", metavar="FILE.toml", help="TOML configuration")
    p.add_argument("--print-config", action="store_true", help="print the settings and exit")
    p.add_argument(
        "--n-carriers", type=int, default=keep, help=f"carriers in the dose {default('n_carriers')}"
    )
    p.add_argument("--method", choices=["full", "representative", "parcel"], default=keep)
    p.add_argument(
        "--factor", type=int, default=keep, help=f"coarsening factor N {default('factor')}"
    )
    p.add_argument(
        "--hamaker", type=float, default=keep, help=f"Hamaker constant [J] {default('hamaker')}"
    )
    p.add_argument(
        "--end-time",
        type=float,
        default=keep,
        help=f"longest simulated time [s] {default('end_time')}; the run stops earlier once "
        f"[run] stop_fraction {sch['run']['stop_fraction'].default:g} of the carriers left",
    )
    p.add_argument(
        "--spacing", type=float, default=keep, help=f"gas cell size [m] {default('spacing')}"
    )
    p.add_argument("--seed", type=int, default=keep, help=f"pile seed {default('seed')}")
    p.add_argument("--out", default="inhaler_out", help="output directory")
    p.add_argument("--resume", action="store_true", help="continue the run in --out")
    p.add_argument("--quiet", action="store_true", help="no progress bar or per-output lines")
    p.add_argument(
        "--compare",
        nargs="+",
        metavar="RUN_DIR",
        help="no run: draw the Fig. 6-style FPF/DF chart of finished runs into --out",
    )
    return p


def compare(run_dirs, out) -> int:
    """Fig. 6a-style chart of the finished runs in ``run_dirs`` (their summary.json)."""
    import tomllib

    from jaxdpi.io import inhaler_results
    from jaxdpi.plot.inhaler import comparison_figure

    labels, summaries = [], []
    for d in run_dirs:
        path = os.path.join(d, "summary.json")
        if not os.path.exists(path):
            raise ValueError(f"--compare: {d!r} holds no finished run (no summary.json)")
        with open(path) as f:
            summaries.append(json.load(f))
        res = inhaler_results.read_results(os.path.join(d, "inhaler.h5"))
        dose = tomllib.loads(str(res["attrs"]["config_toml"]))["dose"]
        factor = 1 if dose["method"] == "full" else dose["factor"]
        labels.append(f"{dose['method']} N={factor}")
    os.makedirs(out, exist_ok=True)
    comparison_figure(labels, summaries, os.path.join(out, "fig6_comparison.png"))
    print(f"[inhaler] {os.path.join(out, 'fig6_comparison.png')}: {', '.join(labels)}")
    return 0


FLAG_KEYS = {
    "n_carriers": "dose",
    "method": "dose",
    "factor": "dose",
    "hamaker": "params",
    "end_time": "run",
    "spacing": "gas",
    "seed": "run",
}


def resolve_settings(args) -> dict:
    """Defaults, then ``--config``, then the flags given (all checked; nothing written)."""
    from jaxdpi.cli import config

    sch = schema()
    cfg = config.load(args.config, sch)
    given = {}
    for key, section in FLAG_KEYS.items():
        if hasattr(args, key):
            given.setdefault(section, {})[key] = getattr(args, key)
    config.check(given, sch, source="command line")
    for section, values in given.items():
        cfg[section].update(values)
    # Keys whose default is None (TOML has no null) are absent: make them explicit.
    for section, keys in sch.items():
        for k in keys:
            cfg[section].setdefault(k, None)
    return cfg


# --- building the run (pure set-up, no files) ---------------------------------


def _dose(cfg):
    from jaxdpi.scenarios.dose import DoseSpec

    d = cfg["dose"]
    return DoseSpec(
        dose_mg=d["dose_mg"],
        n_carriers=None if d["dose_mg"] is not None else d["n_carriers"],
        carrier_diameter=d["carrier_diameter"],
        api_diameter=d["api_diameter"],
        density_carrier=d["density_carrier"],
        density_api=d["density_api"],
        mass_fraction=d["mass_fraction"],
        api_per_carrier=d["api_per_carrier"],
        method=d["method"],
        factor=1 if d["method"] == "full" else d["factor"],
    )


def _dem_params(cfg):
    from jaxdpi.dem import DEMParams
    from jaxdpi.dem.softening import soften

    p = cfg["params"]
    params = DEMParams.create(hamaker=p["hamaker"], hamaker_wall=p["hamaker"], s_min=p["s_min"])
    real = float(params.young[1])
    if p["young_sim"] > real:
        raise ValueError(f"young_sim must be <= the real modulus {real:g} Pa, got {p['young_sim']}")
    return params if p["young_sim"] == real else soften(params, p["young_sim"])


def _gas(cfg):
    from jaxdpi import cfd

    g = cfg["gas"]
    return cfd.screen_haler(
        g["spacing"],
        peak_flow_lpm=g["flow_lpm"],
        ramp_rate=g["ramp_rate"],
        t_ramp=g["t_ramp"],
        model=g["model"],
        advection=g["advection"],
        time_scheme=g["time_scheme"],
        variable_eps=True,
        until=cfg["run"]["end_time"],
        dt=cfg["coupling"]["cfd_dt"],
    )


def _json_safe(x):
    """``x`` with NaN/inf floats as None (strict JSON: e.g. DF of what left, when nothing has)."""
    if isinstance(x, dict):
        return {k: _json_safe(v) for k, v in x.items()}
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def coupled_setup(cfg, gas, dem_params, dem_config, walls, dem_dt, drag_mode=None):
    """The coupled set-up of a resolved config (``drag_mode`` overrides the config's)."""
    from jaxdpi.scenarios import inhaler as inh

    c = cfg["coupling"]
    return inh.build_setup(
        gas,
        dem_params,
        dem_config,
        walls,
        dem_dt,
        eps_min=c["eps_min"],
        drag_law=c["drag_law"],
        drag_mode=drag_mode or c["drag_mode"],
        pressure_force=c["pressure_force"],
        buoyancy=c["buoyancy"],
    )


# Keys that choose how, not what, is computed: a checkpoint resumes whatever they are
# (a run may be resumed on a machine without a compiler, or on a GPU).
_NOT_SETTINGS = {"coupling": ("dem_pair_kernel",)}


def _settings_json(cfg) -> dict:
    """The settings a resume must repeat: the config, less :data:`_NOT_SETTINGS`."""
    out = json.loads(json.dumps(cfg))
    for section, keys in _NOT_SETTINGS.items():
        for key in keys:
            out.get(section, {}).pop(key, None)
    return out


def coupled_start(
    cfg, particles, dem_params, gas, walls, *, drag_mode=None, overlap_tolerance=0.05
):
    """``(setup, sim)`` of a resolved config for a pile's ``particles``: the coupled
    set-up (DEM step from the advisor unless ``[coupling] dem_dt`` is set) and the DEM
    :class:`~jaxdpi.dem.Simulation` whose ``init_state()`` starts the inhalation. The one
    place the run, the benchmarks and the experiments build them (``drag_mode``
    overrides the config's)."""
    from jaxdpi.dem import Simulation, advise

    dem_config = _dem_config(cfg)
    dem_dt = cfg["coupling"]["dem_dt"] or advise(particles, dem_params, 1.0)["recommended_dt"]
    setup = coupled_setup(cfg, gas, dem_params, dem_config, walls, dem_dt, drag_mode)
    sim = Simulation(
        particles,
        dem_params,
        walls=walls,
        config=dem_config,
        dt=float(setup.dt_dem),
        overlap_tolerance=overlap_tolerance,
    )
    return setup, sim


class SavedRun(NamedTuple):
    """A ``jaxdpi inhaler`` run's last checkpoint, rebuilt (:func:`load_saved_run`)."""

    cfg: dict  # the run's settings (built-in defaults for keys it predates)
    setup: object  # coupling.CoupledSetup
    state: object  # scenarios.inhaler.InhalerState at the checkpoint
    dem_params: object
    gas: object
    walls: tuple
    saved: dict  # the settings exactly as the checkpoint header holds them


def load_saved_run(run: str) -> SavedRun:
    """The state of a run's last checkpoint with the set-up that advances it, for the
    benchmarks and experiments that start from a run's flowing state.

    Settings come from the checkpoint's header (a key the run predates takes its
    built-in default), the pile from ``run/pile.npz``.

    Raises:
        FileNotFoundError if ``run`` holds no checkpoint.
    """
    import equinox as eqx

    from jaxdpi.geometry import ScreenHalerGeometry
    from jaxdpi.io.checkpoint import read_header
    from jaxdpi.runner import Checkpoint
    from jaxdpi.runner.dem import with_list_sizes
    from jaxdpi.scenarios import inhaler as inh

    path = os.path.join(run, CHECKPOINT)
    if not os.path.exists(path):
        raise FileNotFoundError(f"{run!r} holds no `jaxdpi inhaler` checkpoint ({CHECKPOINT})")
    saved = read_header(path, kind="inhaler")["settings"]
    cfg = {
        section: {name: key.default for name, key in keys.items()} | saved.get(section, {})
        for section, keys in schema().items()
    }
    dem_params, gas = _dem_params(cfg), _gas(cfg)
    walls = ScreenHalerGeometry().dem_walls(cohesive=cfg["params"]["wall_cohesion"])
    particles, primaries, _ = _load_pile(os.path.join(run, "pile.npz"))
    setup, sim = coupled_start(cfg, particles, dem_params, gas, walls)
    template = inh.init_state(setup, sim.init_state(), primaries)

    def like(header):
        dem = with_list_sizes(template.coupled.dem, header["skeleton"])
        return eqx.tree_at(lambda s: s.coupled.dem, template, dem)

    state = Checkpoint(path, kind="inhaler", settings=saved).load(like)[0]
    return SavedRun(cfg, setup, state, dem_params, gas, walls, saved)


def _dem_config(cfg):
    from jaxdpi.dem import DEMConfig

    # The skin only decides how often the lists are rebuilt and how many empty slots
    # they carry; the forces are the same for any skin (tests/test_list_regrowth.py).
    return DEMConfig(
        tangential_cap=cfg["params"]["tangential_cap"],
        skin=cfg["coupling"]["dem_skin"],
        pair_kernel=cfg["coupling"].get("dem_pair_kernel", "auto"),  # runs before this key: auto
    )


def _build_pile(cfg, dose, walls, dem_params, say):
    import numpy as np

    from jaxdpi.scenarios.pile import build_pile

    t0 = time.perf_counter()
    cone = None
    if cfg["run"]["cone"] == "fitted":
        from jaxdpi.scenarios.pile import fitted_cone

        envelope = 0.5 * dose.carrier_sim_diameter + dose.api_sim_diameter
        cone = fitted_cone(dose.carrier_entities, envelope)
    pile = build_pile(
        dose,
        cone=cone,
        walls=walls,
        params=dem_params,
        config=_dem_config(cfg),
        seed=cfg["run"]["seed"],
        max_settle_time=cfg["run"]["settle_time"],
        settle_window=min(0.5e-3, 0.5 * cfg["run"]["settle_time"]),
        return_unsettled=True,
    )
    p = pile.particles
    say(
        f"[inhaler] pile: {int((np.asarray(p.species) == 0).sum())} carriers, "
        f"{int((np.asarray(p.species) == 1).sum())} API entities, settled "
        f"{pile.stats.get('settle_time', float('nan')) * 1e3:.2f} ms "
        f"({'criterion met' if pile.stats.get('settled') else 'quenched at settle_time'}), "
        f"{time.perf_counter() - t0:.0f} s"
    )
    return pile


def _save_pile(path, pile):
    import numpy as np

    from jaxdpi.io.atomic import atomic_write_file

    p = pile.particles
    arrays = {
        "x": np.asarray(p.x),
        "radius": np.asarray(p.radius),
        "mass": np.asarray(p.mass),
        "weight": np.asarray(p.weight),
        "species": np.asarray(p.species),
        "primaries": np.asarray(pile.primaries),
        "agglomerate": np.asarray(pile.agglomerate),
    }
    atomic_write_file(path, lambda tmp: np.savez(tmp, **arrays))


def _load_pile(path):
    import jax.numpy as jnp
    import numpy as np

    from jaxdpi.dem import Particles

    d = np.load(path, allow_pickle=False)
    n = d["x"].shape[0]
    particles = Particles(
        x=jnp.asarray(d["x"]),
        v=jnp.zeros((n, 3)),
        omega=jnp.zeros((n, 3)),
        radius=jnp.asarray(d["radius"]),
        mass=jnp.asarray(d["mass"]),
        weight=jnp.asarray(d["weight"]),
        species=jnp.asarray(d["species"]),
        active=jnp.ones(n, bool),
        pid=jnp.arange(n, dtype=jnp.int32),
    )
    return particles, d["primaries"], d["agglomerate"]


def main(args) -> int:  # noqa: C901 - one linear script of a run
    import equinox as eqx
    import numpy as np

    from jaxdpi import cfd
    from jaxdpi.cfd import _diagnostics, _run, figures
    from jaxdpi.cli import config
    from jaxdpi.dem.interactions import resolved_pair_kernel
    from jaxdpi.geometry import ScreenHalerGeometry
    from jaxdpi.io import hdf5_fields, inhaler_results, xdmf_fields, xdmf_particles
    from jaxdpi.io.atomic import atomic_write_text
    from jaxdpi.io.checkpoint import CheckpointError, SettingsDiffer
    from jaxdpi.io.describe import provenance
    from jaxdpi.runner import Checkpoint, Progress, drive
    from jaxdpi.runner.dem import (
        advance_regrowing,
        list_sizes,
        regrowth_block,
        shrunk_to_need,
        with_list_sizes,
    )
    from jaxdpi.scenarios import inhaler as inh

    if getattr(args, "compare", None):
        return compare(args.compare, args.out)
    cfg = resolve_settings(args)
    if args.print_config:
        sys.stdout.write(config.to_toml(cfg, schema(), title="jaxdpi inhaler settings (TOML)"))
        return 0
    quiet = args.quiet
    say = (lambda *a: None) if quiet else print
    # Everything that can be refused is checked before anything is written.
    dose = _dose(cfg)
    dem_params = _dem_params(cfg)
    gas = _gas(cfg)
    geom = ScreenHalerGeometry()
    walls = geom.dem_walls(cohesive=cfg["params"]["wall_cohesion"])
    settings = _settings_json(cfg)
    ck = Checkpoint(
        os.path.join(args.out, CHECKPOINT),
        kind="inhaler",
        settings=settings,
        skeleton=lambda s: list_sizes(s.coupled.dem),
    )
    pile_path = os.path.join(args.out, "pile.npz")
    resume = False
    if ck.exists():
        if not args.resume:
            raise ValueError(
                f"--out={args.out!r} already holds a run ({CHECKPOINT}); pass --resume to "
                "continue it, or choose another --out"
            )
        try:
            ck.header()
        except SettingsDiffer as exc:
            text = ", ".join(f"{k}={w!r} (run: {s!r})" for k, (w, s) in exc.differ.items())
            raise ValueError(
                f"--resume: settings differ from the run in {args.out}: {text}"
            ) from None
        except CheckpointError as exc:
            raise ValueError(f"--resume: {exc}") from None
        resume = True
    elif os.path.isdir(args.out) and os.listdir(args.out) and not os.path.exists(pile_path):
        raise ValueError(f"--out={args.out!r} is not empty and holds no run; choose another --out")
    os.makedirs(args.out, exist_ok=True)

    if os.path.exists(pile_path):
        particles, primaries, agglomerate = _load_pile(pile_path)
        say(f"[inhaler] pile read from {pile_path}")
    else:
        pile = _build_pile(cfg, dose, walls, dem_params, say)
        particles, primaries, agglomerate = pile.particles, pile.primaries, pile.agglomerate
        particles = eqx.tree_at(
            lambda q: (q.v, q.omega), particles, (0 * particles.v, 0 * particles.omega)
        )
        _save_pile(pile_path, pile)
        from jaxdpi.plot.pile import fig7

        fig7({f"{dose.method}, N = {dose.factor}": pile}, os.path.join(args.out, "fig7_pile.png"))
    setup, sim = coupled_start(cfg, particles, dem_params, gas, walls)
    state = inh.init_state(setup, sim.init_state(), primaries)
    rec = inh.Recorder(outlet_x=geom.outlet_x, exit_x=geom.dem_exit_x, cutoff=cfg["run"]["cutoff"])
    gas_dt = float(setup.gas.dt)
    steps_per_chunk = max(1, round(cfg["run"]["output_interval"] / gas_dt))
    n_chunks = math.ceil(cfg["run"]["end_time"] / (steps_per_chunk * gas_dt) - 1e-9)
    n = particles.x.shape[0]
    say(
        f"[inhaler] {n} particles, gas grid {setup.gas.config.shape}, dt_CFD = {gas_dt:.3g} s, "
        f"K = {setup.config.substeps} DEM steps of {float(setup.dt_dem):.3g} s, "
        f"{n_chunks} outputs of {steps_per_chunk} coupling steps, "
        f"{resolved_pair_kernel(setup.dem_config)} pair kernel"
    )
    series, frames_x, frames_t, snapshots = {}, [], [], []
    start_chunk, stats = 0, None
    if resume:

        def like(header):
            return eqx.tree_at(
                lambda s: s.coupled.dem,
                state,
                with_list_sizes(state.coupled.dem, header["skeleton"]),
            )

        state, start_chunk, stats, progress = ck.load(like)
        old = inhaler_results.read_results(os.path.join(args.out, "inhaler.h5"))
        series = {k: list(v[:start_chunk]) for k, v in old["timeseries"].items()}
        frames_x = list(old["frames"]["x"][:start_chunk])
        frames_t = list(old["frames"]["time"][:start_chunk])
        snapshots = [tuple(s) for s in progress.get("snapshots", [])]
        say(
            f"[inhaler] resuming: output {start_chunk}/{n_chunks}, t = {1e3 * float(state.coupled.dem.time):.2f} ms"
        )
    ck.extra = lambda: {"snapshots": snapshots}
    run_toml = config.to_toml(cfg, schema(), comments=False)  # in inhaler.h5 and snapshots

    compiled = eqx.filter_jit(lambda s, m: inh.advance(setup, rec, s, m))  # m: static
    # an overflowing list redoes one tenth of an output, not the whole output
    block = regrowth_block(steps_per_chunk)

    def advance_chunk(s):
        # Lists sized for the pile outlive it: before each chunk, cut the ones the flying
        # dose no longer needs (contents kept, the trajectory unchanged; one
        # recompilation). Decided from the chunk's start state alone, so a resumed run
        # cuts exactly where the uninterrupted one did.
        dem, cut = shrunk_to_need(s.coupled.dem, setup.walls)
        if cut:
            say(f"[inhaler] neighbour lists cut to what the particles now need: {list_sizes(dem)}")
            s = eqx.tree_at(lambda q: q.coupled.dem, s, dem)
        # An in-jit rebuild that drops pairs sets the overflow flag: the lists are grown and
        # that block redone from its start (one recompilation); the checkpoint then
        # records the new sizes.
        return advance_regrowing(
            compiled,
            s,
            steps_per_chunk,
            block,
            get_dem=lambda q: q.coupled.dem,
            set_dem=lambda q, dem: eqx.tree_at(lambda r: r.coupled.dem, q, dem),
            on_growth=lambda dem: say(
                f"[inhaler] a neighbour list overflowed; lists grown to {list_sizes(dem)}, block redone"
            ),
        )

    last = {}

    def check(s):
        p = s.coupled.dem.particles
        if not bool(np.all(np.isfinite(np.asarray(p.x)))):
            raise FloatingPointError("non-finite particle positions: the run is unstable")
        last["diag"] = _run.check_stable(setup.gas, s.coupled.gas)

    def on_chunk(k, s):
        summ = inh.exit_summary(s)
        bal = inh.api_balance(s, walls)
        if abs(bal["error"]) > 1e-9 * bal["dose"]:
            raise RuntimeError(f"API conservation broken: {bal}")
        diag = last["diag"]
        t = float(s.coupled.dem.time)
        row = {
            "time": t,
            "inlet_speed": float(cfd.inlet_speed(setup.gas, t)),
            "carriers_inside": 1.0 - summ["carrier_exited_fraction"],
            "api_exited": summ["api_exited_fraction"],
            "df_exit": summ["df_exit"],
            "fpf_exit": summ["fpf_exit"],
            "df_dose": summ["df_dose"],
            "fpf_dose": summ["fpf_dose"],
            "df_inside": inh.df_inside(s),
            "api_on_walls": bal["on_walls"] / bal["dose"],
            "dp": float(diag.get("dp", float("nan"))),
            "courant": float(_run.courant(setup.gas, diag)),
            "gas_dt_over_stable": float(diag["dt_over_stable"]),
            "max_gas_speed": float(diag["max_speed"]),
        }
        warning = _run.stability_warning(setup.gas, diag)
        if warning and not last.get("warned"):
            print(f"[inhaler] {warning}", file=sys.stderr)  # once per run
            last["warned"] = True
        for key, v in row.items():
            series.setdefault(key, []).append(v)
        frames_x.append(np.asarray(s.coupled.dem.particles.x))
        frames_t.append(t)
        if (k + 1) % cfg["run"]["gas_every"] == 0 or k + 1 == n_chunks:
            name = f"gas_{len(snapshots):04d}.h5"
            fields = _diagnostics.cell_fields(setup.gas, s.coupled.gas)
            hdf5_fields.write_snapshot(
                os.path.join(args.out, name),
                {q: fields[q] for q in ("velocity", "pressure", "nu_t", "eps")},
                time=t,
                spacing=setup.gas.config.spacing,
                origin=setup.gas.config.origin,
                shape=setup.gas.config.shape,
                config_toml=run_toml,
            )
            snapshots.append((t, name))
            xdmf_fields.write_xdmf(
                os.path.join(args.out, "gas.xdmf"),
                snapshots,
                shape=setup.gas.config.shape,
                spacing=setup.gas.config.spacing,
                origin=setup.gas.config.origin,
                fields={"velocity": 3, "pressure": 1, "nu_t": 1, "eps": 1},
            )
        _write(s, summ, finished=False)
        if not quiet:
            bar.write(
                f"[inhaler] t = {1e3 * t:.2f} ms: inlet {row['inlet_speed']:.2f} m/s, carriers "
                f"inside {row['carriers_inside']:.3f}, API exited {row['api_exited']:.3f}, "
                f"DF/FPF of what left {row['df_exit']:.3f}/{row['fpf_exit']:.3f}, Courant "
                f"{row['courant']:.2f}, gas dt/stable {row['gas_dt_over_stable']:.2f}, "
                f"{stats_now.last_s:.1f} s/output"
            )

    def _write(s, summ, finished):
        p = s.coupled.dem.particles
        inhaler_results.write_results(
            os.path.join(args.out, "inhaler.h5"),
            attrs={
                "config_toml": run_toml,
                **provenance(),
                "time": float(s.coupled.dem.time),
                "finished": bool(finished),
            },
            particles={
                "pid": np.asarray(p.pid),
                "species": np.asarray(p.species),
                "radius": np.asarray(p.radius),
                "primaries": np.asarray(s.coupled.primaries),
                "agglomerate": np.asarray(agglomerate),
            },
            exits={
                "exit_time": np.asarray(s.exit_time),
                "exit_position": np.asarray(s.exit_pos),
                "exit_detached": np.asarray(s.exit_detached),
                "exit_fine": np.asarray(s.exit_fine),
                "exit_members": np.asarray(s.exit_members),
                "detach_time": np.asarray(s.detach_time),
                "detach_x": np.asarray(s.detach_x),
            },
            series={k: np.asarray(v) for k, v in series.items()},
            frames={"x": np.asarray(frames_x).reshape(-1, n, 3), "time": np.asarray(frames_t)},
            summary=summ,
        )
        xdmf_particles.write_xdmf(
            os.path.join(args.out, "inhaler_particles.xdmf"),
            os.path.join(args.out, "inhaler.h5"),
            "/frames",
            len(frames_t),
            n,
            times=frames_t,
        )

    def finished(s):
        return inh.exit_summary(s)["carrier_exited_fraction"] >= cfg["run"]["stop_fraction"]

    from jaxdpi.runner import RunStats

    stats_now = stats or RunStats()
    bar = Progress(
        cfg["run"]["end_time"] * 1e3,
        "[inhaler]",
        enabled=not quiet,
        unit="ms",
        initial=1e3 * float(state.coupled.dem.time),
    )
    t_wall = time.perf_counter()
    state = drive(
        advance_chunk,
        state,
        n_chunks=n_chunks,
        start_chunk=start_chunk,
        check=check,
        on_chunk=on_chunk,
        checkpoint=ck,
        progress=bar,
        measure=lambda k, s: 1e3 * float(s.coupled.dem.time),
        label="inhaler",
        quiet=quiet,
        stats=stats_now,
        until=finished,
    )
    summ = inh.exit_summary(state)
    _write(state, summ, finished=True)
    per_chunk, warm = stats_now.seconds_per_chunk()
    sim_ms_per_chunk = 1e3 * steps_per_chunk * gas_dt
    summary = {
        **summ,
        "balance": inh.api_balance(state, walls),
        "particles": n,
        "substeps": setup.config.substeps,
        "dt_cfd": gas_dt,
        "dt_dem": float(setup.dt_dem),
        "wall_s_this_session": time.perf_counter() - t_wall,
        "wall_s_per_simulated_ms": per_chunk / sim_ms_per_chunk,
        "wall_s_per_simulated_ms_excludes_compile": warm,
    }
    atomic_write_text(
        os.path.join(args.out, "summary.json"),
        json.dumps(_json_safe(summary), indent=2, allow_nan=False),
    )
    from jaxdpi.plot.inhaler import exit_figure

    results = inhaler_results.read_results(os.path.join(args.out, "inhaler.h5"))
    cone_x = geom.pile_cone().axis_x
    exit_figure(
        results,
        os.path.join(args.out, "exits.png"),
        cone_x,
        title=f"{dose.method}, N = {dose.factor}",
    )
    p = state.coupled.dem.particles
    carriers = np.asarray(p.x)[(np.asarray(p.species) == 0) & np.asarray(p.active)]
    figures.midplane_speed(
        setup.gas, state.coupled.gas, os.path.join(args.out, "fig5_midplane.png"), points=carriers
    )
    say(
        f"[inhaler] done at t = {1e3 * summ['time']:.2f} ms: carriers left {summ['carrier_exited_fraction']:.3f}, "
        f"API left {summ['api_exited_fraction']:.3f}; of the API that left DF {summ['df_exit']:.3f}, "
        f"FPF {summ['fpf_exit']:.3f}; {summary['wall_s_per_simulated_ms']:.2f} s per simulated ms "
        f"({'compile excluded' if warm else 'compile included'}). Results in {args.out}/"
    )
    return 0
