"""The batched impact run: one compiled batch of impact systems driven check by check
(:func:`jaxdpi.runner.drive`) until every member is settled, with checkpoints and resume
(see :mod:`jaxdpi.scenarios.impact` for the stopping and escape rules)."""

from __future__ import annotations

import dataclasses
import hashlib
import time
from typing import NamedTuple

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from jaxdpi.dem import DEMParams, broadcast_params, check_time_step
from jaxdpi.io.checkpoint import SettingsDiffer
from jaxdpi.runner.dem import list_sizes, with_list_sizes
from jaxdpi.runner.loop import drive
from jaxdpi.runner.progress import Progress
from jaxdpi.runner.resume import Checkpoint
from jaxdpi.scenarios import _batch
from jaxdpi.scenarios._impact_observe import _observe_fn
from jaxdpi.scenarios._impact_setup import (
    ImpactSpec,
    _stiffness_key,
    check_speeds,
    impact_simulation,
    pair_impact_particles,
    wall_impact_particles,
)
from jaxdpi.scenarios.agglomerate import AgglomerateSpec, formation_params


class ImpactResult(NamedTuple):
    """Per-run results of a batch, each with leading axis B = len(seeds) * len(speeds)
    (seed-major). df, fpf: (B,). size_fraction: (B, max_size). n_clusters: (B,) int.
    settled: (B,) bool. t_settled: (B,) s, time of the check from which the member was
    settled (nan if never). t_end: (B,) s. steps: (B,) int. seed, speed: (B,).
    final_x, final_v: (B, N, 3) final positions (m) and velocities (m/s) if kept."""

    df: np.ndarray
    fpf: np.ndarray
    size_fraction: np.ndarray
    n_clusters: np.ndarray
    settled: np.ndarray
    t_settled: np.ndarray
    t_end: np.ndarray
    steps: np.ndarray
    seed: np.ndarray
    speed: np.ndarray
    final_x: np.ndarray | None = None
    final_v: np.ndarray | None = None


def run_impacts(
    spec: AgglomerateSpec,
    imp: ImpactSpec,
    api_a,
    speeds,
    params: DEMParams | None = None,
    api_b=None,
    progress=False,
    keep_positions=False,
    label=None,
    checkpoint=None,
) -> ImpactResult:
    """Run every (configuration, speed) combination of one test type in one batch.

    Args:
        spec: AgglomerateSpec. imp: ImpactSpec.
        api_a: (S, n_sim, 3) API positions relative to the carrier (m), one per seed
            (e.g. ``Formed.api_positions``).
        speeds: (V,) normal impact speeds (m/s), > 0.
        params: DEMParams (gravity removed); default the paper's Table 2.
        api_b: (S, n_sim, 3) positions of agglomerate B (pair tests only).
        progress: show a progress bar over the simulated time.
        keep_positions: also return the final positions (B, N, 3).
        checkpoint: optional checkpoint header path (``.json``), see
            :func:`run_impact_members`.

    Returns:
        :class:`ImpactResult` with B = S * V members, seed-major.

    Raises:
        jaxdpi.runner.Interrupted: Ctrl-C (the last checkpoint, if any, is intact).
    """
    speeds = check_speeds(speeds)
    api_a = np.asarray(api_a, float)
    if api_a.ndim == 2:
        api_a = api_a[None]
    if imp.target == "agglomerate":
        if api_b is None:
            raise ValueError(
                "api_b (positions of the second agglomerate) is required for target='agglomerate'"
            )
        api_b = np.asarray(api_b, float)
        api_b = api_b[None] if api_b.ndim == 2 else api_b
        if api_b.shape != api_a.shape:
            raise ValueError(f"api_b must have the shape of api_a {api_a.shape}, got {api_b.shape}")
    params = formation_params(params)
    members, seed_idx, speed_val = [], [], []
    for k in range(api_a.shape[0]):
        for v in speeds:
            if imp.target == "wall":
                members.append(wall_impact_particles(spec, imp, api_a[k], v))
            else:
                members.append(pair_impact_particles(spec, imp, api_a[k], api_b[k], v))
            seed_idx.append(k)
            speed_val.append(v)
    r = run_impact_members(
        spec,
        imp,
        members,
        speed_val,
        broadcast_params(params, len(members)),
        progress=progress,
        keep_positions=keep_positions,
        label=label,
        checkpoint=checkpoint,
    )
    return r._replace(seed=np.asarray(seed_idx))


