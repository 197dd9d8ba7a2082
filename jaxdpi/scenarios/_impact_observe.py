"""The impact loop's observation: clusters from the DEM pair lists, DF/FPF, the escape rule.

One call observes every member of the batched ``DEMState`` (``vmap``) without an N x N
array, so agglomerates of ~2000 API per carrier (2 um API on a 70 um carrier) fit:

* *clusters*: the links are read from the state's pair lists
  (:func:`jaxdpi.metrics.state_edges`). A list holds every pair whose centres were closer
  than ``r_i + r_j + reach R* + skin`` at its build and the engine rebuilds before any
  particle drifts skin/2, so every pair closer than ``reach R*`` >= 0, in particular every
  touching pair, is listed at any step: the labels are those of the dense adjacency.
  With ``api_api=False`` there is no API-API list (the diagnostic removes those
  interactions), so that case keeps the dense labelling of :func:`metrics.cluster_labels`.
* *escape rule* (see :mod:`jaxdpi.scenarios.impact`): a lone detached API is frozen when
  its gap to *every* other active particle exceeds ``escape_gap`` and it recedes from
  *every* one of them. The pair lists cannot decide this: they cover ``reach R* + skin``
  (0.5 um + 2 um for 2 um API-API pairs, below the 5 um default ``escape_gap``), so an
  unlisted pair is not known to be far; and "receding from all" is not a range test at
  all (a fragment far away but approaching blocks the escape). Neither a wider list nor
  a cell query of range ``escape_gap`` gives the same rule. It is evaluated exactly
  instead, only for the candidate rows (lone detached API), ``ESCAPE_BLOCK`` rows at a
  time against all N particles: O(candidates x N) work, O(ESCAPE_BLOCK x N) memory.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxdpi import materials as mat
from jaxdpi import metrics
from jaxdpi.scenarios._impact_setup import carrier_indices
from jaxdpi.scenarios.agglomerate import AgglomerateSpec, agglomerate_particles

ESCAPE_BLOCK = 32  # candidate rows per pass of the escape test (memory ~ 32 x N per member)


def count_clusters(labels):
    """() number of clusters of (N,) labels that name the smallest index of each."""
    return jnp.sum(labels == jnp.arange(labels.shape[0]))


def _far_rows(x, v, radius, active, rows, escape_gap):
    """(K,) bool: row particle i (index N = padding) is farther than ``escape_gap`` from,
    and receding from, every other active particle (the dense rule's formulas, row-wise).
    """
    n = x.shape[0]
    r = jnp.where(rows < n, rows, 0)
    same = r[:, None] == jnp.arange(n)[None, :]
    d = x[r][:, None, :] - x[None, :, :]  # (K, N, 3)
    dist = jnp.sqrt(jnp.where(same, 1.0, jnp.sum(d * d, axis=-1)))
    gap = jnp.where(same, jnp.inf, dist - radius[r][:, None] - radius[None, :])
    recede = jnp.sum(d * (v[r][:, None, :] - v[None, :, :]), axis=-1) > 0
    others = active[None, :] & ~same
    return jnp.all(~others | ((gap > escape_gap) & recede), axis=1) & (rows < n)


def far_and_receding(x, v, radius, active, candidates, escape_gap, block=ESCAPE_BLOCK):
    """Which candidates are far from and receding from every other active particle.

    Args:
        x, v: (N, 3) positions (m) and velocities (m/s). radius: (N,) m.
        active: (N,) bool, the particles that count as others.
        candidates: (N,) bool, the rows to test (others' rows are False in the result).
        escape_gap: surface gap (m) every other active particle must exceed.
        block: rows per pass (static).

    Returns:
        (N,) bool. Work O(candidates x N), memory O(block x N): the candidates are
        compacted and tested ``block`` at a time until none is left.
    """
    n = x.shape[0]
    n_pad = -(-n // block) * block
    rows = jnp.nonzero(candidates, size=n_pad, fill_value=n)[0].astype(jnp.int32)
    count = jnp.sum(candidates)

    def body(carry):
        k, out = carry
        chunk = jax.lax.dynamic_slice(rows, (k * block,), (block,))
        far = _far_rows(x, v, radius, active, chunk, escape_gap)
        return k + 1, out.at[chunk].set(far, mode="drop")

    _, out = jax.lax.while_loop(
        lambda c: c[0] * block < count, body, (jnp.zeros((), jnp.int32), jnp.zeros(n, bool))
    )
    return out


def _labels(state, imp):
    """(N,) cluster labels of one member (inactive particles are singletons)."""
    p = state.particles
    if not imp.api_api:  # no API-API pair list to read the API-API contacts from
        return metrics.cluster_labels(p.x, p.radius, p.active, imp.link_gap)
    i, j, linked = metrics.state_edges(state, imp.link_gap)
    return metrics.cluster_labels_from_edges(i, j, linked, p.x.shape[0])


def _observe_fn(spec: AgglomerateSpec, imp):
    """``observe(states)``: jit(vmap) over the batched ``DEMState`` of per-member
    (df, fpf, size_fraction, n_clusters, apart_or_bound, escaped).

    Inactive (escaped) particles are singletons for the linking but still counted.
    Cached per spec and the ImpactSpec fields it reads, so repeated runs (and runs that
    differ only in their run control, e.g. a warm-up) do not recompile.
    """
    keys = ("target", "link_gap", "cutoff", "escape_gap", "api_api")
    return _observe_cached(spec, _ObserveKey(*(getattr(imp, k) for k in keys)))


class _ObserveKey(NamedTuple):
    """The ImpactSpec fields the observation reads (hashable cache key)."""

    target: str
    link_gap: float
    cutoff: float
    escape_gap: float
    api_api: bool


@functools.lru_cache(maxsize=32)
def _observe_cached(spec: AgglomerateSpec, imp: _ObserveKey):
    n_body = 1 if imp.target == "wall" else 2
    one_body = agglomerate_particles(spec, np.zeros((spec.n_sim, 3)))
    radius = jnp.tile(one_body.radius, n_body)
    species = jnp.tile(one_body.species, n_body)
    primaries = jnp.asarray(np.tile(spec.primaries(), n_body))
    # DPM parcels count as their primaries in the FPF size test (metrics module doc)
    size_radius = metrics.primary_radius(radius, jnp.tile(one_body.weight, n_body), primaries)
    carriers = carrier_indices(spec, imp)
    is_api = species == mat.API

    def one(state):
        x, v, active = state.particles.x, state.particles.v, state.particles.active
        labels = _labels(state, imp)
        d = metrics.dispersion_from_labels(
            labels, radius, species, primaries, None, imp.cutoff, size_radius=size_radius
        )
        if imp.target == "wall":
            c = carriers[0]
            gap = x[c, 2] - radius[c]
            apart = (gap > imp.link_gap) & (v[c, 2] > 0)
        else:
            a, b = carriers
            receding = jnp.dot(x[b] - x[a], v[b] - v[a]) > 0
            apart = (d.labels[a] == d.labels[b]) | receding
        # Escape rule: a lone API far from every active particle and receding from all
        # of them (and from the wall) flies ballistically from then on; freezing it
        # (active = False: it keeps moving but no longer interacts) changes nothing
        # but the cost, since beyond the cohesion cutoff no force acts on it.
        lone = metrics.cluster_sizes(d.labels, species) == 1
        candidate = active & is_api & d.detached & lone
        if imp.target == "wall":
            candidate = candidate & (v[:, 2] > 0)
        if imp.escape_gap > 0:
            escaped = far_and_receding(x, v, radius, active, candidate, imp.escape_gap)
        else:  # the rule is off: nothing to test
            escaped = jnp.zeros_like(candidate)
        return d.df, d.fpf, d.size_fraction, count_clusters(d.labels), apart, escaped

    return jax.jit(jax.vmap(one))
