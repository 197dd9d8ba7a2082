"""The screen-haler inhaler run (the paper's main simulation, Figs 5-12): a settled dose
pile, the inhalation, and what leaves the device.

Pure core (no I/O): the CLI (``jaxdpi inhaler``) builds the pieces with :func:`build_gas`
and :func:`build_setup`, starts from :func:`init_state` and advances with
:func:`advance` between host-side outputs.

What is recorded, in the compiled loop, after every coupling step (Δt_CFD):

* **Exit.** A particle *exits* the first time its centre crosses the outlet plane
  x = ``outlet_x`` (flow in −x). At that step its cluster is taken (contact graph of the
  DEM pair lists, :mod:`jaxdpi.metrics`): whether the cluster holds a carrier
  (``exit_detached`` for an API whose cluster holds none), whether it is a fine cluster
  (volume-equivalent diameter at most ``cutoff``, ``exit_fine``), and how many simulated
  API it holds (``exit_members``). DF and FPF of what left are sums of these over API
  primaries (:func:`exit_summary`).
* **Removal.** Past the end of the DEM domain (x < ``exit_x``, 5 mm past the outlet like
  the authors' sampling region) a particle is made inactive and frozen there.
* **Detachment.** The first time an API is detached (its cluster holds no carrier) its
  time and axial position are kept (``detach_time``, ``detach_x``): the cumulative DF
  against axial distance from the pile (paper Fig. 11) and DF inside the device over
  time come from them.

Gas at the outlet plane: our gas grid continues 5 mm past the outlet (its outlet
condition sits downstream of the device's exit), so particles between the outlet plane
and the end of the DEM domain still feel the gas; the authors' had no gas there.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from jaxdpi import cfd, coupling, metrics
from jaxdpi import materials as mat
from jaxdpi.coupling.step import CoupledSetup, CoupledState


class Recorder(NamedTuple):
    """Static settings of the in-loop bookkeeping (lengths in m)."""

    outlet_x: float = 0.0
    exit_x: float = -5e-3
    cutoff: float = metrics.DEFAULT_CUTOFF
    link_gap: float = metrics.LINK_GAP


class InhalerState(eqx.Module):
    """Coupled state plus the per-particle records (N,) described in the module doc.

    ``exit_time``, ``detach_time`` are ``inf`` until the event; ``detach_x`` NaN until
    detachment; ``exit_x`` the centre position at exit (N, 3).
    """

    coupled: CoupledState
    exit_time: jax.Array
    exit_pos: jax.Array
    exit_detached: jax.Array
    exit_fine: jax.Array
    exit_members: jax.Array
    detach_time: jax.Array
    detach_x: jax.Array


# --- set-up -------------------------------------------------------------------


def run_inlet_speed(gas: cfd.GasParams, end_time: float) -> float:
    """Largest inlet speed [m/s] a run that stops at ``end_time`` [s] reaches."""
    return float(min(float(gas.inlet_rate) * end_time, float(gas.inlet_peak)))


def substeps_for(gas_dt: float, dem_dt_max: float) -> int:
    """K = ceil(Δt_CFD / Δt_DEM,max): DEM steps per gas step."""
    if not (dem_dt_max > 0 and gas_dt > 0):
        raise ValueError(f"time steps must be > 0 s, got gas {gas_dt}, DEM {dem_dt_max}")
    return max(1, math.ceil(gas_dt / dem_dt_max * (1 - 1e-12)))


def build_setup(
    gas: cfd.GasParams,
    dem_params,
    dem_config,
    walls,
    dem_dt_max: float,
    *,
    eps_min=0.3,
    drag_law="wen_yu",
    drag_mode="held",
    pressure_force=True,
    buoyancy=False,
) -> CoupledSetup:
    """The coupled set-up with K = ceil(Δt_CFD / ``dem_dt_max``) DEM steps per gas step."""
    gas = coupling.with_variable_eps(gas)
    cc = coupling.CouplingConfig(
        substeps=substeps_for(float(gas.dt), float(dem_dt_max)),
        drag_law=drag_law,
        drag_mode=drag_mode,
        pressure_force=pressure_force,
        buoyancy=buoyancy,
    )
    return CoupledSetup(
        dem=dem_params,
        gas=gas,
        coupling=coupling.CouplingParams.create(eps_min),
        walls=tuple(walls),
        dem_config=dem_config,
        config=cc,
    )


def init_state(setup: CoupledSetup, dem_state, primaries) -> InhalerState:
    """Inhaler state from a settled pile's DEM state (gas at rest, nothing exited)."""
    c = coupling.init_state(setup, dem_state, primaries=primaries)
    n = c.dem.particles.x.shape[0]
    inf = jnp.full(n, jnp.inf)
    return InhalerState(
        coupled=c,
        exit_time=inf,
        exit_pos=jnp.full((n, 3), jnp.nan),
        exit_detached=jnp.zeros(n, bool),
        exit_fine=jnp.zeros(n, bool),
        exit_members=jnp.zeros(n, jnp.int32),
        detach_time=inf,
        detach_x=jnp.full(n, jnp.nan),
    )


