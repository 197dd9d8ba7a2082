"""ε-weighted projection: ∂ε/∂t + ∇·(ε u) = 0 with a prescribed ε field.

The discrete statement (finite-volume continuity on each cell) is checked
directly; with ε ≡ 1 it must reduce to the incompressible projection
(∇·u = 0, same field as the direct constant-coefficient solve).
"""

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxdpi import cfd
from jaxdpi.cfd import _geometry as geo
from jaxdpi.cfd import _jaxcfd as jc
from jaxdpi.cfd import _pressure
from jaxdpi.cfd import _staggered as st

SHAPE, H, DT = (12, 10, 8), 0.1, 1e-3
BOXES = {
    "periodic": (("periodic", "periodic"),) * 3,
    "outlet+walls": (("outlet", "wall"), ("wall", "wall"), ("periodic", "periodic")),
}


def _config(bc, variable_eps):
    return cfd.GasConfig(shape=SHAPE, spacing=H, bc=bc, model="none", variable_eps=variable_eps)


def _random_u(cfg, seed=0):
    keys = jax.random.split(jax.random.PRNGKey(seed), 3)
    return tuple(jax.random.normal(k, cfg.face_shape(d)) for d, k in enumerate(keys))


def _blob(cfg, centre):
    """A particle cloud: ε dips to ~0.6 around ``centre``, periodic in the box.

    Built from whole-period harmonics so the total gas volume Σε does not
    change when the cloud moves (a closed box cannot gain gas volume).
    """
    x, y, z = geo.face_coords(cfg, None)
    lengths = [n * cfg.spacing for n in cfg.shape]
    bump = 1.0
    for c, xc, length in zip((x, y, z), centre, lengths, strict=True):
        bump = bump * (1 + np.cos(2 * np.pi * (c - xc) / length)) / 2
    return jnp.asarray(1.0 - 0.4 * bump)


def _continuity_residual(cfg, u, eps_old, eps_new):
    mass = tuple(e * v for e, v in zip(st.faces_of_scalar(cfg, eps_new), u, strict=True))
    return (eps_new - eps_old) / DT + st.divergence(cfg, mass)


@pytest.mark.parametrize("box", list(BOXES))
def test_prescribed_eps_satisfies_discrete_continuity(box):
    cfg = _config(BOXES[box], variable_eps=True)
    eps_old = _blob(cfg, (0.5, 0.5, 0.4))
    eps_new = _blob(cfg, (0.52, 0.5, 0.4))  # the particle cloud moved
    u_star = _random_u(cfg)
    if box == "outlet+walls":  # impermeable wall values on the x-upper, y faces
        u_star = (
            u_star[0].at[-1].set(0.0),
            u_star[1].at[:, 0].set(0.0).at[:, -1].set(0.0),
            u_star[2],
        )
    u, _ = _pressure.project(cfg, u_star, eps_old, eps_new, DT)
    before = _continuity_residual(cfg, u_star, eps_old, eps_new)
    after = _continuity_residual(cfg, u, eps_old, eps_new)
    assert float(jnp.abs(after).max()) < 1e-7 * float(jnp.abs(before).max())


@pytest.mark.parametrize("box", list(BOXES))
def test_eps_one_reduces_to_incompressible_projection(box):
    cfg_var = _config(BOXES[box], variable_eps=True)
    cfg_direct = dataclasses.replace(cfg_var, variable_eps=False)
    ones = jnp.ones(SHAPE)
    u_star = _random_u(cfg_var, seed=1)
    u_var, _ = _pressure.project(cfg_var, u_star, ones, ones, DT)
    u_dir, _ = _pressure.project(cfg_direct, u_star, ones, ones, DT)
    div = st.divergence(cfg_direct, u_dir)
    assert float(jnp.abs(div).max()) < 1e-9 * float(
        jnp.abs(st.divergence(cfg_direct, u_star)).max()
    )
    for a, b in zip(u_var, u_dir, strict=True):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), atol=1e-9)


SOLVER_BOXES = {
    **BOXES,
    "screen-haler": (("outlet", "wall"), ("wall", "wall"), ("wall", "wall")),
    "periodic pipe": (("periodic", "periodic"), ("wall", "wall"), ("wall", "wall")),
    "closed": (("wall", "wall"),) * 3,
    "two outlets": (("outlet", "outlet"), ("wall", "outlet"), ("wall", "wall")),
}


