"""Wall geometry: signed distances and contacts inside a tube."""

import numpy as np
import pytest

from jaxdpi.dem import CylinderWall, DEMConfig, DiskWall, PlaneWall, Simulation, make_particles

from dem_cases import R_API, no_gravity_params


def test_signed_distances_and_normals():
    x = np.array(
        [[0.5e-3, 0.0, 0.0], [0.5e-3, 3e-3, 0.0], [-1e-3, 0.0, 1e-3], [0.2e-3, 0.0, 3.4e-3]]
    )
    cyl = CylinderWall([0, 0, 0], [1, 0, 0], 3.5e-3, 45e-3)
    d, n = (np.asarray(a) for a in cyl.distance(x))
    np.testing.assert_allclose(d[:2], [3.5e-3, 0.5e-3], rtol=1e-12)
    np.testing.assert_allclose(n[1], [0, -1, 0], atol=1e-15)  # from the wall towards the axis
    assert np.isinf(d[2])  # outside the tube's axial extent
    np.testing.assert_allclose(n[3], [0, 0, -1], atol=1e-15)
    disk = DiskWall([0, 0, 0], [1, 0, 0], 3.5e-3)
    dd = np.asarray(disk.distance(x)[0])
    assert dd[0] == pytest.approx(0.5e-3) and np.isinf(
        disk.distance(np.array([[1e-3, 4e-3, 0.0]]))[0][0]
    )
    plane = PlaneWall([0, 0, 1e-3], [0, 0, 2])
    np.testing.assert_allclose(np.asarray(plane.distance(x)[0]), x[:, 2] - 1e-3)


@pytest.mark.parametrize("direction", [(0, 1, 0), (0, 0.6, -0.8)])
def test_sphere_bounces_off_tube_wall_along_the_radius(direction):
    """A sphere moving radially out hits the inside of the tube and comes back with the
    restitution coefficient, its axial position and axial velocity untouched."""
    radius_tube = 3.5e-3
    u = np.array(direction, float) / np.linalg.norm(direction)
    x0 = np.array([1e-3, 0, 0]) + (radius_tube - R_API - 1e-9) * u
    p = make_particles([x0], R_API, species=1, v=[0.5 * u + np.array([0.1, 0, 0])])
    tube = CylinderWall([0, 0, 0], [1, 0, 0], radius_tube, 5e-3)
    sim = Simulation(
        p,
        no_gravity_params(hamaker=0.0),
        walls=(tube,),
        config=DEMConfig(skin=1e-6, rolling_model="none"),
        dt=2e-10,
    )
    out = sim.run(sim.init_state(), 1500)
    v = np.asarray(out.particles.v[0])
    radial = v[1:] @ u[1:]
    assert radial == pytest.approx(-0.85 * 0.5, rel=0.01)
    # Normal impact: no tangential impulse along the axis beyond friction from v_axial.
    assert abs(v[1] * u[2] - v[2] * u[1]) < 1e-9


def test_wall_cohesion_switch():
    """The same slow approach sticks to a cohesive wall and bounces off a plain one."""
    out = {}
    for cohesive in (False, True):
        p = make_particles([[0, 0, R_API + 1e-9]], R_API, species=1, v=[[0, 0, -0.01]])
        params = no_gravity_params(hamaker=1e-19, hamaker_wall=1e-19)
        sim = Simulation(
            p,
            params,
            walls=(PlaneWall([0, 0, 0], [0, 0, 1], cohesive=cohesive),),
            config=DEMConfig(skin=1e-6),
            dt=1e-9,
        )
        final = sim.run(sim.init_state(), 3000)
        out[cohesive] = (float(final.particles.v[0, 2]), float(final.particles.x[0, 2]) - R_API)
    assert out[False][0] == pytest.approx(0.0085, rel=0.01)
    assert out[False][1] > 1e-8  # flew off (0.0085 m/s for ~3 us)
    assert out[True][1] < 1e-9  # still in contact (gap below s_min) after 3 us