def run_impact_members(
    spec: AgglomerateSpec,
    imp: ImpactSpec,
    members,
    speeds,
    params_batch: DEMParams,
    progress=False,
    keep_positions=False,
    label=None,
    mesh=None,
    checkpoint=None,
) -> ImpactResult:
    """Run a batch of impact systems of one layout in one compiled batched call.

    The batch may mix anything that keeps the array shapes: API configurations, impact
    speeds, per-member parameters (Hamaker constant, s_min, ...) and particle masses
    (densities). :func:`run_impacts` builds such a batch over seeds x speeds; the
    parameter sweeps (:mod:`jaxdpi.sweep`) build it over their points.

    Args:
        spec: AgglomerateSpec giving the layout (sizes, counts, weights); the members'
            own masses are used. imp: ImpactSpec.
        members: list of B :class:`Particles` (from :func:`wall_impact_particles` or
            :func:`pair_impact_particles`).
        speeds: (B,) their normal impact speeds (m/s).
        params_batch: DEMParams with a leading axis B (gravity is removed here).
        mesh: optional ``jax.sharding.Mesh`` with one axis ``"batch"``: the batch axis
            is sharded over its devices (see :mod:`jaxdpi.runner.shard`; B is padded to
            a multiple of the device count and the padding dropped from the result).
        checkpoint: optional checkpoint header path (``.json``; the leaves go beside
            it). The batch then runs on :func:`jaxdpi.runner.drive`, one chunk per
            stopping-rule check (``check_every``), and the whole state (DEM batch and
            stopping-rule bookkeeping) is saved after every check. If the file exists,
            the run resumes from it: the result is the same, bit for bit, as an
            uninterrupted run. It must belong to this batch (layout, ImpactSpec, speeds
            and every member's start and parameters, by digest), or a ValueError says
            so. The caller removes it once the result is stored
            (:meth:`jaxdpi.runner.Checkpoint.remove`).

    Returns:
        :class:`ImpactResult` with B members (``seed`` = member index).

    Raises:
        jaxdpi.runner.Interrupted: Ctrl-C (the last checkpoint, if any, is intact).
    """
    from jaxdpi.runner import shard

    speeds = check_speeds(speeds)
    b = len(members)
    if speeds.shape != (b,):
        raise ValueError(f"speeds must have one entry per member ({b}), got {speeds.shape}")
    params_batch = eqx.tree_at(
        lambda p: p.gravity, params_batch, jnp.zeros_like(jnp.asarray(params_batch.gravity))
    )
    v_rel = (
        float(np.max(speeds))
        * (2.0 if imp.target == "agglomerate" else 1.0)
        / np.sin(np.deg2rad(imp.angle_deg))
    )
    max_speed = float(np.ceil(v_rel * 10) / 10)
    sim = impact_simulation(spec, imp, max_speed, _stiffness_key(_batch.unstack(params_batch, 0)))
    for k in _distinct_members(members, params_batch):
        check_time_step(imp.dt, members[k], _batch.unstack(params_batch, k), max_speed)
    n_pad = shard.padding(b, mesh)
    padded = list(members) + [members[0]] * n_pad
    pb = shard.pad_tree(params_batch, n_pad)
    observe = _observe_fn(spec, imp)
    check_steps = max(1, int(round(imp.check_every / imp.dt)))
    max_steps = int(np.ceil(imp.max_time / imp.dt))
    run = _initial_run(_batch.init_batch(sim, padded, pb), observe, b)
    ck = None
    if checkpoint is not None:
        ck = _impact_checkpoint(checkpoint, spec, imp, speeds, members, params_batch, n_pad)
        run, saved = _resume(ck, run)
        # wall seconds of the impacts over every session, for the caller's records
        earlier, t_session = float(saved.get("wall_s", 0.0)), time.perf_counter()
        ck.extra = lambda: {"wall_s": earlier + time.perf_counter() - t_session}
    st, pb = shard.put_batch((run.dem, pb), mesh)
    run = eqx.tree_at(lambda r: r.dem, run, st)
    advance = _check_interval_fn(sim, imp, observe, pb, b, check_steps)

    def settled(r: _ImpactRun) -> bool:
        done = (
            np.all(r.streak >= imp.settle_checks) or int(np.asarray(r.dem.step).max()) >= max_steps
        )
        return int(r.checks) > 0 and bool(done)

    bar = Progress(
        max_steps * imp.dt * 1e6,
        label or imp.name,
        enabled=progress,
        unit="us",
        initial=int(run.t.max() * 1e6) if int(run.checks) else 0,
    )
    run = drive(
        advance,
        run,
        n_chunks=-(-max_steps // check_steps),
        start_chunk=int(run.checks),
        checkpoint=ck,
        progress=bar,
        measure=lambda _k, r: int(r.t.max() * 1e6),
        label=label or imp.name,
        until=settled,
    )
    st = run.dem
    done = run.streak >= imp.settle_checks
    return ImpactResult(
        df=run.df,
        fpf=run.fpf,
        size_fraction=run.sizes,
        n_clusters=run.n_clusters,
        settled=done,
        t_settled=np.where(done, run.t_settled, np.nan),
        t_end=run.t,
        steps=np.asarray(st.step)[:b],
        seed=np.arange(b),
        speed=speeds,
        final_x=np.asarray(st.particles.x)[:b] if keep_positions else None,
        final_v=np.asarray(st.particles.v)[:b] if keep_positions else None,
    )


class _ImpactRun(eqx.Module):
    """The impact loop's state after ``checks`` stopping-rule checks, as checkpointed.

    ``dem``: the (padded) batched DEM state. The rest is the host bookkeeping of the
    stopping rule, (B,) over the real members: the latest observation (df, fpf, sizes,
    n_clusters, t: the member times), the settled ``streak`` and ``t_settled``.
    """

    dem: object
    df: np.ndarray
    fpf: np.ndarray
    sizes: np.ndarray
    n_clusters: np.ndarray
    t: np.ndarray
    streak: np.ndarray
    t_settled: np.ndarray
    checks: np.ndarray


def _initial_run(st, observe, b: int) -> _ImpactRun:
    """The state before the first check (observation shapes from ``observe``'s types)."""
    shapes = jax.eval_shape(observe, st)
    df, fpf, sizes, ncl = (np.zeros((b,) + a.shape[1:], a.dtype) for a in shapes[:4])
    return _ImpactRun(
        dem=st,
        df=df,
        fpf=fpf,
        sizes=sizes,
        n_clusters=ncl,
        t=np.zeros(b, np.asarray(st.time).dtype),
        streak=np.zeros(b, np.int64),
        t_settled=np.full(b, np.nan),
        checks=np.asarray(0, np.int64),
    )


def _check_interval_fn(sim, imp: ImpactSpec, observe, pb, b: int, check_steps: int):
    """``advance(run) -> run``: ``check_steps`` steps, then one stopping-rule check
    (the chunk that :func:`jaxdpi.runner.drive` drives)."""
    t_contact = imp.approach_time

    def advance(run: _ImpactRun) -> _ImpactRun:
        st = sim.run_batch(run.dem, check_steps, pb, chunk_steps=imp.chunk_steps)
        df, fpf, sizes, ncl, apart, escaped = (np.asarray(a) for a in observe(st))
        if imp.escape_gap > 0 and np.any(escaped):
            st = eqx.tree_at(
                lambda s: s.particles.active, st, st.particles.active & ~jnp.asarray(escaped)
            )
        # the padding members (copies of member 0) are dropped from the bookkeeping
        df, fpf, sizes, ncl, apart = (a[:b] for a in (df, fpf, sizes, ncl, apart))
        t = np.asarray(st.time)[:b]
        first = int(run.checks) == 0
        same = np.zeros(b, bool) if first else (df == run.df)
        if imp.settle_on_fpf and not first:
            same = same & (fpf == run.fpf)
        ok = same & apart & (t >= t_contact + imp.min_after_contact)
        streak = np.where(ok, run.streak + 1, 0)
        newly = (streak == imp.settle_checks) & np.isnan(run.t_settled)
        t_settled = np.where(newly, t - imp.settle_checks * imp.check_every, run.t_settled)
        t_settled = np.where(streak == 0, np.nan, t_settled)
        return _ImpactRun(
            st, df, fpf, sizes, ncl, t, streak, t_settled, np.asarray(run.checks + 1, np.int64)
        )

    return advance


def _impact_checkpoint(path, spec, imp, speeds, members, params_batch, n_pad) -> Checkpoint:
    """The checkpoint of one impact batch: a resume must repeat the layout, the run
    control, the speeds and (by digest) every member's start and parameters."""
    digest = hashlib.sha256()
    for leaf in jax.tree_util.tree_leaves((list(members), params_batch)):
        a = np.asarray(leaf)
        digest.update(f"{a.dtype}{a.shape}".encode())
        digest.update(np.ascontiguousarray(a).tobytes())
    settings = {
        "agglomerate": dataclasses.asdict(spec),
        "impact": dataclasses.asdict(imp),
        "speeds": [float(v) for v in speeds],
        "members": len(members),
        "padding": int(n_pad),
        "start_digest": digest.hexdigest(),
    }
    return Checkpoint(path, kind="impact", settings=settings, skeleton=lambda r: list_sizes(r.dem))


def _resume(ck: Checkpoint, fresh: _ImpactRun) -> tuple[_ImpactRun, dict]:
    """``(fresh, {})`` or, if ``ck`` exists, the run it holds and its saved progress (a
    ValueError if it belongs to another batch)."""
    if not ck.exists():
        return fresh, {}
    try:
        ck.header()
    except SettingsDiffer as exc:
        raise ValueError(
            f"checkpoint {ck.path} belongs to another impact batch "
            f"({', '.join(sorted(exc.differ))} differ): remove it to start this one afresh"
        ) from None

    def like(header):
        dem = with_list_sizes(fresh.dem, header["skeleton"], batched=True)
        return eqx.tree_at(lambda r: r.dem, fresh, dem)

    run, _, _, progress = ck.load(like)
    return run, progress


def _distinct_members(members, params_batch) -> list[int]:
    """Indices of the members with distinct (masses, stiffness, restitution) for the
    time-step check (a batch usually repeats a few of them many times)."""
    seen, out = set(), []
    for k, m in enumerate(members):
        p = _batch.unstack(params_batch, k)
        key = (
            np.asarray(m.mass).tobytes(),
            np.asarray(p.young).tobytes(),
            np.asarray(p.restitution).tobytes(),
        )
        if key not in seen:
            seen.add(key)
            out.append(k)
    return out
