"""DEM parameters (a pytree of arrays) and static configuration.

``DEMParams`` holds every physical constant as a JAX array, so sweeps (``vmap``) and fits
(``grad``) over any of them need no recompilation. ``DEMConfig`` holds the static,
hashable choices that change the compiled program (models, neighbour-list skin...).
"""

from __future__ import annotations

import dataclasses

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np

from jaxdpi import materials as mat
from jaxdpi.dem.forces import TANGENTIAL_CAPS

PAIR_KERNELS = ("xla", "native", "auto")


class DEMParams(eqx.Module):
    """Physical parameters of a DEM system (SI units). Species index 0 = carrier, 1 = API.

    Attributes:
        young: (2,) Young's modulus per species (Pa).
        poisson: (2,) Poisson ratio per species.
        young_wall, poisson_wall: wall material (Pa, -).
        restitution, restitution_wall: coefficient of restitution particle-particle and
            particle-wall, in (0, 1].
        mu_s, mu_s_wall: sliding friction coefficients (-).
        mu_r, mu_r_wall: rolling friction coefficients (-).
        hamaker, hamaker_wall: Hamaker constants (J) particle-particle and particle-wall
            (the wall value is only used by walls whose ``cohesive`` flag is set).
        s_min: minimum separation of the van der Waals law (m).
        gravity: (3,) gravitational acceleration (m/s^2).
        soft_theta, soft_shift, soft_gap: Gu et al. softening correction (theta,
            s0 (m), s_S,min (m)); theta = 1, s0 = 0, s_S,min = s_min switches it off.
            Build them with :func:`jaxdpi.dem.softening.soften`.
    """

    young: jnp.ndarray
    poisson: jnp.ndarray
    young_wall: jnp.ndarray
    poisson_wall: jnp.ndarray
    restitution: jnp.ndarray
    restitution_wall: jnp.ndarray
    mu_s: jnp.ndarray
    mu_s_wall: jnp.ndarray
    mu_r: jnp.ndarray
    mu_r_wall: jnp.ndarray
    hamaker: jnp.ndarray
    hamaker_wall: jnp.ndarray
    s_min: jnp.ndarray
    gravity: jnp.ndarray
    soft_theta: jnp.ndarray
    soft_shift: jnp.ndarray
    soft_gap: jnp.ndarray

    @classmethod
    def create(
        cls,
        *,
        young=mat.PAPER_YOUNG,
        poisson=mat.PAPER_POISSON,
        young_wall=None,
        poisson_wall=None,
        restitution=mat.PAPER_RESTITUTION,
        restitution_wall=None,
        mu_s=mat.PAPER_MU_SLIDING,
        mu_s_wall=None,
        mu_r=mat.PAPER_MU_ROLLING,
        mu_r_wall=None,
        hamaker=mat.PAPER_HAMAKER,
        hamaker_wall=None,
        s_min=mat.PAPER_S_MIN,
        gravity=(0.0, 0.0, -9.81),
        validate=True,
    ) -> DEMParams:
        """Parameters with the paper's Table 2 as defaults; wall values default to the
        particle values. ``young``/``poisson`` may be scalars or (carrier, API) pairs."""

        def f(x):
            return jnp.asarray(x, dtype=jnp.float64)

        young = f(jnp.broadcast_to(f(young), (mat.N_SPECIES,)))
        poisson = f(jnp.broadcast_to(f(poisson), (mat.N_SPECIES,)))
        params = cls(
            young=young,
            poisson=poisson,
            young_wall=f(young[0] if young_wall is None else young_wall),
            poisson_wall=f(poisson[0] if poisson_wall is None else poisson_wall),
            restitution=f(restitution),
            restitution_wall=f(restitution if restitution_wall is None else restitution_wall),
            mu_s=f(mu_s),
            mu_s_wall=f(mu_s if mu_s_wall is None else mu_s_wall),
            mu_r=f(mu_r),
            mu_r_wall=f(mu_r if mu_r_wall is None else mu_r_wall),
            hamaker=f(hamaker),
            hamaker_wall=f(hamaker if hamaker_wall is None else hamaker_wall),
            s_min=f(s_min),
            gravity=f(gravity),
            soft_theta=f(1.0),
            soft_shift=f(0.0),
            soft_gap=f(s_min),
        )
        if validate:
            validate_params(params)
        return params


def _check(name, value, ok, allowed):
    value = np.asarray(value)
    bad = ~ok(value)
    if np.any(bad) or not np.all(np.isfinite(value)):
        shown = value[bad] if np.any(bad) else value[~np.isfinite(value)]
        raise ValueError(f"{name} must be {allowed}; got {shown.ravel()[:4].tolist()}")


def validate_params(params: DEMParams) -> None:
    """Raise ValueError naming the first parameter outside its allowed range.

    Works on concrete (possibly batched) parameters; call it outside ``jit``.
    """
    _check("young (Young's modulus, Pa)", params.young, lambda v: v > 0, "> 0 Pa")
    _check("young_wall (Pa)", params.young_wall, lambda v: v > 0, "> 0 Pa")
    for name in ("poisson", "poisson_wall"):
        _check(name, getattr(params, name), lambda v: (v > -1) & (v < 0.5), "in (-1, 0.5)")
    for name in ("restitution", "restitution_wall"):
        _check(name, getattr(params, name), lambda v: (v > 0) & (v <= 1), "in (0, 1]")
    for name in ("mu_s", "mu_s_wall", "mu_r", "mu_r_wall"):
        _check(name + " (friction coefficient)", getattr(params, name), lambda v: v >= 0, ">= 0")
    for name in ("hamaker", "hamaker_wall"):
        _check(name + " (Hamaker constant, J)", getattr(params, name), lambda v: v >= 0, ">= 0 J")
    _check("s_min (minimum separation, m)", params.s_min, lambda v: v > 0, "> 0 m")
    _check("soft_theta", params.soft_theta, lambda v: (v > 0) & (v <= 1), "in (0, 1]")
    _check("gravity (m/s^2)", params.gravity, lambda v: np.ones_like(v, bool), "finite")


