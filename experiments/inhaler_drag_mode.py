"""Held vs substep drag on the inhaler case: what the drag mode changes in the physics.

Both runs start from the same settled pile (``--pile``, a ``pile.npz`` written by
``jaxdpi inhaler`` or ``benchmarks/bench_inhaler.py --save-pile``) with the gas at rest,
under the same settings (``--config``, a ``jaxdpi inhaler`` TOML; its
``[coupling] drag_mode`` is overridden), and advance ``[run] end_time`` in chunks of
``[run] output_interval``. After every chunk the script prints, per species (carrier,
API), the max and rms over particles of |Δx| [m] and |Δv| [m/s] between the two modes,
next to the scale of the quantities (rms |v|, rms displacement from the pile), the total
fluid force on the particles [N] in each mode, the exited counts, and max |Δu| of the gas.

    python experiments/inhaler_drag_mode.py --pile P.npz --config C.toml [--save R.npz]

Ends with ``RESULT name=value`` lines (last chunk).
"""

from __future__ import annotations

import argparse
import math
import time

import equinox as eqx
import numpy as np

from jaxdpi import materials as mat
from jaxdpi.cli import inhaler as cli
from jaxdpi.dem.chunks import rebuild_host
from jaxdpi.geometry import ScreenHalerGeometry
from jaxdpi.runner.dem import list_sizes, with_list_sizes
from jaxdpi.scenarios import inhaler as inh

MODES = ("held", "substep")


def _snapshot(state: inh.InhalerState) -> dict:
    """Host copies of what is compared (positions m, velocities m/s, forces N)."""
    c = state.coupled
    p = c.dem.particles
    return {
        "t": float(c.dem.time),
        "x": np.asarray(p.x),
        "v": np.asarray(p.v),
        "active": np.asarray(p.active),
        "fluid_force": np.asarray(c.fluid_force),
        "exited": np.asarray(np.isfinite(state.exit_time)),
        "u": [np.asarray(f) for f in c.gas.u],
    }


def _stats(d: np.ndarray) -> tuple[float, float]:
    """(max, rms) of the row norms of ``d`` (n, 3); NaN for no rows."""
    if d.shape[0] == 0:
        return math.nan, math.nan
    n = np.linalg.norm(d, axis=1)
    return float(n.max()), float(np.sqrt(np.mean(n**2)))


def _grown(state: inh.InhalerState, walls, factor: int) -> inh.InhalerState:
    """``state`` with its pair lists ``factor`` x larger, wall lists one slot per particle,
    rebuilt (host side). The coupled block rebuilds its lists in-jit but cannot grow them,
    and the flow moves the pile far from its settled contacts."""
    dem = state.coupled.dem
    n = dem.particles.x.shape[0]
    sizes = list_sizes(dem)
    sizes = {
        "pair_lists": [[factor * c + 16, p] for c, p in sizes["pair_lists"]],
        "wall_lists": [max(c, n) for c in sizes["wall_lists"]],
    }
    dem = rebuild_host(walls, with_list_sizes(dem, sizes))
    return eqx.tree_at(lambda s: s.coupled.dem, state, dem)


