"""The jax-cfd adapter: jax-cfd's own LES path runs, and our Smagorinsky matches it."""

import pathlib

import jax
import jax.numpy as jnp
import numpy as np

from jaxdpi.cfd import _jaxcfd as jc
from jaxdpi.cfd import _les, periodic_box

ROOT = pathlib.Path(__file__).resolve().parents[2]


def _random_periodic_velocity(grid, seed=0):
    keys = jax.random.split(jax.random.PRNGKey(seed), 3)
    bc = jc.boundaries.periodic_boundary_conditions(3)
    return tuple(
        jc.grids.GridVariable(jc.grids.GridArray(jax.random.normal(k, grid.shape), off, grid), bc)
        for k, off in zip(keys, grid.cell_faces, strict=True)
    )


def test_jax_cfd_smagorinsky_step_runs_through_adapter():
    """jax-cfd's semi-implicit step with its Smagorinsky closure (evm_model +
    smagorinsky_viscosity) — the path that calls jax.tree_map/tree_unflatten."""
    grid = jc.grids.Grid((8, 8, 8), domain=[(0, 2 * np.pi)] * 3)
    v0 = _random_periodic_velocity(grid)

    def les_forcing(v):
        return jc.subgrid_models.evm_model(v, jc.subgrid_models.smagorinsky_viscosity)

    step = jc.equations.semi_implicit_navier_stokes(
        density=1.0, viscosity=1e-3, dt=1e-3, grid=grid, forcing=les_forcing
    )
    v1 = jax.jit(step)(v0)
    no_les = jc.equations.semi_implicit_navier_stokes(
        density=1.0, viscosity=1e-3, dt=1e-3, grid=grid
    )
    v1_bare = jax.jit(no_les)(v0)
    data = np.stack([np.asarray(c.data) for c in v1])
    bare = np.stack([np.asarray(c.data) for c in v1_bare])
    assert np.all(np.isfinite(data))
    # The closure must actually act (dissipate) and not be a no-op.
    assert np.abs(data - bare).max() > 1e-8
    assert (data**2).sum() < (bare**2).sum()


def test_our_smagorinsky_equals_jax_cfd_on_periodic_box():
    """ν_t = (C_s Δ)² |S| from our arrays vs jax-cfd's smagorinsky_viscosity."""
    n, cs = 8, 0.17
    h = 2 * np.pi / n
    grid = jc.grids.Grid((n,) * 3, domain=[(0, 2 * np.pi)] * 3)
    v = _random_periodic_velocity(grid, seed=3)
    grad = jc.finite_differences.gradient_tensor(v)
    s_ij = 0.5 * (grad + np.transpose(grad))
    visc = jc.subgrid_models.smagorinsky_viscosity(s_ij, v, cs=cs)
    # jax-cfd evaluates ν_t at cell centres, then interpolates to each s_ij
    # offset; the diagonal entries sit at cell centres.
    ref = np.asarray(visc[0, 0].data)
    params = periodic_box((n,) * 3, h, nu=1e-3, dt=1e-3, model="smagorinsky", cs=cs)
    # jax-cfd stores component d at offset 1 along d (face i+1); ours at face i.
    ours_u = tuple(jnp.roll(c.data, 1, axis=d) for d, c in enumerate(v))
    ours = _les.smagorinsky(params.config, ours_u, params.cs)
    np.testing.assert_allclose(np.asarray(ours), ref, rtol=1e-12, atol=1e-14)


def test_only_the_adapter_imports_jax_cfd():
    offenders = []
    for path in (ROOT / "jaxdpi").rglob("*.py"):
        if path.name == "_jaxcfd.py":
            continue
        text = path.read_text()
        if "import jax_cfd" in text or "from jax_cfd" in text:
            offenders.append(str(path))
    assert offenders == []
