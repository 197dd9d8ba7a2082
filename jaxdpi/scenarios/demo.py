"""``jaxdpi demo``: one carrier-API agglomerate hitting a wall, reported in words.

A 70 um lactose carrier carries API of 5 um placed uniformly at random on its surface
(touching it, non-overlapping); the agglomerate flies at the wall with the given normal
speed; after the impact we count the API that left the carrier. It is the smallest
end-to-end use of the DEM engine (the microscale workflow of ``jaxdpi microscale`` does
this properly: formed agglomerates, many seeds, DF/FPF). The command is
:mod:`jaxdpi.cli.demo`.
"""

from __future__ import annotations

import time

import numpy as np

from jaxdpi import materials as mat


def surface_api_positions(n_api, r_carrier, r_api, rng, overlap=1e-9, min_spacing=1.02):
    """(n_api, 3) API centres on a carrier centred at 0, touching it with ``overlap`` (m),
    at least ``min_spacing`` diameters apart (random sequential placement)."""
    shell = r_carrier + r_api - overlap
    if n_api * (np.pi * (min_spacing * r_api) ** 2) > 0.5 * 4 * np.pi * shell**2:
        raise ValueError(
            f"n_api = {n_api} API of radius {r_api} m do not fit on a carrier of radius {r_carrier} m"
        )
    pts = []
    while len(pts) < n_api:
        d = rng.normal(size=3)
        p = shell * d / np.linalg.norm(d)
        if all(np.sum((p - q) ** 2) >= (2 * min_spacing * r_api) ** 2 for q in pts):
            pts.append(p)
    return np.array(pts)


def run_demo(n_api=40, speed=1.0, hamaker=1e-19, seed=0, dt=2e-9, progress=True, echo=print):
    """Run the demonstration and return a dict of what happened."""
    import jax

    from jaxdpi.dem import DEMConfig, DEMParams, PlaneWall, Simulation, make_particles
    from jaxdpi.runner import run_dem

    if not speed > 0:
        raise ValueError(f"speed (normal impact speed) must be > 0 m/s, got {speed}")
    if int(n_api) != n_api or n_api < 1:
        raise ValueError(f"n_api must be an integer >= 1, got {n_api}")
    rng = np.random.default_rng(seed)
    rc, ra = mat.PAPER_CARRIER_DIAMETER / 2, mat.PAPER_API_DIAMETER / 2
    api = surface_api_positions(n_api, rc, ra, rng)
    gap = 0.3e-6  # start the agglomerate's lowest point just above the wall
    lowest = min(-rc, float(np.min(api[:, 2])) - ra)
    centre = np.array([0.0, 0.0, -lowest + gap])
    x = np.vstack([centre, centre + api])
    v = np.tile([0.0, 0.0, -speed], (n_api + 1, 1))
    particles = make_particles(x, [rc] + [ra] * n_api, species=[0] + [1] * n_api, v=v)
    params = DEMParams.create(hamaker=hamaker)
    sim = Simulation(
        particles,
        params,
        walls=(PlaneWall([0, 0, 0], [0, 0, 1]),),
        config=DEMConfig(),
        dt=dt,
        max_speed=max(speed, 1.0),
    )
    echo(
        f"agglomerate: 1 carrier of {2 * rc * 1e6:.0f} um + {n_api} API of {2 * ra * 1e6:.0f} um, "
        f"A = {hamaker:.2g} J, hitting a wall at {speed} m/s, dt = {dt:.2g} s"
    )
    t0 = time.perf_counter()
    state = sim.init_state()
    n_steps = int(round(8.0e-6 / dt))  # 8 us: impact (~0.5 us), rebound, API flying off
    state = run_dem(sim, state, n_steps, progress=progress, label="impact")
    jax.block_until_ready(state)
    wall_time = time.perf_counter() - t0
    x = np.asarray(state.particles.x)
    vz = np.asarray(state.particles.v[:, 2])
    surface_gap = np.linalg.norm(x[1:] - x[0], axis=1) - rc - ra
    r_star = rc * ra / (rc + ra)
    detached = int(np.sum(surface_gap > r_star))  # beyond the van der Waals cutoff
    result = {
        "n_api": n_api,
        "detached_api": detached,
        "detached_fraction": detached / n_api,
        "carrier_rebound_speed": float(vz[0]),
        "steps": int(state.step),
        "wall_time_s": wall_time,
    }
    echo(
        f"after {state.step} steps ({float(state.time) * 1e6:.1f} us simulated, {wall_time:.1f} s wall, compile included):"
    )
    echo(f"  carrier rebound speed {vz[0]:.3f} m/s (restitution {vz[0] / speed:.2f})")
    echo(f"  {detached} of {n_api} API detached from the carrier (fraction {detached / n_api:.2f})")
    return result
