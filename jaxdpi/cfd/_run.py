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


def run(
    params: GasParams, state: GasState, duration: float, n_chunks: int, on_chunk=None, log=print
):
    """Advance ``state`` by ``duration`` [s] in ``n_chunks`` equal jitted chunks.

    Returns ``(state, seconds_per_step)`` where the timing excludes the first
    chunk (compilation). Raises ``FloatingPointError`` if the flow exceeds the
    CFL limit (the inlet-based Δt check cannot foresee jets) or turns NaN.
    """
    dt = float(params.dt)
    n_total = max(1, int(math.ceil(duration / dt)))
    n_chunks = max(1, min(n_chunks, n_total))
    # Equal chunks: the step count is static in the jitted loop, so a shorter
    # last chunk would recompile. The run may overshoot by < one chunk.
    per_chunk = int(math.ceil(n_total / n_chunks))
    n_total = per_chunk * n_chunks
    h = params.config.spacing
    timed_steps, timed_s = 0, 0.0
    done = 0
    for k in range(n_chunks):
        n = per_chunk
        t0 = _time.perf_counter()
        state = advance_jit(params, state, n)
        jax.block_until_ready(state.u)
        elapsed = _time.perf_counter() - t0
        if k > 0 or n_chunks == 1:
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
            on_chunk(state, diag)
    return state, (timed_s / timed_steps if timed_steps else float("nan"))
