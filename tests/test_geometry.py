"""The screen-haler as one geometry: gas indicator, DEM walls, edge rule, helpers."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxdpi import cfd
from jaxdpi import materials as mat
from jaxdpi.cfd import _geometry as geo
from jaxdpi.dem import DEMConfig, DEMParams, Simulation, broadcast_params, make_particles
from jaxdpi.dem.integrate import rebuild_lists, verlet_step
from jaxdpi.geometry import ScreenHalerGeometry, edge_closest_point

G = ScreenHalerGeometry()
R_TUBE, L = G.radius, G.length
X_RISER = L - R_TUBE
R_CARRIER = 35e-6
COARSE = 7e-3 / 8
C_EDGE = np.array([L - R_TUBE, 0.0, R_TUBE])
U_EDGE = np.array([-1.0, 0.0, 1.0]) / np.sqrt(2.0)
V_EDGE = np.array([0.0, 1.0, 0.0])


def _ellipse(t):
    """Points (len(t),3) of the edge ellipse (tube cylinder ∩ mitre plane)."""
    t = np.asarray(t)[:, None]
    return C_EDGE + np.sqrt(2.0) * R_TUBE * np.cos(t) * U_EDGE + R_TUBE * np.sin(t) * V_EDGE


@jax.jit
def _wall_distance(walls, x):
    out = [w.distance(x) for w in walls]
    return jnp.stack([d for d, _ in out]), jnp.stack([n for _, n in out])


def _distances(x, walls=G.dem_walls()):
    """(3, N) distances and (3, N, 3) normals of the tube, riser and inlet walls (padded
    to 128 points so that one compilation serves every test)."""
    x = np.atleast_2d(np.asarray(x, dtype=float))
    pad = np.zeros((-len(x) % 128, 3)) + [20e-3, 0.0, R_TUBE]
    d, n = _wall_distance(walls, jnp.asarray(np.concatenate([x, pad])))
    return np.asarray(d)[:, : len(x)], np.asarray(n)[:, : len(x)]


def _brute_force_edge_distance(points):
    """Distance to the edge: nearest of 20,000 ellipse samples, then of 4,001 samples
    within two sample spacings of it."""
    t = np.linspace(0.0, 2 * np.pi, 20_000, endpoint=False)
    coarse = _ellipse(t)
    out = []
    for p in points:
        k = np.argmin(np.linalg.norm(coarse - p, axis=1))
        local = _ellipse(t[k] + np.linspace(-2, 2, 4001) * (t[1] - t[0]))
        out.append(np.min(np.linalg.norm(local - p, axis=1)))
    return np.array(out)


def _old_sdf(geom):
    """The gas sdf as it was written in jaxdpi/cfd/_geometry.py before the move."""

    def sdf(x, y, z):
        r = 0.5 * geom.diameter
        mitre = (x + z - geom.length) / np.sqrt(2.0)
        tube = np.maximum(np.hypot(y, z - r) - r, mitre)
        riser = np.maximum(np.hypot(x - geom.riser_x, y) - r, -mitre)
        phi = np.minimum(tube, riser)
        if geom.plug_x is not None:
            phi = np.maximum(phi, geom.diameter / 4 - np.abs(x - geom.plug_x))
        return phi

    return sdf


# --- the gas side ------------------------------------------------------------------


def test_gas_indicator_is_unchanged():
    assert cfd.ScreenHaler is ScreenHalerGeometry
    params = cfd.screen_haler(COARSE)
    chi, chi_c = geo.indicators(params.config, _old_sdf(G))
    for new, old in zip(params.chi, chi):
        np.testing.assert_array_equal(np.asarray(new), old)
    np.testing.assert_array_equal(np.asarray(params.chi_c), chi_c)
    plugged = cfd.ScreenHaler(plug_x=20e-3)
    coords = geo.face_coords(params.config, None)
    np.testing.assert_array_equal(plugged.sdf(*coords), _old_sdf(plugged)(*coords))


def test_sdf_takes_numpy_and_jax_arrays():
    x = np.random.default_rng(0).uniform([-6e-3, -4e-3, -1e-3], [46e-3, 4e-3, 17e-3], (500, 3))
    phi_np = G.sdf(*x.T)
    phi_jax = jax.jit(lambda p: G.sdf(p[:, 0], p[:, 1], p[:, 2]))(jnp.asarray(x))
    assert isinstance(phi_np, np.ndarray)
    np.testing.assert_allclose(np.asarray(phi_jax), phi_np, rtol=0, atol=1e-17)
    grad = jax.grad(lambda p: G.sdf(*p))(jnp.array([20e-3, 1e-3, 1e-3]))
    np.testing.assert_allclose(np.linalg.norm(np.asarray(grad)), 1.0, rtol=1e-12)


def test_helpers():
    assert G.outlet_x == 0.0 and G.dem_exit_x == -5e-3
    x = np.array(
        [
            [20e-3, 0, 1e-3],  # tube
            [41.5e-3, 0, 15e-3],  # riser
            [-4.9e-3, 0, 3.5e-3],  # the outlet extension
            [-5.1e-3, 0, 3.5e-3],  # beyond the DEM exit
            [41.5e-3, 0, 16.1e-3],  # above the inlet
            [20e-3, 0, 7.1e-3],  # above the tube
            [37e-3, 0, 8e-3],  # in the solid inside the L's inner corner
        ]
    )
    expect = [True, True, True, False, False, False, False]
    np.testing.assert_array_equal(G.inside(x), expect)
    np.testing.assert_array_equal(np.asarray(G.inside(jnp.asarray(x))), expect)
    cone = G.pile_cone()
    assert (cone.axis_x, cone.axis_y, cone.base_z) == (39e-3, 0.0, 0.0)
    assert cone.base_radius == 0.8e-3 and cone.height == pytest.approx(1e-3)
    np.testing.assert_array_equal(
        cone.contains(np.array([[39e-3, 0, 0.5e-3], [39.5e-3, 0, 0.5e-3], [39e-3, 0, -1e-6]])),
        [True, False, False],
    )
    assert cone.volume == pytest.approx(np.pi * 0.8e-3**2 * 1e-3 / 3)


def test_dem_walls_refuse_geometries_they_cannot_represent():
    with pytest.raises(ValueError, match="riser_x"):
        ScreenHalerGeometry(riser_x=40e-3).dem_walls()
    with pytest.raises(ValueError, match="plug_x"):
        ScreenHalerGeometry(plug_x=20e-3).dem_walls()


# --- distances and normals -----------------------------------------------------------


def test_face_distances_and_normals():
    inf = np.inf
    x = np.array(
        [
            [20e-3, 0, 0.1e-3],  # tube floor
            [20e-3, 3.4e-3, 3.5e-3],  # tube side
            [20e-3, 0, -1e-6],  # 1 um behind the tube floor (penetrated)
            [44.9e-3, 0, 10e-3],  # riser back wall
            [41.5e-3, 1e-3, 15.9e-3],  # under the inlet disk
            [41.5e-3, 0, 14e-3],  # riser centre, seen from the tube cylinder
            [1e-3, 0, 3.5e-3],  # tube axis near the outlet, seen from the riser
            [-5.1e-3, 0, 0.1e-3],  # beyond the open outlet end
        ]
    )
    d, n = _distances(x)
    expect = np.array(
        [
            [0.1e-3, inf, inf],
            [0.1e-3, inf, inf],
            [-1e-6, inf, inf],
            [inf, 0.1e-3, 6e-3],
            [inf, 2.5e-3, 0.1e-3],
            [inf, 3.5e-3, 2e-3],
            [3.5e-3, inf, inf],
            [inf, inf, inf],
        ]
    ).T
    np.testing.assert_allclose(d, expect, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(n[0, :3], [[0, 0, 1], [0, -1, 0], [0, 0, 1]], atol=1e-12)
    np.testing.assert_allclose(n[1, 3], [-1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(n[2, 4], [0, 0, -1], atol=1e-12)


def test_edge_closest_point_matches_dense_ellipse():
    rng = np.random.default_rng(1)
    near = _ellipse(rng.uniform(0, 2 * np.pi, 150)) + rng.normal(size=(150, 3)) * 3e-4
    far = rng.uniform([-5e-3, -3.5e-3, 0], [45e-3, 3.5e-3, 16e-3], (150, 3))
    p = np.concatenate([near, far])
    q = np.asarray(edge_closest_point(jnp.asarray(p), R_TUBE, L))
    d_bf = _brute_force_edge_distance(p)
    d = np.linalg.norm(p - q, axis=1)
    assert np.all(d <= d_bf + 1e-15)
    np.testing.assert_allclose(d, d_bf, rtol=0, atol=1e-13)
    np.testing.assert_allclose(G.sdf(*q.T), 0.0, atol=1e-15)  # q lies on both cylinders


def _patch_samples(x_or_z, theta, part):
    """Surface points of one patch at the given axial coordinates and angles."""
    a, t = (v.ravel() for v in np.meshgrid(x_or_z, theta, indexing="ij"))
    if part == "tube":
        pts = np.stack([a, R_TUBE * np.sin(t), R_TUBE - R_TUBE * np.cos(t)], -1)
        return pts[pts[:, 0] + pts[:, 2] <= L]
    pts = np.stack([X_RISER + R_TUBE * np.cos(t), R_TUBE * np.sin(t), a], -1)
    return pts[pts[:, 0] + pts[:, 2] >= L]


def _brute_force_distance(points):
    """Distance to the elbow's surface (points within ~1 mm of the edge): nearest of
    ~3e5 samples 20 um apart and of the dense edge, then of a 0.5 um grid on both
    patches around that sample."""
    from scipy.spatial import cKDTree

    h = 20e-6
    theta = np.arange(0.0, 2 * np.pi, h / R_TUBE)
    edge = _ellipse(np.linspace(0, 2 * np.pi, 200_001))
    samples = np.concatenate(
        [
            _patch_samples(np.arange(37e-3, L + h, h), theta, "tube"),
            _patch_samples(np.arange(0.0, 8e-3, h), theta, "riser"),
            edge,
        ]
    )
    d0, k = cKDTree(samples).query(points)
    off = np.arange(-2 * h, 2 * h, 0.5e-6)
    out = []
    for p, s, d in zip(points, samples[k], d0):
        t_tube = np.arctan2(s[1], R_TUBE - s[2])
        t_riser = np.arctan2(s[1], s[0] - X_RISER)
        local = np.concatenate(
            [
                _patch_samples(s[0] + off, t_tube + off / R_TUBE, "tube"),
                _patch_samples(s[2] + off, t_riser + off / R_TUBE, "riser"),
                edge,
            ]
        )
        out.append(min(d, np.min(np.linalg.norm(local - p, axis=1))))
    return np.array(out)


def test_nearest_wall_matches_brute_force_near_the_elbow():
    """Near the edge, the smallest wall distance is the distance to the surface, and each
    reported contact point p - d n lies on the surface."""
    rng = np.random.default_rng(3)
    p = _ellipse(rng.uniform(0, 2 * np.pi, 600)) + rng.normal(size=(600, 3)) * 1e-4
    p = p[G.inside(p)][:80]
    d, n = _distances(p)
    d_min = np.min(d, axis=0)
    d_bf = _brute_force_distance(p)
    assert np.all(d_min <= d_bf + 1e-15)  # every sample lies on the surface
    # ... and one lies within ~0.5 um of the true closest point
    assert np.all(d_bf <= np.hypot(d_min, 0.5e-6) + 1e-12)
    for k in range(2):  # tube and riser (the inlet disk is far from here)
        ok = np.isfinite(d[k])
        c = p[ok] - d[k, ok, None] * n[k, ok]
        np.testing.assert_allclose(G.sdf(*c.T), 0.0, atol=1e-12)


def _edge_frame(t):
    """Edge point q(t) (3,) and the inward unit normals of the tube and riser there."""
    q = _ellipse([t])[0]
    n_tube = -np.array([0.0, q[1], q[2] - R_TUBE]) / R_TUBE
    n_riser = -np.array([q[0] - X_RISER, q[1], 0.0]) / R_TUBE
    return q, n_tube, n_riser


def test_two_contacts_in_the_concave_corner_one_at_the_convex_edge():
    """Along the bisector of the two faces' normals, ``eps`` from the edge: one contact
    (the tube wall's edge) on the convex half of the ellipse, one per face on the
    concave half; at the L's two corners with the analytic distances and normals."""
    eps = 20e-6
    d, n = _distances([[L - eps, 0, eps], [L - 2 * R_TUBE + eps, 0, 2 * R_TUBE - eps]])
    np.testing.assert_allclose(d[:2, 0], [eps, eps], rtol=1e-9)  # outer (concave) corner
    np.testing.assert_allclose(n[:2, 0], [[0, 0, 1], [-1, 0, 0]], atol=1e-12)
    assert d[0, 1] == pytest.approx(np.sqrt(2) * eps, rel=1e-9) and np.isinf(d[1, 1])
    np.testing.assert_allclose(n[0, 1], np.array([1, 0, -1]) / np.sqrt(2), atol=1e-9)
    t = np.linspace(-np.pi, np.pi, 73)
    t = t[np.abs(np.cos(t)) >= 0.2]  # near y = ±r the faces are nearly tangent
    frames = [_edge_frame(s) for s in t]
    n_t = np.array([f[1] for f in frames])
    b = np.array([f[1] + f[2] for f in frames])
    b /= np.linalg.norm(b, axis=1, keepdims=True)
    d, n = _distances(np.array([f[0] for f in frames]) + eps * b)
    touching = d < R_CARRIER
    convex = np.cos(t) > 0  # the inner corner's half of the ellipse
    np.testing.assert_array_equal(touching[0], True)
    np.testing.assert_array_equal(touching[1], ~convex)
    np.testing.assert_array_equal(touching[2], False)
    np.testing.assert_allclose(d[0, convex], eps, rtol=1e-9)
    np.testing.assert_allclose(n[0, convex], b[convex], atol=1e-9)
    face = eps * np.sum(b * n_t, axis=1)[~convex]
    np.testing.assert_allclose(d[:2, ~convex], [face, face], rtol=0.01)


def test_distance_gradient_is_the_normal_and_jit_vmap_work():
    """For a distance to a surface ∇d = n: on both faces and at the edge (jax.grad under
    jit and vmap, and central differences at the edge)."""
    q, n_t, n_r = _edge_frame(0.7)
    b = (n_t + n_r) / np.linalg.norm(n_t + n_r)
    points = jnp.array([[20e-3, 1e-3, 0.5e-3], q + 30e-6 * b, [44.8e-3, 1e-3, 9e-3]])

    @jax.jit
    def grads(walls, x):
        def dist(x, w):
            return w.distance(x[None])[0][0]

        return [jax.vmap(jax.grad(dist), in_axes=(0, None))(x, w) for w in walls]

    tube, riser, _ = G.dem_walls()
    grad = np.asarray(grads((tube, riser), points))
    _, n = _distances(points)
    assert np.all(np.isfinite(grad))
    np.testing.assert_allclose(grad[0, :2], n[0, :2], atol=1e-9)  # tube face and edge
    np.testing.assert_allclose(grad[1, 2], n[1, 2], atol=1e-9)  # riser face
    h = 1e-9
    shifted = points[1] + h * jnp.concatenate([jnp.eye(3), -jnp.eye(3)])
    d = _distances(shifted)[0][0]
    np.testing.assert_allclose((d[:3] - d[3:]) / (2 * h), b, atol=1e-6)


# --- DEM runs with these walls ---------------------------------------------------------

N_STEPS = 3000


def _launches():
    """(position, velocity) of a 70 um carrier aimed at the elbow's features: the edge
    at t = 0 (inner corner), 0.7 (convex, off the symmetry plane), π/2 (where the
    cylinders are tangent), 2.4 (concave) and π (outer corner), each starting 10 um
    clear of the walls with 1 m/s into the edge plus 0.5 m/s along it; a carrier
    rolling along the floor into the outer corner; one thrown into the riser's top
    rim (riser wall and inlet disk)."""
    out = []
    for t in (0.0, 0.7, 0.5 * np.pi, 2.4, np.pi):
        q, n_t, n_r = _edge_frame(t)
        b = (n_t + n_r) / np.linalg.norm(n_t + n_r)
        tangent = np.cross(n_t, n_r) if t not in (0.5 * np.pi,) else np.array([1.0, 0, -1])
        tangent = tangent / np.linalg.norm(tangent)
        x = q + (R_CARRIER + 10e-6) / (b @ n_t) * b
        out.append((x, -1.0 * b + 0.5 * tangent))
    out.append((np.array([L - R_CARRIER - 60e-6, 0.0, R_CARRIER]), np.array([0.8, 0.0, 0.0])))
    gap = R_CARRIER + 10e-6
    out.append((np.array([L - gap, 0.0, G.riser_top - gap]), np.array([0.7, 0.3, 0.7])))
    return out


def _rest_overlap():
    """Hertz overlap (m) at which the floor carries a carrier's weight (at y = 0 the
    contact law treats the wall as flat): (4/3) Y* sqrt(R) delta^1.5 = m g."""
    params = DEMParams.create()
    y_star = float(
        mat.effective_young(
            params.young[0], params.poisson[0], params.young_wall, params.poisson_wall
        )
    )
    mass = float(np.asarray(make_particles([[0.0, 0, 0]], R_CARRIER).mass)[0])
    return (3.0 * mass * 9.81 / (4.0 * y_star * np.sqrt(R_CARRIER))) ** (2.0 / 3.0)


@pytest.fixture(scope="module")
def elbow_runs():
    """The launches without wall friction (members 0..6), with the paper's (7..13), and
    two carriers resting on the floor (14, 15): per step the centre, every wall's
    distance, normal and force on the particle."""
    walls = G.dem_walls()
    launches = _launches()
    x_rest = [[20e-3, 0.0, R_CARRIER - _rest_overlap()], [39e-3, 0.0, R_CARRIER - _rest_overlap()]]
    members = [(x, v) for x, v in launches] * 2 + [(x, [0.0, 0, 0]) for x in x_rest]
    particles = [make_particles([x], R_CARRIER, v=[v]) for x, v in members]
    sim = Simulation(
        particles[0],
        walls=walls,
        config=DEMConfig(skin=5e-6, cohesion=False, interactions=()),
        max_speed=2.0,
    )
    k = len(launches)
    friction = np.array([0.0] * k + [1.0] * (k + 2))
    params = broadcast_params(
        sim.params,
        len(members),
        mu_s_wall=friction * sim.params.mu_s_wall,
        mu_r_wall=friction * sim.params.mu_r_wall,
    )
    states = sim.init_batch(particles, params)
    config, dt = sim.config, sim.dt

    def observe(params, s):
        x = s.particles.x
        d, n = zip(*(w.distance(x) for w in walls))
        f = s.force - s.particles.total_mass[:, None] * params.gravity  # all walls together
        return x[0], jnp.stack(d)[:, 0], jnp.stack(n)[:, 0], f[0]

    @jax.jit
    @jax.vmap
    def run(params, state):
        def body(s, _):
            s = verlet_step(params, config, walls, rebuild_lists(walls, s), dt)
            return s, observe(params, s)

        return jax.lax.scan(body, state, None, length=N_STEPS)[1]

    x, d, n, f = (np.asarray(a) for a in run(params, states))
    mass = float(np.asarray(particles[0].mass)[0])
    return dict(x=x, d=d, n=n, f=f, n_launch=k, mass=mass, dt=dt, x0=np.array(x_rest))


def test_launched_carriers_stay_inside_and_walls_push_along_the_normal(elbow_runs):
    """Every step: centre inside, no wall closer than 0.98 radius. Without friction the
    walls' force lies along the touching walls' normals (in their span at the concave
    corner), and each normal is -grad sdf at its contact point on a face, or the direction
    from the closest edge point (brute force) at the edge."""
    r = elbow_runs
    k = r["n_launch"]
    x, d, n, f = (r[key][: 2 * k] for key in "xdnf")
    assert np.all(G.inside(x.reshape(-1, 3)))
    assert np.min(d) > 0.98 * R_CARRIER
    touching = d[:k] < R_CARRIER  # (member, step, wall), frictionless members
    count = touching.sum(axis=2)
    assert np.any(touching[:, :, 0] & touching[:, :, 1])  # the concave corner was hit
    assert np.all(np.linalg.norm(f[:k][count == 0], axis=1) == 0.0)
    for m, s in zip(*np.nonzero(count)):
        normals = n[m, s][touching[m, s]]  # (1 or 2, 3)
        coef = np.linalg.lstsq(normals.T, f[m, s], rcond=None)[0]
        residual = f[m, s] - normals.T @ coef
        assert np.linalg.norm(residual) <= 1e-9 * np.linalg.norm(f[m, s]), (m, s)
    nx, dx = n[:k][touching], d[:k][touching]
    px = np.repeat(x[:k, :, None], 3, axis=2)[touching]
    which = np.nonzero(touching)[2]
    c = px - dx[:, None] * nx  # contact points, on the surface
    inlet = which == 2
    assert np.any(inlet)
    np.testing.assert_allclose(c[inlet, 2], G.riser_top, rtol=1e-15)
    np.testing.assert_array_equal(nx[inlet], [[0.0, 0.0, -1.0]] * int(inlet.sum()))
    np.testing.assert_allclose(G.sdf(*c[~inlet].T), 0.0, atol=1e-12)
    edge = (which == 0) & (np.abs(c[:, 0] + c[:, 2] - L) < 1e-12)
    face = ~edge & ~inlet
    assert np.any(edge) and np.any(face)
    grad_sdf = np.asarray(jax.vmap(jax.grad(lambda p: G.sdf(*p)))(jnp.asarray(c[face])))
    np.testing.assert_allclose(nx[face], -grad_sdf, atol=1e-9)
    every = max(1, int(edge.sum()) // 100)
    pe, ne, de = px[edge][::every], nx[edge][::every], dx[edge][::every]
    np.testing.assert_allclose(de, _brute_force_edge_distance(pe), rtol=0, atol=1e-13)
    q = pe - de[:, None] * ne
    np.testing.assert_allclose(np.linalg.norm(pe - q, axis=1), de, rtol=1e-12)


def test_carrier_resting_on_the_tube_floor_stays_put(elbow_runs):
    """Under gravity, at rest on the floor with the overlap that carries its weight
    (mid-tube and at the pile site, 39 mm): over 3000 steps it moves less than 1e-13 m
    and the floor pushes up with its weight, the riser and inlet untouched."""
    r = elbow_runs
    x, f = r["x"][-2:], r["f"][-2:]  # f: the walls' force
    assert np.max(np.linalg.norm(x - r["x0"][:, None], axis=-1)) < 1e-13
    weight = r["mass"] * 9.81
    np.testing.assert_allclose(f[..., 2], weight, rtol=1e-6)
    np.testing.assert_allclose(f[..., :2], 0.0, atol=1e-9 * weight)
    assert np.all(r["d"][-2:, :, 1:] > R_CARRIER)  # the floor is the only contact


# --- the fast path (edge search only when some point needs it) ------------------------


def test_fast_walls_match_the_full_edge_search():
    """``fast`` (default) against ``fast=False`` (always search): the same distances
    everywhere and the same normals wherever the distance is finite, under jit and under
    vmap, for a set with edge points and a set without (tube and riser interiors), whose
    points the skipped search would not have changed."""
    rng = np.random.default_rng(7)
    near = _ellipse(rng.uniform(0, 2 * np.pi, 300)) + rng.normal(size=(300, 3)) * 2e-4
    anywhere = rng.uniform([-6e-3, -4e-3, -1e-3], [46e-3, 4e-3, 17e-3], (300, 3))
    no_edge = np.concatenate(
        [
            rng.uniform([-6e-3, -3.4e-3, 0.05e-3], [30e-3, 3.4e-3, 6.9e-3], (300, 3)),
            rng.uniform([38.6e-3, -0.2e-3, 12e-3], [44.4e-3, 0.2e-3, 17e-3], (300, 3)),
        ]
    )
    mixed = np.concatenate([near, anywhere])
    fast, full = G.dem_walls(), G.dem_walls(fast=False)
    assert fast[0].fast and not full[0].fast
    tube = fast[0]
    edge = jax.jit(lambda x: ~tube._tube_face(x)[2] & ~tube._riser_face(x)[2] & tube._within(x))
    assert np.any(edge(jnp.asarray(mixed))) and not np.any(edge(jnp.asarray(no_edge)))

    one = jax.jit(lambda w, x: w.distance(x))
    batch = jax.jit(jax.vmap(lambda w, x: w.distance(x), in_axes=(None, 0)))
    for x, f in (
        (mixed, one),
        (no_edge, one),
        (np.stack([mixed, no_edge]), batch),  # one member searches, the other need not
    ):
        x = jnp.asarray(x)
        for w_fast, w_full in zip(fast, full):
            d, n = (np.asarray(a) for a in f(w_fast, x))
            d_ref, n_ref = (np.asarray(a) for a in f(w_full, x))
            np.testing.assert_array_equal(d, d_ref)
            finite = np.isfinite(d_ref)
            np.testing.assert_array_equal(n[finite], n_ref[finite])
            assert np.all(np.isfinite(n)) and np.allclose(np.linalg.norm(n, axis=-1), 1.0)


def test_fast_walls_give_the_same_dem_trajectory():
    """An unbatched DEM run with both wall versions: a carrier resting on the floor at
    the pile site (39 mm; it is also the last particle, whose position fills the empty
    slots of the wall lists), one falling in the riser and one thrown at the convex
    edge from beyond the wall list's reach, so the tube wall skips the edge search
    until it arrives. Positions, velocities, spins and forces agree bit for bit until the
    carrier touches the edge, and to 1e-15 m (positions, edge distance) after."""
    q, n_t, n_r = _edge_frame(0.7)
    b = (n_t + n_r) / np.linalg.norm(n_t + n_r)
    tangent = np.cross(n_t, n_r) / np.linalg.norm(np.cross(n_t, n_r))
    config = DEMConfig(skin=5e-6, cohesion=False, interactions=())
    probe = make_particles([[0.0, 0, 0]], R_CARRIER)
    dt = Simulation(probe, walls=G.dem_walls(), config=config, max_speed=2.0).dt
    n_steps = 3000
    speed = 1.0
    start = R_CARRIER + config.skin + 0.3 * n_steps * dt * speed * (b @ n_t)
    x0 = [
        q + start / (b @ n_t) * b,
        [X_RISER, 0.5e-3, 12e-3],
        [39e-3, 0.0, R_CARRIER - _rest_overlap()],
    ]
    v0 = [-speed * b + 0.5 * speed * tangent, [0.0, 0, 0], [0.0, 0, 0]]
    particles = make_particles(x0, R_CARRIER, v=v0)

    def run(walls):
        sim = Simulation(particles, walls=walls, config=config, max_speed=2.0)

        @jax.jit
        def go(params, state):
            def body(s, _):
                s = verlet_step(params, sim.config, walls, rebuild_lists(walls, s), sim.dt)
                p = s.particles
                return s, (p.x, p.v, p.omega, s.force, walls[0].distance(p.x)[0][0])

            return jax.lax.scan(body, state, None, length=n_steps)[1]

        return [np.asarray(a) for a in go(sim.params, sim.init_state())]

    fast, full = run(G.dem_walls()), run(G.dem_walls(fast=False))
    d_tube = fast[4]
    listed = d_tube < R_CARRIER + config.skin
    assert not listed[0] and listed.any()  # the search was skipped, then needed
    assert np.min(d_tube) < R_CARRIER  # ... and the carrier hit the edge
    assert np.max(np.abs(fast[0][:, 2] - x0[2])) < 1e-13  # the floor carrier rests
    # Bit for bit until the carrier touches the edge; after that the edge search, now
    # compiled inside a cond branch, differs in the last bits of the Newton solve
    # (~1e-18 m: XLA does not keep this solve bit-stable across fusion contexts), which
    # the Hertz contact amplifies to ~1e-12 relative in forces and velocities.
    touch = int(np.argmax(d_tube < R_CARRIER))
    for a, b_ in zip(fast[:4], full[:4]):
        np.testing.assert_array_equal(a[:touch], b_[:touch])
        np.testing.assert_allclose(a, b_, rtol=0, atol=1e-9 * np.max(np.abs(b_)))
    np.testing.assert_allclose(fast[0], full[0], rtol=0, atol=1e-15)
    np.testing.assert_allclose(d_tube, full[4], rtol=0, atol=1e-15)
