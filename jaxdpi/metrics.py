"""Clusters, dispersion fraction (DF), fine particle fraction (FPF) and a smooth DF.

Definitions (Liu et al. 2021; docs/physics.md §7):

* two particles are *linked* when they touch or overlap: centre distance minus the
  radii below ``link_gap`` (default 1e-12 m); clusters are the connected components;
* an API is *detached* when its cluster holds no carrier;
* DF = detached API / all API, FPF = API in carrier-free clusters whose
  volume-equivalent diameter is at most ``cutoff`` (default 5 um) / all API;
* everything counts *primaries*: a representative API of weight N counts N; a
  Discrete Parcel Method parcel counts the primaries it holds (pass ``primaries``).

The volume-equivalent diameter of a cluster is ``(sum_k (2 s_k)^3)^(1/3)`` over its API,
``s_k`` being each entity's *size radius* (``size_radius``; default the simulated radius).
A representative API stands for N primaries that each move like a primary of radius r,
so a lone representative API is N singlets. A Discrete Parcel Method parcel is simulated
as a sphere of radius N^(1/3) r, but it too stands for N primaries; the scenarios size it
by its primary (:func:`primary_radius`, r = radius (w / primaries)^(1/3): unchanged for
representative and full, r for a parcel), so a lone parcel counts as N singlets. Why:
with the sphere's own size a lone parcel of N >= 2 primaries of 5 um is >= 6.3 um and
never fine, so the DPM's FPF would be 0 at every N, while the paper's Fig. 6a reports DPM
FPFs within ~10 % of the full run's 0.307 for N up to 10, falling with N (Liu et al. 2021,
section 3.3). Pass ``size_radius=radius`` for the sphere convention.

Everything here is pure JAX (``jit``/``vmap``-able). Two labelling routes:
:func:`cluster_labels` (dense N x N adjacency, small systems such as microscale
agglomerates) and :func:`cluster_labels_from_edges` (edge lists, e.g. the DEM pair
lists, for large systems; :func:`state_edges` extracts them from a ``DEMState``).
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp

from jaxdpi import materials as mat

LINK_GAP = 1e-12  # m; docs/physics.md §7
DEFAULT_CUTOFF = 5e-6  # m; FPF volume-equivalent diameter cut-off
# A cluster at exactly the cut-off counts (5 um singlets for 5 um API; 15 x 2 um API);
# the relative slack absorbs the rounding of n^(1/3) d.
_CUTOFF_SLACK = 1e-9


def check_cutoff(cutoff) -> float:
    """Validate the FPF cut-off diameter (m) on the host; returns it as float."""
    value = float(cutoff)
    if not value > 0 or value != value or value == float("inf"):
        raise ValueError(
            f"cutoff (FPF volume-equivalent diameter, m) must be a finite number > 0, got {cutoff}"
        )
    return value


def _propagate(labels, i, j, valid):
    """Fixed point of min-label propagation over edges (i, j) plus pointer jumping.

    At the fixed point every edge joins equal labels and each label is a node of its own
    component pointing at itself, which makes it the smallest index of the component.
    """
    n = labels.shape[0]
    big = jnp.iinfo(labels.dtype).max

    def step(lab):
        li, lj = lab[i], lab[j]
        m = jnp.minimum(li, lj)
        m = jnp.where(valid, m, big)
        new = jnp.minimum(lab, jax.ops.segment_min(m, jnp.where(valid, i, n), num_segments=n))
        new = jnp.minimum(new, jax.ops.segment_min(m, jnp.where(valid, j, n), num_segments=n))
        return new[new]  # pointer jumping: halves chain lengths each pass

    def cond(carry):
        lab, old = carry
        return jnp.any(lab != old)

    def body(carry):
        lab, _ = carry
        return step(lab), lab

    lab, _ = jax.lax.while_loop(cond, body, (step(labels), labels))
    return lab


@functools.partial(jax.jit, static_argnames=("n",))
def cluster_labels_from_edges(i, j, linked, n: int):
    """Connected components of n nodes from an edge list.

    Args:
        i, j: (E,) int node indices of candidate edges (entries >= n are ignored).
        linked: (E,) bool, which candidate edges are links.
        n: number of nodes (static).

    Returns:
        (n,) int32 labels: the smallest node index of each node's component.
    """
    i = jnp.asarray(i, jnp.int32)
    j = jnp.asarray(j, jnp.int32)
    valid = linked & (i < n) & (j < n) & (i >= 0) & (j >= 0)
    i = jnp.where(valid, i, 0)
    j = jnp.where(valid, j, 0)
    return _propagate(jnp.arange(n, dtype=jnp.int32), i, j, valid)


def pair_gaps(x, radius):
    """(N, N) surface gaps |x_i - x_j| - r_i - r_j (m); the diagonal is +inf."""
    d = x[:, None, :] - x[None, :, :]
    # double-where keeps the gradient finite on the diagonal (zero distance)
    same = jnp.eye(x.shape[0], dtype=bool)
    d2 = jnp.sum(d * d, axis=-1)
    dist = jnp.sqrt(jnp.where(same, 1.0, d2))
    gap = dist - radius[:, None] - radius[None, :]
    return jnp.where(same, jnp.inf, gap)


@jax.jit
def cluster_labels(x, radius, active=None, link_gap=LINK_GAP):
    """Cluster labels from a dense adjacency (for systems of up to a few thousand).

    Args:
        x: (N, 3) positions (m). radius: (N,) radii (m).
        active: (N,) bool; inactive particles are singletons (default: all active).
        link_gap: particles are linked when their surface gap is below this (m).

    Returns:
        (N,) int32 labels, the smallest index in each cluster.
    """
    n = x.shape[0]
    active = jnp.ones(n, bool) if active is None else active
    adj = (pair_gaps(x, radius) < link_gap) & active[:, None] & active[None, :]
    ii, jj = jnp.triu_indices(n, 1)
    return cluster_labels_from_edges(ii, jj, adj[ii, jj], n)


def state_edges(state, link_gap=LINK_GAP):
    """Candidate edges (i, j, linked) from the pair lists of a (single) ``DEMState``.

    The lists hold every pair closer than the contact distance plus the skin, so every
    touching pair is among them (valid right after a run, whose last drift respected
    the skin criterion).

    Returns:
        (i (E,), j (E,), linked (E,) bool) concatenated over the state's pair lists.
    """
    p = state.particles
    n = p.x.shape[0]
    ii, jj, ll = [], [], []
    for pl in state.pair_lists:
        ok = pl.i < n
        a, b = jnp.where(ok, pl.i, 0), jnp.where(ok, pl.j, 0)
        gap = jnp.linalg.norm(p.x[a] - p.x[b], axis=-1) - p.radius[a] - p.radius[b]
        ii.append(a)
        jj.append(b)
        ll.append(ok & (gap < link_gap) & p.active[a] & p.active[b])
    return jnp.concatenate(ii), jnp.concatenate(jj), jnp.concatenate(ll)


class Dispersion(NamedTuple):
    """Dispersion measures of one configuration (all fractions of API primaries).

    Attributes:
        df: () dispersion fraction. fpf: () fine particle fraction.
        detached: (N,) bool, API whose cluster holds no carrier.
        fine: (N,) bool, detached API in clusters at most the cut-off in diameter.
        labels: (N,) int32 cluster labels.
        size_fraction: (max_size,) fraction of all API primaries released in clusters
            of k = 1 .. max_size simulated API (the last bin collects larger ones).
        n_api: () total API primaries.
    """

    df: jnp.ndarray
    fpf: jnp.ndarray
    detached: jnp.ndarray
    fine: jnp.ndarray
    labels: jnp.ndarray
    size_fraction: jnp.ndarray
    n_api: jnp.ndarray


def primary_radius(radius, weight, primaries):
    """(N,) radius of the primary an entity stands for (m): ``radius (weight /
    primaries)^(1/3)``. Full and representative entities (weight = primaries) keep their
    radius exactly; a DPM parcel (weight 1, N primaries, radius N^(1/3) r) gets r."""
    return radius * jnp.cbrt(weight / primaries)


@functools.partial(jax.jit, static_argnames=("max_size",))
def dispersion_from_labels(
    labels,
    radius,
    species,
    primaries,
    active=None,
    cutoff=DEFAULT_CUTOFF,
    max_size=16,
    size_radius=None,
):
    """DF, FPF and released-cluster sizes from cluster labels.

    Args:
        labels: (N,) int cluster labels (any node index of the cluster, e.g. from
            :func:`cluster_labels`).
        radius: (N,) radius (m) of the simulated spheres.
        species: (N,) int species (0 carrier, 1 API).
        primaries: (N,) primaries each particle stands for (representative weight w,
            or primaries per DPM parcel).
        active: (N,) bool; inactive API are left out of every count.
        cutoff: FPF volume-equivalent diameter cut-off (m), > 0.
        max_size: number of cluster-size bins (static).
        size_radius: (N,) radius (m) each API counts with in the cluster's
            volume-equivalent diameter (default ``radius``; :func:`primary_radius` sizes
            DPM parcels by their primaries, module doc).

    Returns:
        :class:`Dispersion`.
    """
    n = labels.shape[0]
    size_radius = radius if size_radius is None else size_radius
    active = jnp.ones(n, bool) if active is None else active
    is_api = (species == mat.API) & active
    is_carrier = (species == mat.CARRIER) & active
    carriers_in = jax.ops.segment_sum(is_carrier.astype(jnp.int32), labels, num_segments=n)
    detached = is_api & (carriers_in[labels] == 0)
    w = jnp.where(is_api, primaries, 0.0)
    volume = jax.ops.segment_sum(
        jnp.where(is_api, (2.0 * size_radius) ** 3, 0.0), labels, num_segments=n
    )
    members = jax.ops.segment_sum(is_api.astype(jnp.int32), labels, num_segments=n)
    d_eq = jnp.cbrt(volume[labels])
    fine = detached & (d_eq <= cutoff * (1.0 + _CUTOFF_SLACK))
    total = jnp.sum(w)
    safe_total = jnp.where(total > 0, total, 1.0)
    size = jnp.clip(members[labels], 1, max_size) - 1
    size_fraction = (
        jax.ops.segment_sum(jnp.where(detached, w, 0.0), size, num_segments=max_size) / safe_total
    )
    return Dispersion(
        df=jnp.sum(jnp.where(detached, w, 0.0)) / safe_total,
        fpf=jnp.sum(jnp.where(fine, w, 0.0)) / safe_total,
        detached=detached,
        fine=fine,
        labels=labels,
        size_fraction=size_fraction,
        n_api=total,
    )


@functools.partial(jax.jit, static_argnames=("max_size",))
def dispersion(
    x,
    radius,
    species,
    primaries,
    active=None,
    cutoff=DEFAULT_CUTOFF,
    link_gap=LINK_GAP,
    max_size=16,
    size_radius=None,
):
    """DF, FPF and released-cluster sizes of a configuration (dense labelling).

    Args:
        x: (N, 3) positions (m); radius (N,) m; species (N,) int; primaries (N,) primaries
            per particle; active (N,) bool or None.
        cutoff: FPF cut-off diameter (m). link_gap: contact criterion (m).
        max_size: cluster-size bins (static).
        size_radius: as in :func:`dispersion_from_labels`.

    Returns:
        :class:`Dispersion`. ``vmap`` it over a batch of configurations.
    """
    labels = cluster_labels(x, radius, active, link_gap)
    return dispersion_from_labels(
        labels, radius, species, primaries, active, cutoff, max_size, size_radius
    )


def state_dispersion(state, primaries=None, cutoff=DEFAULT_CUTOFF, link_gap=LINK_GAP, max_size=16):
    """:func:`dispersion` of a single ``DEMState`` using its pair lists (scales to large N).

    ``primaries`` defaults to the particles' representative weights; API are sized by
    their primaries (:func:`primary_radius`).
    """
    p = state.particles
    i, j, linked = state_edges(state, link_gap)
    labels = cluster_labels_from_edges(i, j, linked, p.x.shape[0])
    prim = p.weight if primaries is None else primaries
    size = primary_radius(p.radius, p.weight, prim)
    return dispersion_from_labels(
        labels, p.radius, p.species, prim, p.active, cutoff, max_size, size
    )


@functools.partial(jax.jit, static_argnames=("hops",))
def smooth_df(x, radius, species, primaries, sharpness, active=None, link_gap=0.0, hops=1):
    """Differentiable surrogate of DF.

    Each pair gets a soft link ``a_ij = sigmoid(-sharpness (gap_ij - link_gap))``. An
    API's attachment ``p_i`` starts as its soft link to the nearest carrier (``hops=1``:
    a sigmoid of its separation from its carrier) and is then propagated through API
    chains, ``p_i <- max(p_i, max_j a_ij p_j)``, ``hops - 1`` more times, so API resting
    on attached API also count as attached. DF_s = sum_i w_i (1 - p_i) / sum_i w_i.

    As ``sharpness -> inf`` the links become the hard contact test and, with ``hops`` at
    least the longest API chain from a carrier, DF_s -> DF (tested). Gradients flow
    through the positions (and anything that produced them).

    Args:
        x: (N, 3) m; radius: (N,) m; species: (N,) int; primaries: (N,) primaries.
        sharpness: (1/m) slope of the sigmoid, e.g. 1e8 for a 10 nm transition.
        active: (N,) bool or None. link_gap: gap (m) at the sigmoid's midpoint.
        hops: attachment chain length followed (static int >= 1).

    Returns:
        () smooth DF.
    """
    n = x.shape[0]
    active = jnp.ones(n, bool) if active is None else active
    is_api = (species == mat.API) & active
    is_carrier = (species == mat.CARRIER) & active
    gap = pair_gaps(x, radius)
    link = jax.nn.sigmoid(-sharpness * (jnp.where(jnp.isinf(gap), 1.0, gap) - link_gap))
    link = jnp.where(jnp.isinf(gap), 0.0, link)
    to_carrier = jnp.max(jnp.where(is_carrier[None, :], link, 0.0), axis=1)
    p = jnp.where(is_api, to_carrier, 0.0)
    api_link = jnp.where(is_api[:, None] & is_api[None, :], link, 0.0)
    for _ in range(int(hops) - 1):
        p = jnp.maximum(p, jnp.max(api_link * p[None, :], axis=1))
    w = jnp.where(is_api, primaries, 0.0)
    return jnp.sum(w * (1.0 - p)) / jnp.maximum(jnp.sum(w), 1e-300)


def cluster_sizes(labels, species, active=None):
    """(N,) number of API in each particle's cluster (0 for carriers' own count excluded)."""
    n = labels.shape[0]
    active = jnp.ones(n, bool) if active is None else active
    is_api = (species == mat.API) & active
    members = jax.ops.segment_sum(is_api.astype(jnp.int32), labels, num_segments=n)
    return members[labels]


class SmoothDispersion(NamedTuple):
    """Smooth surrogates of one configuration (fractions of API primaries).

    Attributes:
        df: () smooth DF. fpf: () smooth FPF.
        attached: (N,) soft attachment p_i in [0, 1] of each API to a carrier (0 for
            carriers). fine: (N,) soft indicator of a released fine API.
    """

    df: jnp.ndarray
    fpf: jnp.ndarray
    attached: jnp.ndarray
    fine: jnp.ndarray


@functools.partial(jax.jit, static_argnames=("squarings",))
def smooth_dispersion(
    x,
    radius,
    species,
    primaries,
    width,
    active=None,
    link_gap=LINK_GAP,
    cutoff=DEFAULT_CUTOFF,
    offset=4.0,
    squarings=None,
):
    """Differentiable surrogates of DF and FPF whose limit as ``width -> 0`` is the count.

    Soft links. Each pair gets ``a_ij = sigmoid((g0 - gap_ij) / width)`` with midpoint
    ``g0 = link_gap + offset * width`` (m). The offset keeps touching particles (gap
    about minus the ~1 nm cohesive overlap) clearly linked at practical widths
    (sigmoid(4) = 0.982); it vanishes with the width, so the hard test
    ``gap < link_gap`` is recovered.

    Soft clusters. ``R`` is the soft reachability between API through API chains: start
    from ``max(I, a)`` on API pairs and square it in the max-product semiring,
    ``R <- max(R, max_k R_ik R_kj)``, ``squarings`` times (each doubles the chain length
    followed; default ceil(log2 N), i.e. every chain). With 0/1 links this is exactly
    the connected-component relation of :func:`cluster_labels`.

    * attachment ``p_i = max_j R_ij c_j``, with ``c_j`` the soft link of API j to any
      carrier: an API is attached when a chain of API leads to a carrier;
    * soft cluster volume ``V_i = sum_j R_ij (2 r_j)^3`` over API j (i included);
    * fine ``f_i = (1 - p_i) sigmoid((V_mid - V_i) / (v (width / d)))`` where ``d`` is
      the largest simulated API diameter, ``v = d^3`` and ``V_mid = (n_max + 1/2) v``,
      ``n_max`` being the number of such API whose volume-equivalent diameter is still
      within ``cutoff`` (1 for 5 um API and a 5 um cut-off, 15 for 2 um API). The size
      step is half-way between the allowed and the first forbidden cluster, and its
      width (in API counts) ``width / d`` vanishes with the gap width, so for API of one
      size (every jaxdpi scenario) the limit is exactly :func:`dispersion`'s FPF.

    DF_s = sum_i w_i (1 - p_i) / sum_i w_i, FPF_s = sum_i w_i f_i / sum_i w_i over API
    (w = primaries). Both tested against :func:`dispersion` as the width goes to 0
    (tests/test_calibrate.py). Cost: O(N^3) per squaring (dense), for microscale systems.

    Args:
        x: (N, 3) positions (m). radius: (N,) m. species: (N,) int. primaries: (N,).
        width: sigmoid transition width (m), > 0 (traced: changing it does not recompile).
        active: (N,) bool or None (inactive particles are left out).
        link_gap: contact criterion (m). cutoff: FPF cut-off diameter (m).
        offset: midpoint shift in widths (>= 0).
        squarings: static int or None (ceil(log2 N)).

    Returns:
        :class:`SmoothDispersion`.
    """
    n = x.shape[0]
    active = jnp.ones(n, bool) if active is None else active
    is_api = (species == mat.API) & active
    is_carrier = (species == mat.CARRIER) & active
    gap = pair_gaps(x, radius)
    finite = jnp.isfinite(gap)
    mid = link_gap + offset * width
    link = jax.nn.sigmoid((mid - jnp.where(finite, gap, 0.0)) / width)
    link = jnp.where(finite, link, 0.0)
    to_carrier = jnp.max(jnp.where(is_carrier[None, :], link, 0.0), axis=1)
    both_api = is_api[:, None] & is_api[None, :]
    reach = jnp.where(both_api, link, 0.0)
    reach = jnp.maximum(reach, jnp.diag(is_api.astype(x.dtype)))
    k = max(1, (n - 1).bit_length()) if squarings is None else int(squarings)
    for _ in range(k):
        reach = jnp.maximum(reach, jnp.max(reach[:, :, None] * reach[None, :, :], axis=1))
    attached = jnp.where(is_api, jnp.max(reach * to_carrier[None, :], axis=1), 0.0)
    d_api = 2.0 * jnp.max(jnp.where(is_api, radius, 0.0))
    d_safe = jnp.where(d_api > 0, d_api, 1.0)
    unit = d_safe**3
    vol = jnp.sum(reach * jnp.where(is_api, (2.0 * radius) ** 3, 0.0)[None, :], axis=1)
    n_max = jnp.floor((cutoff * (1.0 + _CUTOFF_SLACK)) ** 3 / unit * (1.0 + 1e-12))
    size_ok = jax.nn.sigmoid(((n_max + 0.5) * unit - vol) / (unit * width / d_safe))
    fine = jnp.where(is_api, (1.0 - attached) * size_ok, 0.0)
    w = jnp.where(is_api, primaries, 0.0)
    total = jnp.maximum(jnp.sum(w), 1e-300)
    return SmoothDispersion(
        df=jnp.sum(w * (1.0 - attached)) / total,
        fpf=jnp.sum(w * fine) / total,
        attached=attached,
        fine=fine,
    )