# --- the step -------------------------------------------------------------------


def _clusters(dem, primaries, rec: Recorder):
    """Per-particle cluster facts of the current configuration (pair-list graph)."""
    p = dem.particles
    i, j, linked = metrics.state_edges(dem, rec.link_gap)
    labels = metrics.cluster_labels_from_edges(i, j, linked, p.x.shape[0])
    disp = metrics.dispersion_from_labels(
        labels,
        p.radius,
        p.species,
        primaries,
        p.active,
        rec.cutoff,
        size_radius=metrics.primary_radius(p.radius, p.weight, primaries),
    )
    is_api = (p.species == mat.API) & p.active
    members = jax.ops.segment_sum(is_api.astype(jnp.int32), labels, num_segments=p.x.shape[0])
    return disp.detached, disp.fine, members[labels]


_clusters_jit = jax.jit(_clusters, static_argnums=2)


def record(state: InhalerState, rec: Recorder) -> InhalerState:
    """Exit, detachment and removal bookkeeping after a coupling step (pure)."""
    c = state.coupled
    dem = c.dem
    p = dem.particles
    t = dem.time
    detached, fine, members = _clusters(dem, c.primaries, rec)
    crossed = p.active & (p.x[:, 0] < rec.outlet_x) & jnp.isinf(state.exit_time)
    newly_detached = detached & jnp.isinf(state.detach_time)
    gone = p.active & (p.x[:, 0] < rec.exit_x)
    particles = eqx.tree_at(
        lambda q: (q.active, q.v, q.omega),
        p,
        (
            p.active & ~gone,
            jnp.where(gone[:, None], 0.0, p.v),
            jnp.where(gone[:, None], 0.0, p.omega),
        ),
    )
    zero_gone = lambda f: jnp.where(gone[:, None], 0.0, f)  # noqa: E731
    dem = eqx.tree_at(
        lambda s: (s.particles, s.force, s.torque, s.external_force),
        dem,
        (particles, zero_gone(dem.force), zero_gone(dem.torque), zero_gone(dem.external_force)),
    )
    c = eqx.tree_at(
        lambda s: (s.dem, s.fluid_force, s.booked),
        c,
        (dem, zero_gone(c.fluid_force), zero_gone(c.booked)),
    )
    return InhalerState(
        coupled=c,
        exit_time=jnp.where(crossed, t, state.exit_time),
        exit_pos=jnp.where(crossed[:, None], p.x, state.exit_pos),
        exit_detached=jnp.where(crossed, detached, state.exit_detached),
        exit_fine=jnp.where(crossed, fine, state.exit_fine),
        exit_members=jnp.where(crossed, members, state.exit_members),
        detach_time=jnp.where(newly_detached, t, state.detach_time),
        detach_x=jnp.where(newly_detached, p.x[:, 0], state.detach_x),
    )


def step(setup: CoupledSetup, rec: Recorder, state: InhalerState) -> InhalerState:
    """One coupling step plus the bookkeeping."""
    c = coupling.coupled_step(setup, state.coupled)
    return record(eqx.tree_at(lambda s: s.coupled, state, c), rec)


def advance(setup: CoupledSetup, rec: Recorder, state: InhalerState, n_steps: int):
    """``n_steps`` coupling steps in one ``lax.scan`` (compile once per chunk length)."""

    def one(s, _):
        return step(setup, rec, s), None

    return jax.lax.scan(one, state, None, length=int(n_steps))[0]


# --- host-side summaries ------------------------------------------------------------


def _host(state: InhalerState):
    p = state.coupled.dem.particles
    return {
        "species": np.asarray(p.species),
        "primaries": np.asarray(state.coupled.primaries),
        "active": np.asarray(p.active),
        "x": np.asarray(p.x),
        "exit_time": np.asarray(state.exit_time),
        "exit_detached": np.asarray(state.exit_detached),
        "exit_fine": np.asarray(state.exit_fine),
        "exit_members": np.asarray(state.exit_members),
        "detach_time": np.asarray(state.detach_time),
        "detach_x": np.asarray(state.detach_x),
        "time": float(state.coupled.dem.time),
    }


