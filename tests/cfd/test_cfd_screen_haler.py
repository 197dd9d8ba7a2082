"""Screen-haler geometry (PHYSICS.md §6): flux conservation and bad input."""

import numpy as np
import pytest

from jaxdpi import cfd
from jaxdpi.cfd import _setup

COARSE = 7e-3 / 8  # the coarsest spacing allowed: 8 cells across the tube


def test_volume_flux_inlet_to_outlet_within_one_percent():
    """Gas flux through the outlet plane equals the 70 L/min inlet flux.

    The flux is summed over faces inside the wall contour (χ < ½) only, so
    flow that the projection pushes through the penalised solid counts as
    lost; the discrete total including the solid is conserved to round-off.
    """
    params = cfd.screen_haler(COARSE, peak_flow_lpm=70.0, t_ramp=1e-3)
    # 3.9 ms: the 1 ms ramp and ~1.5 flow-through times of the plateau, whatever the step.
    n_steps = int(np.ceil(3.9e-3 / float(params.dt)))
    state = cfd.advance_jit(params, cfd.init_state(params), n_steps)
    h = params.config.spacing
    u = [np.asarray(c) for c in state.u]
    chi = [np.asarray(c) for c in params.chi]
    q_in = -u[2][:, :, -1].sum() * h * h
    np.testing.assert_allclose(q_in, 70.0 * _setup.LPM, rtol=1e-12)
    i_out = int(round(-params.config.origin[0] / h))  # face nearest x = 0
    q_out = -(u[0][i_out] * (chi[0][i_out] < 0.5)).sum() * h * h
    q_all = -u[0][i_out].sum() * h * h
    assert abs(q_all / q_in - 1) < 1e-10
    assert abs(q_out / q_in - 1) < 0.01, q_out / q_in - 1


def test_time_step_above_cfl_is_refused_with_safe_value():
    with pytest.raises(ValueError, match=r"dt=0\.0001 s violates the CFL limit.*use dt <= "):
        cfd.screen_haler(COARSE, peak_flow_lpm=70.0, dt=1e-4)
    safe = cfd.safe_time_step(COARSE, 30.0, _setup.AIR_NU)
    cfd.check_time_step(safe, COARSE, 30.0, _setup.AIR_NU)  # the quoted value passes
    with pytest.raises(ValueError, match="CFL"):
        cfd.check_time_step(1.01 * safe, COARSE, 30.0, _setup.AIR_NU)


def test_time_step_above_diffusion_limit_is_refused():
    with pytest.raises(ValueError, match=r"diffusion limit.*use dt <= "):
        cfd.periodic_pipe(1.0, 8, nu=1.0, dt=1.0)


def test_blocked_flow_path_is_refused():
    plugged = cfd.ScreenHaler(plug_x=20e-3)
    with pytest.raises(ValueError, match="flow path is blocked"):
        cfd.screen_haler(COARSE, geometry=plugged)


def test_grid_too_coarse_for_eight_cells_is_refused():
    with pytest.raises(ValueError, match=r"spacing=0\.001 m.*at least 8.*spacing <= 0\.000875"):
        cfd.screen_haler(1e-3)


@pytest.mark.parametrize(
    "kwargs, name",
    [
        ({"peak_flow_lpm": 0.0}, "peak_flow_lpm"),
        ({"peak_flow_lpm": -40.0}, "peak_flow_lpm"),
        ({"ramp_rate": -150.0}, "ramp_rate"),
    ],
)
def test_non_positive_flow_rate_is_refused(kwargs, name):
    with pytest.raises(ValueError, match=f"{name}=.* must be a positive number"):
        cfd.screen_haler(COARSE, **kwargs)


def test_a_very_short_run_still_gets_a_step_for_one_metre_per_second():
    """A coupled run of 0.1 ms reaches 0.015 m/s at the inlet; its step used to be set by
    diffusion alone (2.1 ms at 0.5 mm), and settling particles then drove the gas to
    Courant 1.38. The step is designed for at least MIN_DESIGN_SPEED (and unchanged for
    runs that reach more)."""
    from jaxdpi.cfd import safe_time_step

    short = cfd.screen_haler(0.5e-3, until=1e-4)
    floor = safe_time_step(
        0.5e-3,
        _setup.JET_SPEED_FACTOR[short.config.advection] * _setup.MIN_DESIGN_SPEED,
        1.5e-5,
        advection=short.config.advection,
        time_scheme=short.config.time_scheme,
    )
    assert float(short.dt) == pytest.approx(0.9 * floor, rel=1e-12)
    assert float(short.dt) < 1e-3
    long = cfd.screen_haler(0.5e-3, until=0.07)
    reached = 0.07 * float(long.inlet_rate)
    assert reached > _setup.MIN_DESIGN_SPEED
    expected = safe_time_step(
        0.5e-3,
        _setup.JET_SPEED_FACTOR[long.config.advection] * reached,
        1.5e-5,
        advection=long.config.advection,
        time_scheme=long.config.time_scheme,
    )
    assert float(long.dt) == pytest.approx(0.9 * expected, rel=1e-12)


def test_monitor_measures_the_step_against_the_schemes_own_limit():
    """The run-time monitor uses the condition the default step was designed with: at the
    design peak (JET_SPEED_FACTOR x the inlet speed, along one axis) dt is 0.9 x stable;
    past 1 the CLIs print one warning (issue 10: warn at the solver's own limit, not at a
    fixed Courant number)."""
    from jaxdpi.cfd import _run

    for scheme in (("central", "ab2"), ("van_leer", "euler")):
        params = cfd.screen_haler(0.5e-3, advection=scheme[0], time_scheme=scheme[1])
        design = _setup.JET_SPEED_FACTOR[scheme[0]] * float(params.inlet_peak)
        diag = {"max_component_speeds": [design, 0.0, 0.0]}
        diag["dt_over_stable"] = _run.step_over_stable(params, diag)
        assert diag["dt_over_stable"] == pytest.approx(0.9, rel=1e-9)
        assert _run.stability_warning(params, diag) is None
        diag = {"max_component_speeds": [design, 0.6 * design, 0.3 * design]}
        diag["dt_over_stable"] = _run.step_over_stable(params, diag)
        assert diag["dt_over_stable"] > 1.0
        assert f"{scheme[0]} + {scheme[1]}" in _run.stability_warning(params, diag)
