"""The pieces a long gas run hands to :func:`jaxdpi.runner.drive`: chunking, the
compiled chunk and the stability check (no I/O here; the loop is the runner's).

Inside a chunk the state advances by ``lax.fori_loop``; between chunks the host checks
the Courant number against the measured peak speed (the inlet-based Δt check cannot
foresee jets).
"""

from __future__ import annotations

import math

from jaxdpi.cfd import _diagnostics
from jaxdpi.cfd._setup import CFL_MAX, safe_time_step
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


def step_over_stable(params: GasParams, diag: dict) -> float:
    """Δt over the configured scheme's stable step at the measured peak velocity.

    The peak is taken per component, ``(max|u_x|, max|u_y|, max|u_z|)`` from
    :func:`_diagnostics.inlet_outlet` (each may sit elsewhere, so this errs on the safe
    side), and the stable step is :func:`safe_time_step`'s combined condition of the
    run's own advection and time scheme with the molecular viscosity, the same condition
    the default Δt was designed with. Above 1 the run is past the solver's own limit: it
    may still hold (the sub-grid viscosity damps, and the growth can be slow), or not.
    """
    cfg = params.config
    stable = safe_time_step(
        cfg.spacing,
        diag["max_component_speeds"],
        float(params.nu),
        advection=cfg.advection,
        time_scheme=cfg.time_scheme,
    )
    return float(params.dt) / stable


def check_stable(params: GasParams, state: GasState) -> dict:
    """Diagnostics of ``state`` (with ``dt_over_stable``, :func:`step_over_stable`);
    raises ``FloatingPointError`` if the flow is NaN or its Courant number passes 1.

    Callers warn when ``dt_over_stable`` exceeds 1 (the scheme's own limit at the
    measured peak); the hard stop stays at Courant 1, where every explicit scheme here
    has failed."""
    diag = _diagnostics.inlet_outlet(params, state)
    c = courant(params, diag)
    if not math.isfinite(c) or c > 2 * CFL_MAX:
        raise FloatingPointError(
            f"gas flow unstable: Courant {c:.3g} at t = {float(state.t):.4g} s; "
            f"use a smaller dt (now {float(params.dt):.4g} s)"
        )
    diag["dt_over_stable"] = step_over_stable(params, diag)
    return diag


def stability_warning(params: GasParams, diag: dict) -> str | None:
    """One line for the log when Δt is past the scheme's limit at the measured peak."""
    r = diag["dt_over_stable"]
    if r <= 1.0:
        return None
    return (
        f"warning: gas dt = {float(params.dt):.3g} s is {r:.2f} x the stable step of "
        f"{params.config.advection} + {params.config.time_scheme} at the measured peak "
        f"velocity {tuple(round(v, 1) for v in diag['max_component_speeds'])} m/s; "
        "if the flow grows unstable, rerun with a smaller dt"
    )