def exit_summary(state: InhalerState) -> dict:
    """DF and FPF of what left, counted in API primaries.

    ``df_exit``/``fpf_exit``: fractions of the API that left; ``df_dose``/``fpf_dose``:
    fractions of the whole dose (API still inside count as not dispersed); carriers and
    API that left (fractions of the dose).
    """
    h = _host(state)
    api = h["species"] == mat.API
    carrier = ~api
    w = h["primaries"]
    out = np.isfinite(h["exit_time"])
    dose = w[api].sum()
    left = w[api & out].sum()
    det = w[api & out & h["exit_detached"]].sum()
    fine = w[api & out & h["exit_fine"]].sum()
    safe = lambda a, b: float(a / b) if b > 0 else float("nan")  # noqa: E731
    return {
        "time": h["time"],
        "api_dose": float(dose),
        "api_exited_fraction": safe(left, dose),
        "carrier_exited_fraction": safe(w[carrier & out].sum(), w[carrier].sum()),
        "df_exit": safe(det, left),
        "fpf_exit": safe(fine, left),
        "df_dose": safe(det, dose),
        "fpf_dose": safe(fine, dose),
    }


def api_balance(state: InhalerState, walls, link_gap=metrics.LINK_GAP) -> dict:
    """API primaries inside (off walls), on walls and exited; they must add up to the dose.

    "On a wall": an API still in the device whose surface is within ``link_gap`` of a wall
    and whose cluster holds no carrier (stuck to the wall, not to a carrier).
    """
    h = _host(state)
    c = state.coupled
    p = c.dem.particles
    api = h["species"] == mat.API
    w = h["primaries"]
    out = np.isfinite(h["exit_time"])
    gap = np.full(p.x.shape[0], np.inf)
    for wall in walls:
        d, _ = wall.distance(p.x)
        gap = np.minimum(gap, np.asarray(d) - np.asarray(p.radius))
    detached = np.asarray(_clusters_jit(c.dem, c.primaries, Recorder(link_gap=link_gap))[0])
    on_wall = api & ~out & (gap < link_gap) & detached
    inside = api & ~out & ~on_wall
    balance = {
        "dose": float(w[api].sum()),
        "inside": float(w[inside].sum()),
        "on_walls": float(w[on_wall].sum()),
        "exited": float(w[api & out].sum()),
    }
    balance["error"] = balance["inside"] + balance["on_walls"] + balance["exited"] - balance["dose"]
    return balance


def exit_profiles(state: InhalerState, bins) -> dict:
    """Histograms of exit times (paper Fig. 5f-g) of carriers and API primaries.

    Args: bins: (B+1,) time bin edges [s]. Returns dict of (B,) fractions of each dose.
    """
    h = _host(state)
    api = h["species"] == mat.API
    w = h["primaries"]
    t = h["exit_time"]
    out = {}
    for name, sel in (("carrier", ~api), ("api", api)):
        hist, _ = np.histogram(t[sel & np.isfinite(t)], bins=bins, weights=w[sel & np.isfinite(t)])
        out[name] = hist / max(w[sel].sum(), 1e-300)
    return out


def released_cluster_sizes(state: InhalerState, max_size=16) -> np.ndarray:
    """(max_size,) fraction of exited detached API primaries in clusters of k = 1.. API
    (paper Fig. 8a); the last bin collects larger clusters."""
    h = _host(state)
    api = h["species"] == mat.API
    sel = api & np.isfinite(h["exit_time"]) & h["exit_detached"]
    k = np.clip(h["exit_members"][sel], 1, max_size) - 1
    hist = np.bincount(k, weights=h["primaries"][sel], minlength=max_size)
    total = h["primaries"][sel].sum()
    return hist / total if total > 0 else hist


def cumulative_df_by_distance(state: InhalerState, pile_x: float, distances) -> np.ndarray:
    """Cumulative DF against axial distance from the pile (paper Fig. 11).

    Fraction of the API dose detached within axial distance ``pile_x − x`` ≤ each of
    ``distances`` [m] of the pile's axis (first detachment position).
    """
    h = _host(state)
    api = h["species"] == mat.API
    w = h["primaries"]
    dist = pile_x - h["detach_x"]
    dose = w[api].sum()
    return np.array(
        [w[api & np.isfinite(dist) & (dist <= d)].sum() / dose for d in np.asarray(distances)]
    )


def df_inside(state: InhalerState) -> float:
    """DF of the API still in the device (ever detached), primaries."""
    h = _host(state)
    api = (h["species"] == mat.API) & ~np.isfinite(h["exit_time"])
    w = h["primaries"]
    total = w[api].sum()
    return (
        float(w[api & np.isfinite(h["detach_time"])].sum() / total) if total > 0 else float("nan")
    )
