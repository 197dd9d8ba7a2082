"""Differentiability and traced inlet parameters."""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxdpi import cfd

COARSE = 7e-3 / 8
N_STEPS = 20


def _probe(params, rate):
    """u_x [m/s] at the outlet face centre after N_STEPS steps from rest."""
    p = eqx.tree_at(lambda q: q.inlet_rate, params, rate)
    state = cfd.advance(p, cfd.init_state(p), N_STEPS)
    ux = state.u[0]
    _, ny, nz = p.config.shape
    axis_k = int(round((3.5e-3 - p.config.origin[2]) / p.config.spacing))  # tube axis
    return -ux[0, ny // 2, axis_k]


def _check_grad(model):
    params = cfd.screen_haler(COARSE, ramp_rate=150.0, peak_flow_lpm=70.0, model=model)
    # One compiled function serves both the gradient and the finite differences.
    f = jax.jit(jax.value_and_grad(lambda r: _probe(params, r)))
    rate = jnp.asarray(150.0)
    _, g = f(rate)
    step = 1e-3 * 150.0
    fd = (f(rate + step)[0] - f(rate - step)[0]) / (2 * step)
    assert float(jnp.abs(g)) > 0
    np.testing.assert_allclose(float(g), float(fd), rtol=1e-6)


def test_grad_outlet_probe_wrt_ramp_rate_matches_central_differences():
    """Through 20 LES steps (Smagorinsky: the dynamic variant compiles ~3x longer)."""
    _check_grad("smagorinsky")


@pytest.mark.slow
def test_grad_through_dynamic_model_matches_central_differences():
    _check_grad("dynamic")


def test_flow_rate_sweep_does_not_recompile_and_vmaps():
    params = cfd.screen_haler(COARSE, peak_flow_lpm=70.0, t_ramp=0.2, model="none")
    traces = []

    def one_step(peak):
        traces.append(1)
        p = eqx.tree_at(lambda q: (q.inlet_peak, q.inlet_rate), params, (peak, peak / 0.2))
        s = cfd.init_state(p)
        s = eqx.tree_at(lambda q: q.t, s, jnp.asarray(0.3))  # on the plateau
        return cfd.step(p, s, cfd.no_forcing(p, s)).u[2][:, :, -1]

    sweep = jax.jit(jax.vmap(one_step))
    a = sweep(jnp.asarray([30.0, 17.0]))
    b = sweep(jnp.asarray([40.0, 10.0]))  # new flow rates: same compiled code
    assert len(traces) == 1
    np.testing.assert_allclose(
        np.asarray(a[1]), np.asarray(a[0]) * 17.0 / 30.0, rtol=1e-12, atol=1e-15
    )
    np.testing.assert_allclose(
        np.asarray(b[0]), np.asarray(a[0]) * 40.0 / 30.0, rtol=1e-12, atol=1e-15
    )
    assert float(jnp.abs(a[0]).max()) > 0
