"""Vectorised DEM: Hertz-Mindlin contacts with history, rolling friction, Hamaker cohesion,
representative weights, species-aware neighbour lists, velocity-Verlet rollouts."""

from jaxdpi.dem.checks import NonFiniteStateError
from jaxdpi.dem.integrate import DEMState, advance, rebuild_lists, rollout, verlet_step
from jaxdpi.dem.params import DEMConfig, DEMParams, broadcast_params, validate_params
from jaxdpi.dem.particles import Particles, make_particles
from jaxdpi.dem.simulation import Simulation
from jaxdpi.dem.timestep import UnsafeTimeStepError, advise, check_time_step
from jaxdpi.dem.walls import CylinderWall, DiskWall, PlaneWall, box_walls

__all__ = [
    "CylinderWall",
    "DEMConfig",
    "DEMParams",
    "DEMState",
    "DiskWall",
    "NonFiniteStateError",
    "Particles",
    "PlaneWall",
    "Simulation",
    "UnsafeTimeStepError",
    "advance",
    "advise",
    "box_walls",
    "broadcast_params",
    "check_time_step",
    "make_particles",
    "rebuild_lists",
    "rollout",
    "validate_params",
    "verlet_step",
]
