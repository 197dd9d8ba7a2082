"""Gas phase: LES on a staggered grid with volume penalisation (docs/physics.md §5–6).

Public API::

    params = screen_haler(spacing=0.2e-3, peak_flow_lpm=70.0)   # GasParams
    state = init_state(params)                                 # GasState
    state = step(params, state, no_forcing(params, state))     # one Δt

``step(params, state, forcing)`` is pure: params and forcing are pytrees of
arrays, so ``jax.jit``, ``jax.vmap`` and ``jax.grad`` apply to any of them.
"""

from jaxdpi.cfd._config import GasConfig
from jaxdpi.cfd._geometry import ScreenHaler, StraightPipe
from jaxdpi.cfd._setup import (
    check_time_step,
    diagonal_pipe,
    periodic_box,
    periodic_pipe,
    safe_time_step,
    screen_haler,
    straight_pipe,
    vertical_column,
)
from jaxdpi.cfd._step import (
    GasForcing,
    GasParams,
    GasState,
    advance,
    advance_jit,
    init_state,
    inlet_speed,
    no_forcing,
    step,
)

__all__ = [
    "GasConfig",
    "GasForcing",
    "GasParams",
    "GasState",
    "ScreenHaler",
    "StraightPipe",
    "advance",
    "advance_jit",
    "check_time_step",
    "diagonal_pipe",
    "init_state",
    "inlet_speed",
    "no_forcing",
    "periodic_box",
    "periodic_pipe",
    "safe_time_step",
    "screen_haler",
    "step",
    "straight_pipe",
    "vertical_column",
]
