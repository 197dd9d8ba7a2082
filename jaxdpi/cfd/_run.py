"""The pieces a long gas run hands to :func:`jaxdpi.runner.drive`: chunking, the
compiled chunk and the stability check (no I/O here; the loop is the runner's).

Inside a chunk the state advances by ``lax.fori_loop``; between chunks the host checks
the Courant number against the measured peak speed (the inlet-based Δt check cannot
foresee jets).
"""

from __future__ import annotations

import math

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


def chunk_fn(params: GasParams, steps_per_chunk: int):
    """``advance_chunk(state) -> state``: ``steps_per_chunk`` steps, compiled once."""
    n = int(steps_per_chunk)

    def advance_chunk(state: GasState) -> GasState:
        return advance_jit(params, state, n)

    return advance_chunk


def courant(params: GasParams, diag: dict) -> float:
    """Advective Courant number max|u| Δt / h from :func:`_diagnostics.inlet_outlet`."""
    return diag["max_speed"] * float(params.dt) / params.config.spacing


def check_stable(params: GasParams, state: GasState) -> dict:
    """Diagnostics of ``state``; raises ``FloatingPointError`` if the flow is NaN or
    its Courant number exceeds twice the scheme's limit."""
    diag = _diagnostics.inlet_outlet(params, state)
    c = courant(params, diag)
    if not math.isfinite(c) or c > 2 * CFL_MAX:
        raise FloatingPointError(
            f"gas flow unstable: Courant {c:.3g} at t = {float(state.t):.4g} s; "
            f"use a smaller dt (now {float(params.dt):.4g} s)"
        )
    return diag
