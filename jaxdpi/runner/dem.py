"""DEM runs on the common runner: progress bar, checkpoints and resume for a Simulation.

``Simulation.run`` (in the pure core) advances a state and does no I/O; this module adds
what a long run wants around it::

    from jaxdpi.runner import run_dem
    state = run_dem(sim, sim.init_state(), 200_000, checkpoint="run/dem.json")

Rerunning the same call after an interruption resumes from the last chunk; the result
is the same, bit for bit, as an uninterrupted run.
"""

from __future__ import annotations

import math

import equinox as eqx
import jax.numpy as jnp
import numpy as np

from jaxdpi.dem.neighbors import build_staged, build_wall
from jaxdpi.dem.neighbors.cells import columns
from jaxdpi.dem.neighbors.shapes import list_sizes, with_list_sizes  # noqa: F401 (re-exported)
from jaxdpi.io.checkpoint import SettingsDiffer
from jaxdpi.runner.loop import drive
from jaxdpi.runner.progress import Progress
from jaxdpi.runner.resume import Checkpoint


def grown_after_overflow(before, after, growth: float = 1.5):
    """``before`` with lists large enough for what a compiled stretch from it needed.

    A compiled loop that rebuilds its lists in-jit (the coupled inhaler block) cannot
    enlarge them: when a build finds more pairs than a list holds it drops them and sets
    the sticky ``overflow`` flag. The host then restarts the stretch from ``before`` (the
    state it started from) with the lists this returns.

    Each list read from ``after`` (the overflowed result) is sized ``growth`` x what its
    last build counted (``count``, and ``max_occupancy`` for a cell list's per-column
    slots) when that exceeds the list; a list whose last build fitted keeps its size.
    When no list shows the excess (an earlier build overflowed, the later ones fitted)
    every list doubles. No list shrinks, and none grows past every possible pair (wall
    lists: one slot per particle). Contents and contact histories of ``before`` are kept (only padding
    is added), so the restarted stretch equals one that had the larger lists from the
    start.

    Args:
        before, after: DEMStates (unbatched) with the same lists.
        growth: factor > 1 over the counted need.
    Returns:
        ``before`` with resized lists and ``overflow`` cleared.
    """
    if not growth > 1.0:
        raise ValueError(f"growth must be > 1, got {growth!r}")
    n = before.particles.x.shape[-2]
    sizes = list_sizes(before)
    short = False
    for k, pl in enumerate(after.pair_lists):
        capacity, per_column = sizes["pair_lists"][k]
        count, occupancy = int(pl.count), int(pl.max_occupancy)
        most = pl.query.shape[0] * pl.target.shape[0]
        most = most // 2 + 1 if pl.half else most
        if count > capacity:
            sizes["pair_lists"][k][0] = max(capacity, min(math.ceil(growth * count), most))
            short = True
        if pl.method == "cell" and occupancy > per_column:
            sizes["pair_lists"][k][1] = math.ceil(growth * occupancy)
            short = True
    for k, wl in enumerate(after.wall_lists):
        if int(wl.count) > sizes["wall_lists"][k]:
            sizes["wall_lists"][k] = max(
                sizes["wall_lists"][k], min(math.ceil(growth * int(wl.count)), n)
            )
            short = True
    if not short:  # the overflow is not visible in the last builds' counts
        for k, pl in enumerate(after.pair_lists):
            most = pl.query.shape[0] * pl.target.shape[0]
            most = most // 2 + 1 if pl.half else most
            capacity = sizes["pair_lists"][k][0]
            sizes["pair_lists"][k][0] = max(capacity, min(2 * capacity, most))
            if pl.method == "cell":
                sizes["pair_lists"][k][1] *= 2
        sizes["wall_lists"] = [max(c, min(2 * c, n)) for c in sizes["wall_lists"]]
    grown = with_list_sizes(before, sizes)
    return eqx.tree_at(lambda s: s.overflow, grown, jnp.zeros_like(before.overflow))


def regrowth_block(n_steps: int, pieces: int = 10) -> int:
    """Length of the blocks :func:`advance_regrowing` splits ``n_steps`` into.

    The largest divisor of ``n_steps`` that is at most ``ceil(n_steps / pieces)``, so that
    every block has one length (one compiled program) and an overflow redoes about
    ``1 / pieces`` of the stretch. When that divisor is under a quarter of the wanted
    length (``n_steps`` prime, say) blocks that short would cost more in host calls than
    they save: the whole stretch is one block.
    """
    if n_steps < 1 or pieces < 1:
        raise ValueError(f"need n_steps >= 1 and pieces >= 1, got {n_steps!r}, {pieces!r}")
    want = math.ceil(n_steps / pieces)
    block = max(d for d in range(1, want + 1) if n_steps % d == 0)
    return block if 4 * block >= want else n_steps


