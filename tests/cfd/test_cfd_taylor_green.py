"""Taylor–Green vortex decay in a periodic box through the gas ``step``.

Reference: G. I. Taylor & A. E. Green, Proc. R. Soc. A 158 (1937) 499: the
2-D field u = U sin x cos y, v = −U cos x sin y is an exact Navier–Stokes
solution whose kinetic energy decays as exp(−4 ν t) (wavenumber k² = 2).
"""

import jax.numpy as jnp
import numpy as np

from jaxdpi import cfd
from jaxdpi.cfd import _geometry as geo

NU, U = 0.05, 1.0


def _energy_ratio(n, t_end=2.0):
    h = 2 * np.pi / n
    dt = 0.1 * h / U
    n_steps = int(round(t_end / dt))
    params = cfd.periodic_box((n, n, 4), h, nu=NU, dt=t_end / n_steps)
    cfg = params.config
    x, y, _ = geo.face_coords(cfg, 0)
    ux = U * np.sin(x) * np.cos(y)
    x, y, _ = geo.face_coords(cfg, 1)
    uy = -U * np.cos(x) * np.sin(y)
    state = cfd.init_state(params, (ux, uy, np.zeros(cfg.face_shape(2))))
    e0 = sum(float(jnp.sum(c**2)) for c in state.u)
    final = cfd.advance_jit(params, state, n_steps)
    e1 = sum(float(jnp.sum(c**2)) for c in final.u)
    return e1 / e0, float(final.t)


def test_taylor_green_energy_decay_matches_analytic_and_converges():
    errors = []
    for n in (16, 32):
        ratio, t = _energy_ratio(n)
        exact = np.exp(-4 * NU * t)
        errors.append(abs(np.log(ratio) / np.log(exact) - 1))  # error in decay rate
    assert errors[1] < 0.05, errors
    assert errors[1] < errors[0], errors
