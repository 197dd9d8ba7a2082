"""Material parameters and effective pair properties (docs/physics.md §1–2).

Everything here is a pure function of arrays, so it can be traced, ``vmap``-ed and
differentiated. Units are SI throughout.
"""

from __future__ import annotations

import jax.numpy as jnp

# Species codes used everywhere in jaxdpi.
CARRIER = 0
API = 1
N_SPECIES = 2

# Paper Table 2 (Liu et al. 2021) defaults.
PAPER_CARRIER_DIAMETER = 70e-6  # m
PAPER_API_DIAMETER = 5e-6  # m
PAPER_DENSITY = 1520.0  # kg/m^3
PAPER_YOUNG = 1e9  # Pa
PAPER_POISSON = 0.35
PAPER_RESTITUTION = 0.85
PAPER_MU_SLIDING = 0.45
PAPER_MU_ROLLING = 0.05
PAPER_HAMAKER = 1e-19  # J
PAPER_S_MIN = 1e-9  # m


def effective_young(young_i, nu_i, young_j, nu_j):
    """Effective Young's modulus Y* (Pa): 1/Y* = (1-nu_i^2)/Y_i + (1-nu_j^2)/Y_j."""
    return 1.0 / ((1.0 - nu_i**2) / young_i + (1.0 - nu_j**2) / young_j)


def effective_shear(young_i, nu_i, young_j, nu_j):
    """Effective shear modulus G* (Pa): 1/G* = 2(2-nu_i)(1+nu_i)/Y_i + (same for j)."""
    return 1.0 / (
        2.0 * (2.0 - nu_i) * (1.0 + nu_i) / young_i + 2.0 * (2.0 - nu_j) * (1.0 + nu_j) / young_j
    )


def effective_radius(r_i, r_j):
    """Reduced radius R* = r_i r_j / (r_i + r_j) (m). For a flat wall pass r_j = inf."""
    return jnp.where(jnp.isinf(r_j), r_i, r_i * r_j / (r_i + r_j))


def effective_mass(m_i, m_j):
    """Reduced mass m* = m_i m_j / (m_i + m_j) (kg). For a wall pass m_j = inf."""
    return jnp.where(jnp.isinf(m_j), m_i, m_i * m_j / (m_i + m_j))


def damping_beta(restitution):
    """beta = ln(e) / sqrt(ln(e)^2 + pi^2); negative for e < 1, zero for e = 1."""
    log_e = jnp.log(restitution)
    return log_e / jnp.sqrt(log_e**2 + jnp.pi**2)


def sphere_mass(radius, density):
    """Mass (kg) of a sphere of radius (m) and density (kg/m^3)."""
    return (4.0 / 3.0) * jnp.pi * radius**3 * density
