"""Fixed packed bed in a vertical column: the pressure drop against the drag law.

A small version of experiments/ergun_bed.py (CFDEMcoupling's ErgunTestMPI case: 1 mm
spheres, gas ρ 10 kg/m³, ν 1.5e-4 m²/s, ε = 0.45). The bed is a regular lattice, 2 × 2 × 2
spheres per gas cell, each a representative of w primaries of 1 mm so that every bed
cell holds ε = 0.45 exactly; the spheres are made 1e6 times heavier than glass and feel
no gravity, so they stay put (a fixed bed). Uniform inlet at the bottom, outlet on top.

Reference (Wen–Yu, model A): a primary feels F = 3π μ d (U/ε) (1 + 0.15 Re^0.687)
ε^−2.65 with Re = d U/ν, and the gas balance −ε ∂p/∂z = n F (n primaries per volume),
so inside the bed −∂p/∂z = n F / ε, and over the whole bed Δp = N F / (ε A).
"""

import equinox as eqx
import numpy as np
import pytest

from jaxdpi import cfd
from jaxdpi.coupling import step as cs
from jaxdpi.coupling._gas import with_variable_eps
from jaxdpi.dem import DEMConfig, DEMParams, Simulation, make_particles

H = 2.5e-3  # gas cell
D = 1e-3  # sphere
RHO_F, NU_F = 10.0, 1.5e-4
EPS = 0.45
BED = (2, 6)  # bed cell layers [2, 6) along z
U = 0.01


def wen_yu_force(eps, u):
    re = D * u / NU_F
    return 3 * np.pi * RHO_F * NU_F * D * (u / eps) * (1 + 0.15 * re**0.687) * eps**-2.65


def _lattice_bed(nxy):
    vp = np.pi / 6 * D**3
    w = (1 - EPS) * H**3 / (8 * vp)
    offs = np.array([0.25, 0.75]) * H
    cells = [(i, j, k) for i in range(nxy) for j in range(nxy) for k in range(*BED)]
    x = np.array(
        [
            (i * H + a, j * H + b, k * H + c)
            for i, j, k in cells
            for a in offs
            for b in offs
            for c in offs
        ]
    )
    return make_particles(x=x, radius=D / 2, density=2e9, species=0, weight=w), w


@pytest.fixture(scope="module")
def fixed_bed():
    nxy, nz = 2, 8
    gp = with_variable_eps(
        cfd.vertical_column(nxy * H, nz * H, H, superficial_speed=U, nu=NU_F, rho=RHO_F, dt=5e-4)
    )
    particles, w = _lattice_bed(nxy)
    walls = ()  # the spheres do not move: no DEM walls needed
    dem_params = DEMParams.create(gravity=(0, 0, 0), young=5e6, poisson=0.45, mu_r=0.0)
    dem_config = DEMConfig(rolling_model="none", cohesion=False, interactions=((0, 0),))
    sim = Simulation(particles, dem_params, walls=walls, config=dem_config, dt=5e-4)
    setup = cs.CoupledSetup(
        dem=dem_params,
        gas=gp,
        coupling=cs.CouplingParams.create(),
        walls=walls,
        dem_config=dem_config,
        config=cs.CouplingConfig(substeps=1),
    )
    state = cs.init_state(setup, sim.init_state())
    state = eqx.filter_jit(cs.advance)(setup, state, 6)  # steady after 4 steps
    return setup, state, particles, w


def test_column_bed_eps_is_uniform(fixed_bed):
    setup, state, particles, _ = fixed_bed
    eps = np.asarray(state.gas.eps)
    np.testing.assert_allclose(eps[:, :, BED[0] : BED[1]], EPS, rtol=1e-12)
    np.testing.assert_allclose(np.delete(eps, range(*BED), axis=2), 1.0)
    # The spheres did not move (fixed bed).
    moved = np.abs(np.asarray(state.dem.particles.x - particles.x)).max()
    assert moved < 1e-9


def test_fixed_bed_pressure_gradient_matches_wen_yu(fixed_bed):
    setup, state, _, w = fixed_bed
    p = np.asarray(state.gas.p).mean(axis=(0, 1))
    # Inner layers 3 and 4: the face between them, and the spheres that share it, see
    # only bed values (no smearing of ε and u at the bed surfaces by the interpolation).
    grad = (p[3] - p[4]) / H
    n_primaries = 8 * w / H**3
    drag = n_primaries * wen_yu_force(EPS, U) / EPS
    # Plus the no-slip side walls: every cell of the 2 x 2 column touches two, each
    # with the discrete shear ε μ (2 u/h) h² on a cell of volume h³ (u = U/ε): 0.34 %.
    walls = 4 * RHO_F * NU_F * (U / EPS) / H**2
    assert grad == pytest.approx(drag + walls, rel=1e-4)
    assert grad == pytest.approx(drag, rel=5e-3)


def test_fixed_bed_total_pressure_drop(fixed_bed):
    setup, state, _, w = fixed_bed
    area = (2 * H) ** 2
    p = np.asarray(state.gas.p).mean(axis=(0, 1))
    dp = p[BED[0] - 1] - p[BED[1]]  # gas-only layers just below and just above the bed
    # Exact discrete balance: Δp A = the total fluid force (drag + pressure gradient).
    force = float(np.sum(np.asarray(state.booked[:, 2])))
    assert dp * area == pytest.approx(force, rel=5e-3)
    # The drag law's value for the whole bed, N F / (ε A), is NOT reached: the 29-point
    # mapping spreads the outer layers' volume into the gas-only cells beyond the bed,
    # so those spheres see ε above 0.45 and drag less. Measured with this 4-cell bed:
    # 0.782 with ε interpolated trilinearly, 0.849 with ε the mean over the particle's
    # own 29 mapping cells (the default; experiments/COUPLING_NOTES.md, "Ergun bed").
    n_total = float(np.sum(np.asarray(state.dem.particles.weight)))
    analytic = n_total * wen_yu_force(EPS, U) / (EPS * area)
    assert 0.75 < dp / analytic <= 1.0
