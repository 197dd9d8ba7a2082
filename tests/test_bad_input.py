"""Clear errors, naming the parameter and its allowed range."""

import equinox as eqx
import jax.numpy as jnp
import numpy as np
import pytest

from jaxdpi.dem import (
    DEMConfig,
    DEMParams,
    NonFiniteStateError,
    PlaneWall,
    Simulation,
    UnsafeTimeStepError,
    make_particles,
)
from jaxdpi.dem.walls import CylinderWall

from dem_cases import R_API, no_gravity_params, sphere_on_wall


@pytest.mark.parametrize(
    "kwargs,match",
    [
        (dict(radius=0.0), r"radius \(m\) must be > 0 m; particle 0"),
        (dict(radius=-1e-6), r"radius \(m\) must be > 0 m"),
        (dict(density=0.0), r"density \(kg/m\^3\) must be > 0"),
        (dict(species=3), "species must be 0 .carrier. or 1 .API."),
        (dict(weight=0.5), "weight must be >= 1"),
    ],
)
def test_bad_particles(kwargs, match):
    args = dict(x=[[0.0, 0.0, 0.0]], radius=R_API)
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        make_particles(**args)


def test_nan_position_rejected():
    with pytest.raises(ValueError, match="x .m. must be finite; particle 1"):
        make_particles([[0, 0, 0], [np.nan, 0, 0]], R_API)


@pytest.mark.parametrize(
    "kwargs,match",
    [
        (dict(young=0.0), r"young .Young's modulus, Pa. must be > 0 Pa"),
        (dict(poisson=0.5), r"poisson must be in \(-1, 0.5\)"),
        (dict(poisson=-1.0), r"poisson must be in \(-1, 0.5\)"),
        (dict(restitution=0.0), r"restitution must be in \(0, 1\]"),
        (dict(restitution=1.2), r"restitution must be in \(0, 1\]"),
        (dict(mu_s=-0.1), "mu_s .friction coefficient. must be >= 0"),
        (dict(mu_r=-0.1), "mu_r .friction coefficient. must be >= 0"),
        (dict(hamaker=-1e-20), "hamaker .Hamaker constant, J. must be >= 0 J"),
        (dict(s_min=0.0), r"s_min .minimum separation, m. must be > 0 m"),
    ],
)
def test_bad_params(kwargs, match):
    with pytest.raises(ValueError, match=match):
        DEMParams.create(**kwargs)


def test_bad_config_and_walls():
    with pytest.raises(ValueError, match="rolling_model must be"):
        DEMConfig(rolling_model="sds")
    with pytest.raises(ValueError, match="tangential_cap must be 'liggghts' or 'total'"):
        DEMConfig(tangential_cap="coulomb")
    with pytest.raises(ValueError, match="skin must be > 0"):
        DEMConfig(skin=0.0)
    with pytest.raises(ValueError, match="radius .cylinder wall, m. must be > 0"):
        CylinderWall([0, 0, 0], [1, 0, 0], 0.0, 1e-3)
    with pytest.raises(ValueError, match="normal must be a non-zero 3-vector"):
        PlaneWall([0, 0, 0], [0, 0, 0])


def test_initial_overlap_beyond_tolerance_is_refused():
    x = [[0.0, 0.0, 0.0], [2 * R_API * 0.9, 0.0, 0.0]]
    p = make_particles(x, R_API, species=1)
    with pytest.raises(
        ValueError,
        match="initial overlap between particle 0 and particle 1 is 0.2 of the smaller radius",
    ):
        Simulation(p, no_gravity_params(), dt=2e-9).init_state()
    p = make_particles([[0.0, 0.0, 0.5 * R_API]], R_API, species=1)
    with pytest.raises(ValueError, match="particle 0 and wall 0"):
        Simulation(
            p, no_gravity_params(), walls=(PlaneWall([0, 0, 0], [0, 0, 1]),), dt=2e-9
        ).init_state()


def test_unsafe_time_step_refused_with_safe_value():
    p = make_particles([[0.0, 0.0, 0.0]], R_API, species=1)
    with pytest.raises(UnsafeTimeStepError, match=r"use dt <= [0-9.e-]+ s"):
        Simulation(p, no_gravity_params(), dt=5e-8)
    with pytest.raises(UnsafeTimeStepError, match="must be a finite number > 0"):
        Simulation(p, no_gravity_params(), dt=-1e-9)
    with pytest.warns(UserWarning, match="above the recommended"):
        Simulation(p, no_gravity_params(), dt=5e-9)


def test_nan_in_state_reported_with_step_and_particle():
    sim, st = sphere_on_wall(0.5, gap=5e-7)
    st = sim.run(st, 10)
    bad = eqx.tree_at(lambda s: s.particles.v, st, st.particles.v.at[0, 1].set(jnp.nan))
    with pytest.raises(NonFiniteStateError, match="non-finite v at step 10: particle 0"):
        sim.run(bad, 5)
    # A blow-up inside a chunk is reported at the step it happened, not at the chunk end.
    poisoned = eqx.tree_at(lambda s: s.external_force, st, st.external_force.at[0, 0].set(jnp.nan))
    with pytest.raises(NonFiniteStateError, match="non-finite x at step 11: particle 0"):
        sim.run(poisoned, 1000)
