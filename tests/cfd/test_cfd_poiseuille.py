"""Laminar Hagen–Poiseuille flow in a penalised round pipe at Re = 100.

Reference: Hagen–Poiseuille solution, e.g. F. M. White, *Viscous Fluid Flow*,
3rd ed., §3-3.3: for a pressure gradient (here a body acceleration) G along
the pipe, u(r) = G (R² − r²) / (4ν), u_c = G R² / (4ν), Q = π G R⁴ / (8ν), so
the pressure drop that drives a measured Q over a length L is
Δp = 8 μ L Q / (π R⁴).
"""

from jaxdpi.cfd.validation import periodic_pipe_errors


def test_poiseuille_steady_state_does_not_depend_on_time_step():
    """Halving Δt at 8 cells across leaves the developed flow unchanged.

    With the former rule (partly solid faces relaxed on the time scale Δt)
    halving Δt moved the effective wall by 0.1 h and the pressure-drop error
    from −12.0 % to −20.3 % (experiments/results/gas_poiseuille_tau_dt*.json);
    measured now: −3.05 % and −3.02 %.
    """
    err_uc, err_dp = periodic_pipe_errors(8)
    err_uc_half, err_dp_half = periodic_pipe_errors(8, 0.5)
    assert abs(err_uc_half - err_uc) < 1e-3, (err_uc, err_uc_half)
    assert abs(err_dp_half - err_dp) < 1e-3, (err_dp, err_dp_half)


def test_poiseuille_centreline_and_pressure_drop_within_5_percent_and_converging():
    err_uc_8, err_dp_8 = periodic_pipe_errors(8)
    err_uc_16, err_dp_16 = periodic_pipe_errors(16)
    assert abs(err_uc_16) < 0.05, err_uc_16
    assert abs(err_dp_16) < 0.05, err_dp_16
    assert abs(err_uc_16) < abs(err_uc_8)
    assert abs(err_dp_16) < abs(err_dp_8)