def broadcast_params(params: DEMParams, batch: int, **overrides) -> DEMParams:
    """A batch of ``batch`` parameter sets: every leaf gets a leading axis.

    ``overrides`` give per-member values, e.g. ``hamaker=jnp.logspace(-20, -19, 8)``.
    """

    def bcast(x):
        return jnp.broadcast_to(x, (batch,) + jnp.shape(x))

    out = jax.tree_util.tree_map(bcast, params)
    for name, value in overrides.items():
        value = jnp.asarray(value, jnp.float64)
        old = getattr(params, name)
        if value.shape[:1] != (batch,):
            raise ValueError(
                f"override {name!r} must have leading dimension {batch}, got {value.shape}"
            )
        out = eqx.tree_at(
            lambda p, name=name: getattr(p, name),
            out,
            jnp.broadcast_to(
                value.reshape((batch,) + (1,) * jnp.ndim(old)), (batch,) + jnp.shape(old)
            ),
        )
    return out


@dataclasses.dataclass(frozen=True)
class DEMConfig:
    """Static choices (changing one recompiles).

    Attributes:
        rolling_model: 'cdt' (constant directional torque, default), 'epsd2' or 'none'.
        scale_rolling: multiply the rolling torque by max(w_i, w_j) like every other pair
            force (consistent representative scaling, default) or leave it unscaled (the
            authors' inhaler tutorial used plain ``cdt``).
        cohesion: particle-particle van der Waals on. When off, neighbour lists only
            reach contacts (plus skin), which makes non-cohesive runs cheaper.
        cohesion_range: van der Waals cutoff s_max in units of R* (authors: 1).
        skin: Verlet skin (m); lists are rebuilt when any particle moved > skin/2.
        interactions: species pairs that interact, e.g. ((0,0), (0,1), (1,1)).
        neighbor_method: 'auto', 'brute' (all pairs, small systems) or 'cell'.
        capacity_margin: head-room factor when (re)allocating list capacities.
        tangential_cap: Coulomb limit of the history tangential force (see
            :func:`jaxdpi.dem.forces.hertz_mindlin_contact`). 'liggghts' (default, the
            authors' code): only the spring is capped, at mu_s |F_n| with F_n the signed
            damped Hertz force; the dashpot is added on top while sticking. 'total': the
            whole spring + dashpot force is capped at mu_s max(F_n, 0), so |F_t| never
            exceeds mu_s times the repulsive normal force (rigid-body Coulomb friction).
        pair_kernel: how particle-pair and particle-wall contact forces are evaluated.
            'auto' (default): the environment variable ``JAXDPI_PAIR_KERNEL`` ('xla' or
            'native') if set, else 'native' when the default backend is the CPU and the
            kernels build, else 'xla'. 'xla': the JAX laws of
            :mod:`jaxdpi.dem.interactions`. 'native': the same laws in fused, vectorised
            C++ passes (:mod:`jaxdpi.native`, built on first use with the machine's C++
            compiler; CPU only; an error when they cannot be built). Both agree to
            round-off (``tests/test_native_pair_kernel.py``); derivatives always come from
            the JAX laws.
    """

    rolling_model: str = "cdt"
    scale_rolling: bool = True
    cohesion: bool = True
    cohesion_range: float = 1.0
    skin: float = 0.5e-6
    interactions: tuple = ((0, 0), (0, 1), (1, 1))
    neighbor_method: str = "auto"
    capacity_margin: float = 1.3
    tangential_cap: str = "liggghts"
    pair_kernel: str = "auto"

    def __post_init__(self):
        if self.rolling_model not in ("cdt", "epsd2", "none"):
            raise ValueError(
                f"rolling_model must be 'cdt', 'epsd2' or 'none', got {self.rolling_model!r}"
            )
        if self.tangential_cap not in TANGENTIAL_CAPS:
            raise ValueError(
                f"tangential_cap must be 'liggghts' or 'total', got {self.tangential_cap!r}"
            )
        if self.pair_kernel not in PAIR_KERNELS:
            raise ValueError(
                f"pair_kernel must be one of {', '.join(map(repr, PAIR_KERNELS))}, got {self.pair_kernel!r}"
            )
        if self.neighbor_method not in ("auto", "brute", "cell"):
            raise ValueError(
                f"neighbor_method must be 'auto', 'brute' or 'cell', got {self.neighbor_method!r}"
            )
        if not self.skin > 0:
            raise ValueError(f"skin must be > 0 m, got {self.skin}")
        if not self.cohesion_range > 0:
            raise ValueError(f"cohesion_range must be > 0 (units of R*), got {self.cohesion_range}")
        if not self.capacity_margin >= 1.0:
            raise ValueError(f"capacity_margin must be >= 1, got {self.capacity_margin}")
        for pair in self.interactions:
            if len(pair) != 2 or any(s not in (0, 1) for s in pair):
                raise ValueError(
                    f"interactions entries must be species pairs in {{0,1}}, got {pair}"
                )
