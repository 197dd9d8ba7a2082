"""Host-side checks of a DEM state: initial overlaps and NaN/Inf.

:class:`~jaxdpi.dem.simulation.Simulation` runs them outside ``jit``: the overlap check
when a state is set up (a large initial overlap would explode), the finite check after
every compiled call (it names the step, batch member and particle that went bad).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from jaxdpi.dem.integrate import DEMState


class NonFiniteStateError(FloatingPointError):
    """The state holds NaN or Inf (reports step, batch member and particle)."""


def _max_relative_overlap(state: DEMState, geometry):
    """Largest overlap / smaller radius over listed pairs and walls, with its location."""
    p = state.particles
    n = p.x.shape[0]
    worst = jnp.zeros(())
    where = jnp.array([-1, -1])
    for pl in state.pair_lists:
        valid = pl.i < n
        d = jnp.linalg.norm(p.x[pl.i] - p.x[pl.j], axis=-1)
        rel = (p.radius[pl.i] + p.radius[pl.j] - d) / jnp.minimum(p.radius[pl.i], p.radius[pl.j])
        rel = jnp.where(valid, rel, -jnp.inf)
        k = jnp.argmax(rel)
        better = rel[k] > worst
        worst = jnp.where(better, rel[k], worst)
        where = jnp.where(better, jnp.array([pl.i[k], pl.j[k]]), where)
    for w, wall in enumerate(geometry):
        d, _ = wall.distance(p.x)
        rel = jnp.where(jnp.isfinite(d) & p.active, (p.radius - d) / p.radius, -jnp.inf)
        k = jnp.argmax(rel)
        better = rel[k] > worst
        worst = jnp.where(better, rel[k], worst)
        where = jnp.where(better, jnp.array([k, -2 - w]), where)
    return worst, where


_OVERLAP = jax.jit(_max_relative_overlap)
_OVERLAP_BATCH = jax.jit(jax.vmap(_max_relative_overlap, in_axes=(0, None)))


def check_overlap(worst, where, tolerance: float, prefix: str = "") -> None:
    """Raise ValueError if ``worst`` (from :func:`_max_relative_overlap`) exceeds ``tolerance``.

    ``where`` (2,) names the pair (a wall ``w`` as ``-2 - w``); ``prefix`` starts the
    message (e.g. the batch member).
    """
    worst = float(worst)
    if worst > tolerance:
        i, j = (int(v) for v in np.asarray(where))
        other = f"particle {j}" if j >= 0 else f"wall {-2 - j}"
        raise ValueError(
            f"{prefix}initial overlap between particle {i} and {other} is {worst:.3g} of the "
            f"smaller radius; overlap_tolerance allows {tolerance:.3g}"
        )


@jax.jit
def _all_finite(x, v, omega):
    return jnp.all(jnp.isfinite(x)) & jnp.all(jnp.isfinite(v)) & jnp.all(jnp.isfinite(omega))


def check_finite(state: DEMState) -> None:
    """Raise NonFiniteStateError naming the step, batch member and particle.

    Called by the host after every compiled chunk, so the common case is one scalar
    reduction on the device; the arrays come to the host only to name a culprit.
    """
    p = state.particles
    if bool(_all_finite(p.x, p.v, p.omega)):
        return
    for name, arr in (("x", p.x), ("v", p.v), ("omega", p.omega)):
        a = np.asarray(arr)
        bad = ~np.all(np.isfinite(a), axis=-1)
        if np.any(bad):
            idx = np.argwhere(bad)[0]
            step = (
                np.asarray(state.step)[tuple(idx[:-1])] if idx.size > 1 else np.asarray(state.step)
            )
            member = f"batch member {tuple(int(v) for v in idx[:-1])}, " if idx.size > 1 else ""
            raise NonFiniteStateError(
                f"non-finite {name} at step {int(step)}: {member}particle {int(idx[-1])}"
            )