def compare(a: dict, b: dict, x0: np.ndarray, species: np.ndarray) -> dict:
    """Differences between snapshots ``a`` (held) and ``b`` (substep) at the same time."""
    out = {}
    both = a["active"] & b["active"]
    for name, sp in (("carrier", mat.CARRIER), ("api", mat.API)):
        m = both & (species == sp)
        out[f"{name}_dx_max"], out[f"{name}_dx_rms"] = _stats(a["x"][m] - b["x"][m])
        out[f"{name}_dv_max"], out[f"{name}_dv_rms"] = _stats(a["v"][m] - b["v"][m])
        out[f"{name}_v_max"], out[f"{name}_v_rms"] = _stats(a["v"][m])
        out[f"{name}_disp_max"], out[f"{name}_disp_rms"] = _stats(a["x"][m] - x0[m])
        for mode, s in (("held", a), ("substep", b)):
            out[f"{name}_exited_{mode}"] = int((s["exited"] & (species == sp)).sum())
    for mode, s in (("held", a), ("substep", b)):
        f = s["fluid_force"][s["active"]].sum(axis=0)
        out[f"fluid_force_x_{mode}"] = float(f[0])
        out[f"fluid_force_norm_{mode}"] = float(np.linalg.norm(f))
    out["fluid_force_total_rel_diff"] = float(
        np.linalg.norm(a["fluid_force"][a["active"]].sum(0) - b["fluid_force"][b["active"]].sum(0))
        / max(out["fluid_force_norm_held"], 1e-300)
    )
    out["gas_du_max"] = max(float(np.abs(fa - fb).max()) for fa, fb in zip(a["u"], b["u"]))
    out["gas_u_max"] = max(float(np.abs(fa).max()) for fa in a["u"])
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pile", required=True, help="pile.npz to start both runs from")
    ap.add_argument("--config", default=None, help="jaxdpi inhaler TOML")
    ap.add_argument("--save", default=None, help="npz of the final snapshots of both modes")
    args = ap.parse_args(argv)

    cfg = cli.resolve_settings(argparse.Namespace(config=args.config))
    dem_params = cli._dem_params(cfg)
    gas = cli._gas(cfg)
    geom = ScreenHalerGeometry()
    walls = geom.dem_walls(cohesive=cfg["params"]["wall_cohesion"])
    particles, primaries, _ = cli._load_pile(args.pile)
    species = np.asarray(particles.species)
    x0 = np.asarray(particles.x)
    rec = inh.Recorder(outlet_x=geom.outlet_x, exit_x=geom.dem_exit_x, cutoff=cfg["run"]["cutoff"])
    snaps = {}
    for mode in MODES:
        setup, sim = cli.coupled_start(cfg, particles, dem_params, gas, walls, drag_mode=mode)
        gas_dt = float(setup.gas.dt)
        per_chunk = max(1, round(cfg["run"]["output_interval"] / gas_dt))
        n_chunks = math.ceil(cfg["run"]["end_time"] / (per_chunk * gas_dt) - 1e-9)
        print(
            f"[{mode}] {particles.x.shape[0]} particles, gas {setup.gas.config.shape}, "
            f"dt_CFD {gas_dt:.4g} s, inlet peak {float(setup.gas.inlet_peak):.3g} m/s at rate "
            f"{float(setup.gas.inlet_rate):.4g} m/s^2, K = {setup.config.substeps} of "
            f"{float(setup.dt_dem):.4g} s, {n_chunks} chunks of {per_chunk} steps",
            flush=True,
        )
        state = _grown(inh.init_state(setup, sim.init_state(), primaries), walls, 4)
        advance = eqx.filter_jit(lambda s, setup=setup, n=per_chunk: inh.advance(setup, rec, s, n))
        snaps[mode] = []
        t0 = time.perf_counter()
        for k in range(n_chunks):
            new = advance(state)
            while bool(new.coupled.dem.overflow):  # redo the chunk with larger lists
                state = _grown(state, walls, 2)
                print(
                    f"[{mode}] list overflow in chunk {k + 1}: now {list_sizes(state.coupled.dem)}"
                )
                new = advance(state)
            state = new
            snaps[mode].append(_snapshot(state))
            print(
                f"[{mode}] chunk {k + 1}/{n_chunks}: t = {snaps[mode][-1]['t'] * 1e3:.3f} ms, "
                f"{time.perf_counter() - t0:.0f} s",
                flush=True,
            )
    res = {}
    for a, b in zip(snaps["held"], snaps["substep"]):
        res = compare(a, b, x0, species)
        print(f"t = {a['t'] * 1e3:.3f} ms (substep {b['t'] * 1e3:.3f} ms):")
        for name, value in res.items():
            print(f"  {name} = {value:.4g}")
    if args.save:
        last = {f"{m}_{k}": v for m in MODES for k, v in snaps[m][-1].items() if k != "u"}
        np.savez(args.save, species=species, x0=x0, **last)
    for name, value in res.items():
        print(f"RESULT {name}={value:.6g}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