def advance_regrowing(advance, state, n_steps: int, block: int, get_dem, set_dem, on_growth=None):
    """``state`` advanced ``n_steps`` steps, ``block`` at a time, redoing any block whose
    in-jit list rebuild overflowed with lists grown by :func:`grown_after_overflow`.

    A compiled loop cannot enlarge its lists: it drops the pairs that do not fit and sets
    the sticky ``overflow`` flag, and the host redoes the stretch from its start. Checking
    after every block instead of after the whole stretch makes a redo cost one block (the
    full-dose inhaler lost ~17 % of a run to three redone 1-ms outputs). The blocks join
    into the same trajectory as one call over ``n_steps``, provided one step is a function
    of the state alone (as the coupled step is); the grown lists only add padding.

    Args:
        advance: ``(state, n) -> state`` after ``n`` steps (compiled once per ``n``).
        state: the start; ``get_dem(state)`` its DEMState, without overflow.
        n_steps: steps in all; ``block``: steps per call (the last call may be shorter).
        get_dem, set_dem: ``state -> DEMState`` and ``(state, dem) -> state``.
        on_growth: optional ``dem -> None``, told the grown DEMState (for a log line).
    Returns:
        the state after ``n_steps`` steps, its lists as large as the run needed.
    """
    if block < 1:
        raise ValueError(f"block must be >= 1, got {block!r}")
    done = 0
    while done < n_steps:
        m = min(block, n_steps - done)
        out = advance(state, m)
        while bool(get_dem(out).overflow):
            state = set_dem(state, grown_after_overflow(get_dem(state), get_dem(out)))
            if on_growth is not None:
                on_growth(get_dem(state))
            out = advance(state, m)
        state, done = out, done + m
    return state


def _cut_capacity(capacity, filled, counted, slack, headroom, floor) -> int:
    """A list's capacity after :func:`shrunk_to_need`: ``headroom`` x the need (the pairs
    a fresh build counted, ``counted``, or those it holds now, ``filled``: (P,) bool,
    whichever is more), at least ``floor`` and what it holds; unchanged unless the
    capacity exceeds ``slack`` x the need and the cut makes it smaller."""
    held = int(np.sum(filled))
    need = max(int(counted), held, 1)
    cut_to = max(held, math.ceil(headroom * need), floor)
    return cut_to if capacity > slack * need and cut_to < capacity else capacity


def shrunk_to_need(
    state,
    geometry,
    slack: float = 4.0,
    headroom: float = 3.0,
    min_saving: int = 20_000,
    floor: int = 32,
):
    """``state`` with the lists cut down that are far larger than they now need.

    Lists never shrink on their own (:func:`grown_after_overflow` only grows them), so a
    run keeps the sizes of its densest moment: the inhaler's full dose is listed for its
    agglomerated pile (2604 API-API pairs, up to 9 API per cell) and keeps those sizes
    once the API fly apart, where every in-loop rebuild then costs ~4x what the dispersed
    cloud needs (measured on the full N = 1 run at 6 ms: 2.7 s against 0.7 s per
    631-step block, 23 rebuilds each). The need is measured by building each list
    afresh at the current positions (host side, the result discarded).

    Proposed cuts: a list's capacity when it exceeds ``slack`` x the need, to
    ``headroom`` x the need but not below ``floor`` slots (a small list costs nothing,
    and two carriers meeting must not overflow one cut to 2 slots); a cell list's
    per-column slots when they are at least 3x the fullest column, to 2.5x it (each
    query reads 9 x per-column candidates at every build, 5 x for a half list, the cost
    that dominates a flying dose). Nothing is ever cut below the pairs a
    list holds now, so contents and contact histories are kept and only padding goes:
    the trajectory is unchanged, bit for bit (padding adds exact zeros). Should a later
    build need more, the in-loop overflow flag and :func:`grown_after_overflow` grow the
    list again. The cuts are made only when together they remove at least
    ``min_saving`` slots (pair slots plus candidates read per build), since each cut
    recompiles the caller's program (tens of seconds): a small dose keeps its sizes.

    Args:
        state: an unbatched DEMState with valid lists (no overflow).
        geometry: the walls, in the order of ``state.wall_lists``.
        slack: > ``headroom``; how oversized a capacity must be before it is cut.
        headroom: >= 1; the new capacity over the need.
        min_saving: slots the cuts must save together to be made.
        floor: no capacity is cut below this many slots.
    Returns:
        ``(state, cut)``: ``cut`` is False (and ``state`` the same object) when nothing
        was cut.
    """
    if not (headroom >= 1.0 and slack > headroom):
        raise ValueError(f"need slack > headroom >= 1, got slack={slack!r}, headroom={headroom!r}")
    n = state.particles.x.shape[-2]
    sizes = list_sizes(state)
    saving = 0
    for k, pl in enumerate(state.pair_lists):
        fresh = build_staged(pl, state.particles)
        cut_to = _cut_capacity(pl.capacity, np.asarray(pl.i) < n, fresh.count, slack, headroom, floor)
        sizes["pair_lists"][k][0] = cut_to
        saving += pl.capacity - cut_to
        if pl.method == "cell":
            occupancy = max(int(fresh.max_occupancy), 1)
            # Generous: a flying dose's fullest column and wall contacts swing 2-5x within
            # one output, and with 1.5x / 2x headroom 9 of 11 cuts on the 20-carrier full
            # runs were regrown within the next output (each cut and regrowth one
            # recompilation; logs in experiments/results/inhaler_methods_dose20/logs/).
            if pl.per_column >= 3 * occupancy:
                sizes["pair_lists"][k][1] = math.ceil(2.5 * occupancy)
                saving += pl.query.shape[0] * len(columns(pl.half)) * (
                    pl.per_column - sizes["pair_lists"][k][1]
                )
    for k, (wall, wl) in enumerate(zip(geometry, state.wall_lists)):
        fresh = build_wall(wl, wall, state.particles)
        cut_to = _cut_capacity(wl.capacity, np.asarray(wl.idx) < n, fresh.count, slack, headroom, floor)
        sizes["wall_lists"][k] = cut_to
        saving += wl.capacity - cut_to
    if saving < min_saving:
        return state, False
    return with_list_sizes(state, sizes), True