@pytest.mark.parametrize("shape", [SHAPE, (9, 7, 5)])
@pytest.mark.parametrize("box", list(SOLVER_BOXES))
def test_direct_solve_matches_jax_cfd_pseudoinverse(box, shape):
    """The reordered dense transforms give the former solver's solution to round-off.

    The former solver is jax-cfd's pseudo-inverse called as before (dense
    ``"matmul"`` transforms, real FFT for a fully periodic box).
    """
    cfg = cfd.GasConfig(shape=shape, spacing=H, bc=SOLVER_BOXES[box], model="none")
    circulant = all(cfg.periodic(d) for d in range(3))
    reference = jc.fast_diagonalization.pseudoinverse(
        list(_pressure._laplacians(cfg)),
        np.float64,
        hermitian=True,
        circulant=circulant,
        implementation=None if circulant else "matmul",
    )
    rhs = _pressure._remove_mean(cfg, jax.random.normal(jax.random.PRNGKey(3), shape))
    phi = jax.jit(lambda r: _pressure.solve_phi(cfg, None, r))(rhs)
    expected = reference(rhs)
    np.testing.assert_allclose(
        np.asarray(phi), np.asarray(expected), rtol=0, atol=1e-12 * float(jnp.abs(expected).max())
    )
    # and the Laplacian of φ gives back the right-hand side
    lap = _pressure.weighted_laplacian(cfg, (1.0, 1.0, 1.0), phi)
    np.testing.assert_allclose(np.asarray(lap), np.asarray(rhs), rtol=0, atol=1e-9)


def test_step_with_prescribed_eps_and_particle_force():
    """The full step keeps the ε-continuity and its momentum source acts."""
    params = cfd.periodic_box(SHAPE, H, nu=1e-3, dt=DT, variable_eps=True)
    cfg = params.config
    state = cfd.init_state(params, _random_u(cfg, seed=2))
    state = eqx.tree_at(lambda s: s.eps, state, _blob(cfg, (0.5, 0.5, 0.4)))
    state = cfd.step(params, state, cfd.no_forcing(params, state))  # project once
    eps_new = _blob(cfg, (0.52, 0.5, 0.4))
    push = tuple(jnp.full(cfg.face_shape(d), 5.0 if d == 0 else 0.0) for d in range(3))
    free = cfd.step(params, state, cfd.GasForcing(eps=eps_new, force=tuple(0 * f for f in push)))
    forced = cfd.step(params, state, cfd.GasForcing(eps=eps_new, force=push))
    res = _continuity_residual(cfg, forced.u, state.eps, eps_new)
    assert float(jnp.abs(res).max()) < 1e-7 * float(jnp.abs((eps_new - state.eps) / DT).max())
    # the uniform push adds DT·f/ρ of x-momentum per unit volume (periodic box)
    gained = float(jnp.sum(st.faces_of_scalar(cfg, eps_new)[0] * (forced.u[0] - free.u[0])))
    np.testing.assert_allclose(gained / np.prod(SHAPE), DT * 5.0 / float(params.rho), rtol=1e-6)


def test_grad_through_variable_eps_projection_matches_central_differences():
    """d/da of a weighted x-velocity after one step when the cloud moves by a (CG path)."""
    shape = (8, 6, 6)
    params = cfd.periodic_box(shape, H, nu=1e-3, dt=DT, variable_eps=True)
    cfg = params.config
    x, _, _ = geo.face_coords(cfg, None)
    length = shape[0] * H

    def cloud(shift):  # whole-period harmonic: Σε is conserved as it moves
        return 1.0 - 0.2 * (1 + jnp.cos(2 * jnp.pi * (jnp.asarray(x) - shift) / length)) / 2

    state = cfd.init_state(params, _random_u(cfg, seed=4))
    state = eqx.tree_at(lambda s: s.eps, state, cloud(0.0))
    weights = jnp.asarray(np.random.default_rng(0).normal(size=cfg.face_shape(0)))
    zero_force = cfd.no_forcing(params, state).force

    def probe(a):
        forcing = cfd.GasForcing(eps=cloud(a), force=zero_force)
        return jnp.sum(weights * cfd.step(params, state, forcing).u[0])

    f = jax.jit(jax.value_and_grad(probe))
    a = jnp.asarray(0.02)
    _, g = f(a)
    da = 1e-5
    fd = (f(a + da)[0] - f(a - da)[0]) / (2 * da)
    assert float(jnp.abs(g)) > 0
    np.testing.assert_allclose(float(g), float(fd), rtol=1e-5)
