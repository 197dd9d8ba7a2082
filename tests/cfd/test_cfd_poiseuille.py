"""Laminar Hagen–Poiseuille flow in a penalised round pipe at Re = 100.

Reference: Hagen–Poiseuille solution, e.g. F. M. White, *Viscous Fluid Flow*,
3rd ed., §3-3.3: for a pressure gradient (here a body acceleration) G along
the pipe, u(r) = G (R² − r²) / (4ν), u_c = G R² / (4ν), Q = π G R⁴ / (8ν), so
the pressure drop that drives a measured Q over a length L is
Δp = 8 μ L Q / (π R⁴).
"""

import jax
import jax.numpy as jnp
import numpy as np

from jaxdpi import cfd

D, NU, RE = 1.0, 0.01, 100.0
R = D / 2
U_MEAN = RE * NU / D
U_C = 2 * U_MEAN
G = 4 * NU * U_C / R**2  # body acceleration that gives u_c [m/s²]


def _developed_pipe(cells_across, dt_factor=1.0):
    """(centreline error, pressure-drop error) of the developed flow.

    ``dt_factor`` scales the default step (Courant 0.4 on u_c); the steady
    state must not depend on it (the wall penalisation time is fixed,
    :func:`jaxdpi.cfd._setup.wall_time`).
    """
    h = D / cells_across
    dt = dt_factor * min(0.4 * h / U_C, 0.15 * h * h / NU)
    params = cfd.periodic_pipe(D, cells_across, nu=NU, rho=1.0, dt=dt)
    cfg = params.config
    state = cfd.init_state(params)
    force = tuple(jnp.full(cfg.face_shape(d), G if d == 0 else 0.0) for d in range(3))
    forcing = cfd.GasForcing(eps=state.eps, force=force)
    # slowest mode decays like exp(-5.78 ν t / R²): 2 R²/ν leaves < 1e-5
    n_steps = int(2.0 * R**2 / NU / dt)
    run = jax.jit(
        lambda s: jax.lax.fori_loop(0, n_steps, lambda i, s: cfd.step(params, s, forcing), s)
    )
    ux = np.asarray(run(state).u[0])[0]
    q = ux.sum() * h * h
    j = cfg.shape[1] // 2  # even cell count: centreline between four faces
    u_c = ux[j - 1 : j + 1, j - 1 : j + 1].mean()
    dp_needed = 8 * NU * q / (np.pi * R**4)  # per unit length and density
    return u_c / U_C - 1, dp_needed / G - 1


def test_poiseuille_steady_state_does_not_depend_on_time_step():
    """Halving Δt at 8 cells across leaves the developed flow unchanged.

    With the former rule (partly solid faces relaxed on the time scale Δt)
    halving Δt moved the effective wall by 0.1 h and the pressure-drop error
    from −12.0 % to −20.3 % (experiments/results/gas_poiseuille_tau_dt*.json);
    measured now: −3.05 % and −3.02 %.
    """
    err_uc, err_dp = _developed_pipe(8)
    err_uc_half, err_dp_half = _developed_pipe(8, 0.5)
    assert abs(err_uc_half - err_uc) < 1e-3, (err_uc, err_uc_half)
    assert abs(err_dp_half - err_dp) < 1e-3, (err_dp, err_dp_half)


def test_poiseuille_centreline_and_pressure_drop_within_5_percent_and_converging():
    err_uc_8, err_dp_8 = _developed_pipe(8)
    err_uc_16, err_dp_16 = _developed_pipe(16)
    assert abs(err_uc_16) < 0.05, err_uc_16
    assert abs(err_dp_16) < 0.05, err_dp_16
    assert abs(err_uc_16) < abs(err_uc_8)
    assert abs(err_dp_16) < abs(err_dp_8)
