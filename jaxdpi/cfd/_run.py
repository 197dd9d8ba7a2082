"""Host loop for long gas runs: jitted chunks, progress and output between them.

Inside a chunk the state advances by ``lax.fori_loop`` (no I/O in jit);
between chunks the host prints progress, checks the Courant number against
the measured peak speed and hands the state to ``on_chunk`` (snapshots).
"""

from __future__ import annotations

import math
import time as _time

import jax

from jaxdpi.cfd import _diagnostics
from jaxdpi.cfd._setup import CFL_MAX
from jaxdpi.cfd._step import GasParams, GasState, advance_jit


def chunking(params: GasParams, duration: float, n_chunks: int) -> tuple[int, int]:
    """``(n_chunks, steps_per_chunk)`` for ``duration`` [s]: equal chunks.

    The step count is static in the jitted loop, so a shorter last chunk
    would recompile; the run may overshoot ``duration`` by < one chunk.
    """
    n_total = max(1, int(math.ceil(duration / float(params.dt))))
    n_chunks = max(1, min(n_chunks, n_total))
    return n_chunks, int(math.ceil(n_total / n_chunks))


def run(
    params: GasParams,
    state: GasState,
    duration: float,
    n_chunks: int,
    on_chunk=None,
    log=print,
    *,
    start_chunk: int = 0,
    timing: tuple[int, float] = (0, 0.0),
):
    """Advance ``state`` by ``duration`` [s] in ``n_chunks`` equal jitted chunks.

    ``start_chunk`` > 0 continues a run whose first chunks are done (``state``
    is the state after them, ``timing`` their ``(timed steps, seconds)``).
    ``on_chunk(state, diag, progress)`` is called after every chunk with
    ``progress = {"chunks_done", "timed_steps", "timed_s"}``.

    Returns ``(state, seconds_per_step)`` where the timing excludes the first
    chunk of each session (compilation). Raises ``FloatingPointError`` if the
    flow exceeds the CFL limit (the inlet-based Δt check cannot foresee jets)
    or turns NaN.
    """
    dt = float(params.dt)
    n_chunks, per_chunk = chunking(params, duration, n_chunks)
    n_total = per_chunk * n_chunks
    h = params.config.spacing
    timed_steps, timed_s = timing
    done = start_chunk * per_chunk
    for k in range(start_chunk, n_chunks):
        n = per_chunk
        t0 = _time.perf_counter()
        state = advance_jit(params, state, n)
        jax.block_until_ready(state.u)
        elapsed = _time.perf_counter() - t0
        if k > start_chunk or n_chunks - start_chunk == 1:
            timed_steps, timed_s = timed_steps + n, timed_s + elapsed
        done += n
        diag = _diagnostics.inlet_outlet(params, state)
        courant = diag["max_speed"] * dt / h
        log(
            f"[gas] chunk {k + 1}/{n_chunks}: t = {1e3 * float(state.t):.3f} ms, "
            f"{done}/{n_total} steps, max|u| = {diag['max_speed']:.2f} m/s, "
            f"Courant {courant:.2f}, dp = {diag.get('dp', float('nan')):.1f} Pa, "
            f"{elapsed / n:.3g} s/step"
        )
        if not math.isfinite(courant) or courant > 2 * CFL_MAX:
            raise FloatingPointError(
                f"gas flow unstable: Courant {courant:.3g} at t = {float(state.t):.4g} s; "
                f"use a smaller dt (now {dt:.4g} s)"
            )
        if on_chunk is not None:
            on_chunk(
                state,
                diag,
                {"chunks_done": k + 1, "timed_steps": timed_steps, "timed_s": timed_s},
            )
    return state, (timed_s / timed_steps if timed_steps else float("nan"))