def run_dem(
    sim,
    state,
    n_steps: int,
    *,
    params=None,
    chunk_steps: int = 5000,
    batched: bool = False,
    checkpoint=None,
    progress: bool = True,
    quiet: bool = False,
    label: str = "dem",
):
    """Advance a :class:`jaxdpi.dem.Simulation` state by ``n_steps`` with the runner.

    Args:
        sim: the Simulation. state: its state (batched if ``batched``).
        n_steps: steps to take. params: DEMParams (default ``sim.params``; batched
            params for a batch). chunk_steps: steps per chunk (checkpoint interval).
        checkpoint: optional header path (``.json``) written after every chunk; if it
            exists, the run resumes from it (it must belong to the same start and
            target step, chunking, time step and particle count).
        progress, quiet: draw a progress bar over steps (not if ``quiet``).
        label: the bar's label.

    Returns:
        The state after ``n_steps`` steps.

    Raises:
        ValueError: the checkpoint belongs to another run (named), bad arguments.
        jaxdpi.runner.Interrupted: Ctrl-C (the last checkpoint is intact).
    """
    params = sim.params if params is None else params
    n_steps, chunk_steps = int(n_steps), int(chunk_steps)
    if n_steps < 0:
        raise ValueError(f"n_steps must be >= 0, got {n_steps}")
    if not chunk_steps >= 1:
        raise ValueError(f"chunk_steps must be >= 1, got {chunk_steps}")
    start = int(np.max(np.asarray(state.step)))
    target = start + n_steps
    n_chunks = math.ceil(n_steps / chunk_steps)
    start_chunk = 0
    ck = None
    if checkpoint is not None:
        settings = {
            "start_step": start,
            "target_step": target,
            "chunk_steps": chunk_steps,
            "dt": sim.dt,
            "n_particles": int(state.particles.x.shape[-2]),
            "batched": bool(batched),
        }
        ck = Checkpoint(checkpoint, kind="dem", settings=settings, skeleton=list_sizes)
        if ck.exists():
            try:
                ck.header()
            except SettingsDiffer as exc:
                saved = {k: s for k, (_, s) in exc.differ.items()}
                raise ValueError(
                    f"checkpoint {checkpoint} belongs to another run "
                    f"({', '.join(f'{k} = {v!r}' for k, v in saved.items())}), not steps "
                    f"{start} to {target} in chunks of {chunk_steps}: remove it or pass "
                    "another path"
                ) from None
            template = state
            state, start_chunk, _, _ = ck.load(
                lambda h: with_list_sizes(template, h["skeleton"], batched)
            )
    state = sim.prepare(state, params, batched)
    advance = sim.chunk_fn(params, chunk_steps, target=target, batched=batched)
    bar = Progress(
        n_steps,
        label,
        enabled=progress and not quiet,
        initial=min(start_chunk * chunk_steps, n_steps),
    )
    return drive(
        advance,
        state,
        n_chunks=n_chunks,
        start_chunk=start_chunk,
        checkpoint=ck,
        progress=bar,
        measure=lambda _k, s: int(np.min(np.asarray(s.step))) - start,
        label=label,
        quiet=quiet,
    )
