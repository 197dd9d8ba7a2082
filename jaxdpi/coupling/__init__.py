"""Two-way CFD–DEM coupling (docs/physics.md §5): drag laws, particle↔grid mapping, the step.

Public API::

    setup = CoupledSetup(dem=dem_params, gas=gas_params, coupling=CouplingParams.create(),
                         walls=walls, dem_config=dem_config, config=CouplingConfig())
    state = init_state(setup, dem_state)          # gas at rest, ε from the particles
    state = coupled_step(setup, state)            # one Δt_CFD = K Δt_DEM
    state = advance(setup, state, n)              # n steps in one scan

Everything is pure (no I/O); ``jit``, ``vmap`` and ``grad`` apply.
"""

from jaxdpi.coupling._gas import with_variable_eps
from jaxdpi.coupling.drag import DRAG_LAWS, drag_coefficient
from jaxdpi.coupling.step import (
    DRAG_MODES,
    CoupledSetup,
    CoupledState,
    CouplingConfig,
    CouplingParams,
    advance,
    coupled_step,
    gas_exchange,
    gas_momentum,
    init_state,
    particle_fluid_force,
    total_momentum,
)

__all__ = [
    "DRAG_LAWS",
    "DRAG_MODES",
    "CoupledSetup",
    "CoupledState",
    "CouplingConfig",
    "CouplingParams",
    "advance",
    "coupled_step",
    "drag_coefficient",
    "gas_exchange",
    "gas_momentum",
    "init_state",
    "particle_fluid_force",
    "total_momentum",
    "with_variable_eps",
]
