"""Dissipation rates of the gas operators (issue 13's numerical-vs-modelled ratio).

References: the discrete Laplacian of a sampled sine is exact with the eigenvalue
−(2 sin(kh/2)/h)², so the molecular dissipation of a periodic shear flow has a
closed form; a uniform ν_t scales it exactly; central advection is the reference
of the numerical rate, so its own numerical rate is zero by construction.
"""

import dataclasses
import tomllib

import jax.numpy as jnp
import numpy as np
import pytest

import jaxdpi  # noqa: F401  (x64)
from jaxdpi import cfd
from jaxdpi.cfd import _diagnostics
from jaxdpi.cli import main

N, L, U, NU, RHO = 8, 2 * np.pi, 0.7, 0.05, 1.3


def _box(advection="van_leer"):
    return cfd.periodic_box((N,) * 3, L / N, nu=NU, dt=0.01, rho=RHO, advection=advection)


def _shear_state(params, advect=0.0, cross=0.3):
    """u_x = U sin(z), u_z = ``cross`` U sin(y), uniform u_y = ``advect`` (divergence-free)."""
    cfg = params.config
    h = cfg.spacing
    c = (np.arange(N) + 0.5) * h
    ux = np.broadcast_to(U * np.sin(c)[None, None, :], cfg.face_shape(0))
    uy = np.full(cfg.face_shape(1), advect)
    uz = np.broadcast_to(cross * U * np.sin(c)[None, :, None], cfg.face_shape(2))
    return cfd.init_state(params, (ux, uy, uz))


def test_molecular_dissipation_of_a_shear_flow_is_the_discrete_eigenvalue():
    params = _box()
    state = _shear_state(params)
    h = params.config.spacing
    lam = (2 * np.sin(h / 2) / h) ** 2  # k = 1
    # Σ over faces of sin² = N³/2 for each of u_x(z) and u_z(y) (amplitudes U, 0.3 U).
    expected = RHO * NU * lam * (1 + 0.3**2) * U**2 * N**3 / 2 * h**3
    rates = _diagnostics.dissipation_rates(params, state)
    assert rates["resolved_viscous"] == pytest.approx(expected, rel=1e-12)
    assert rates["subgrid"] == pytest.approx(0.0, abs=1e-15)  # ν_t = 0 at the start


def test_uniform_eddy_viscosity_scales_the_molecular_rate():
    params = _box()
    state = _shear_state(params)
    state = dataclasses.replace(state, nu_t=jnp.full(params.config.shape, 3 * NU))
    rates = _diagnostics.dissipation_rates(params, state)
    assert rates["subgrid"] == pytest.approx(3 * rates["resolved_viscous"], rel=1e-12)


def test_numerical_rate_is_zero_for_central_and_positive_for_the_limiter():
    central = _diagnostics.dissipation_rates(_box("central"), _shear_state(_box("central"), 1.0))
    assert central["numerical_advection"] == 0.0
    params = _box("van_leer")
    limited = _diagnostics.dissipation_rates(params, _shear_state(params, 1.0))
    # van Leer adds upwind dissipation to a sine advected across the grid ...
    assert limited["numerical_advection"] > 1e-3 * limited["resolved_viscous"]
    # ... and none to a parallel shear flow, u_x(z), which advects nothing across the grid.
    still = _diagnostics.dissipation_rates(params, _shear_state(params, 0.0, cross=0.0))
    assert abs(still["numerical_advection"]) < 1e-14


def test_screen_haler_and_gas_cli_take_the_scheme(capsys):
    c = cfd.screen_haler(0.875e-3, peak_flow_lpm=70.0)  # the LES default (issue 13)
    vl = cfd.screen_haler(0.875e-3, peak_flow_lpm=70.0, advection="van_leer", time_scheme="euler")
    assert (c.config.advection, c.config.time_scheme) == ("central", "ab2")
    assert (vl.config.advection, vl.config.time_scheme) == ("van_leer", "euler")
    assert float(c.dt) < float(vl.dt)  # each default step follows its own scheme's limit
    argv = ["gas", "--print-config", "--advection", "van_leer", "--time-scheme", "euler"]
    assert main(argv) == 0
    gas = tomllib.loads(capsys.readouterr().out)["gas"]
    assert (gas["advection"], gas["time_scheme"]) == ("van_leer", "euler")
    with pytest.raises(SystemExit) as exc:
        main(["gas", "--advection", "upwind"])
    assert exc.value.code == 2
