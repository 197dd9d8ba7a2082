"""Cluster labelling, DF/FPF and the smooth DF surrogate.

The labelling is checked against scipy's connected components (an independent
implementation); DF/FPF against a direct numpy count on the same scipy components.
"""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from jaxdpi import metrics

R_C, R_A = 35e-6, 2.5e-6


def random_spheres(rng, n, box, r):
    x = rng.uniform(0, box, size=(n, 3))
    return x, np.full(n, r)


def scipy_labels(x, radius, link_gap=metrics.LINK_GAP):
    d = np.linalg.norm(x[:, None] - x[None], axis=-1) - radius[:, None] - radius[None]
    np.fill_diagonal(d, np.inf)
    ii, jj = np.nonzero(d < link_gap)
    g = coo_matrix((np.ones(ii.size), (ii, jj)), shape=(len(x),) * 2)
    return connected_components(g, directed=False)[1]


def same_partition(a, b):
    a, b = np.asarray(a), np.asarray(b)
    # a bijection between labels: each a-class maps to one b-class and vice versa
    pairs = set(zip(a.tolist(), b.tolist(), strict=True))
    return len(pairs) == len(set(a.tolist())) == len(set(b.tolist()))


@pytest.mark.parametrize("seed,n,box", [(0, 200, 40e-6), (1, 300, 45e-6), (2, 50, 10e-6)])
def test_labels_match_scipy(seed, n, box):
    rng = np.random.default_rng(seed)
    x, r = random_spheres(rng, n, box, 1.5e-6)
    ours = np.asarray(jax.jit(metrics.cluster_labels)(jnp.asarray(x), jnp.asarray(r)))
    ref = scipy_labels(x, r)
    assert len(set(ref.tolist())) not in (1, n)  # a non-trivial partition
    assert same_partition(ours, ref)
    # label = smallest index of the component
    for lab in set(ours.tolist()):
        assert lab == np.flatnonzero(ours == lab).min()


def test_long_chain_is_one_cluster():
    n = 257  # a chain needs many propagation passes without pointer jumping
    x = np.zeros((n, 3))
    x[:, 0] = np.arange(n) * 2 * R_A * (1 - 1e-6)
    perm = np.random.default_rng(3).permutation(n)
    lab = np.asarray(metrics.cluster_labels(jnp.asarray(x[perm]), jnp.full(n, R_A)))
    assert np.all(lab == 0)


def test_edge_labels_match_dense():
    rng = np.random.default_rng(4)
    x, r = random_spheres(rng, 150, 35e-6, 1.5e-6)
    n = len(x)
    ii, jj = np.triu_indices(n, 1)
    gap = np.linalg.norm(x[ii] - x[jj], axis=-1) - r[ii] - r[jj]
    near = gap < 2e-6  # a candidate list, like a Verlet list, with padding entries
    ii, jj, linked = ii[near], jj[near], gap[near] < metrics.LINK_GAP
    pad = 20
    ii = np.r_[ii, np.full(pad, n)]
    jj = np.r_[jj, np.full(pad, n)]
    linked = np.r_[linked, np.ones(pad, bool)]
    lab = metrics.cluster_labels_from_edges(
        jnp.asarray(ii), jnp.asarray(jj), jnp.asarray(linked), n
    )
    assert same_partition(lab, scipy_labels(x, r))


def agglomerate_like(rng, n_api=40, n_detached=10, weight=1.0):
    """A carrier with API on its surface, some API pulled off as singlets and pairs."""
    dirs = rng.normal(size=(n_api, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    x = dirs * (R_C + R_A - 1e-9)
    # detached: move outwards by 3 um; every second one takes its neighbour along
    for k in range(n_detached):
        x[k] = dirs[k] * (R_C + R_A + 3e-6 + 20e-6 * k)
    for k in range(0, n_detached - 1, 4):  # pair k with k+1 (touching)
        x[k + 1] = x[k] + dirs[k] * (2 * R_A - 1e-9)
    xs = np.vstack([[0, 0, 0], x])
    radius = np.r_[R_C, np.full(n_api, R_A)]
    species = np.r_[0, np.ones(n_api, int)]
    w = np.r_[1.0, np.full(n_api, weight)]
    return xs, radius, species, w


def reference_dispersion(x, radius, species, w, cutoff):
    lab = scipy_labels(x, radius)
    api = species == 1
    has_carrier = {lab[k] for k in np.flatnonzero(species == 0)}
    det = api & np.array([lab[k] not in has_carrier for k in range(len(x))])
    vol = {lab_: np.sum((2 * radius[(lab == lab_) & api]) ** 3) for lab_ in set(lab.tolist())}
    deq = np.array([np.cbrt(vol[lab[k]]) for k in range(len(x))])
    fine = det & (deq <= cutoff * (1 + 1e-9))
    return w[det].sum() / w[api].sum(), w[fine].sum() / w[api].sum()


@pytest.mark.parametrize("weight", [1.0, 10.0])
def test_df_fpf_match_direct_count(weight):
    rng = np.random.default_rng(5)
    x, r, s, w = agglomerate_like(rng, weight=weight)
    out = metrics.dispersion(jnp.asarray(x), jnp.asarray(r), jnp.asarray(s), jnp.asarray(w))
    df, fpf = reference_dispersion(x, r, s, w, 5e-6)
    assert 0 < fpf < df < 1
    assert float(out.df) == pytest.approx(df, abs=1e-12)
    assert float(out.fpf) == pytest.approx(fpf, abs=1e-12)
    # released-size distribution sums to DF
    assert float(jnp.sum(out.size_fraction)) == pytest.approx(df, abs=1e-12)
    assert float(out.n_api) == pytest.approx(w[s == 1].sum())


def test_fpf_cutoff_counts_small_clusters():
    # 2 um API: clusters of up to 15 API have n^(1/3) 2 um <= 5 um
    r = 1e-6
    for n, expect in ((15, 1.0), (16, 0.0)):
        x = np.zeros((n, 3))
        x[:, 0] = np.arange(n) * 2 * r * (1 - 1e-7)
        out = metrics.dispersion(jnp.asarray(x), jnp.full(n, r), jnp.ones(n, int), jnp.ones(n))
        assert float(out.df) == 1.0
        assert float(out.fpf) == expect


def test_dispersion_batched_and_inactive():
    rng = np.random.default_rng(6)
    xs, r, s, w = agglomerate_like(rng)
    batch = jnp.stack([jnp.asarray(xs), jnp.asarray(xs * 1.0)])
    out = jax.vmap(lambda x: metrics.dispersion(x, jnp.asarray(r), jnp.asarray(s), jnp.asarray(w)))(
        batch
    )
    single = metrics.dispersion(jnp.asarray(xs), jnp.asarray(r), jnp.asarray(s), jnp.asarray(w))
    assert out.df.shape == (2,)
    np.testing.assert_array_equal(np.asarray(out.df), [float(single.df)] * 2)
    np.testing.assert_array_equal(np.asarray(out.fpf), [float(single.fpf)] * 2)
    assert float(single.df) == pytest.approx(reference_dispersion(xs, r, s, w, 5e-6)[0])
    assert float(single.df) > 0  # the batch compares something that detached
    active = np.ones(len(xs), bool)
    active[1] = False  # a detached one removed from the counts
    out2 = metrics.dispersion(
        jnp.asarray(xs), jnp.asarray(r), jnp.asarray(s), jnp.asarray(w), jnp.asarray(active)
    )
    df, _ = reference_dispersion(xs[active], r[active], s[active], w[active], 5e-6)
    assert float(out2.df) == pytest.approx(df)


def test_bad_cutoff_rejected():
    for bad in (0.0, -1e-6, float("nan")):
        with pytest.raises(ValueError, match="cutoff"):
            metrics.check_cutoff(bad)


def test_smooth_df_converges_to_df():
    rng = np.random.default_rng(7)
    x, r, s, w = agglomerate_like(rng)
    # an API resting on an attached API (a chain of two from the carrier)
    x = np.vstack([x, x[-1] * (1 + (2 * R_A - 2e-9) / np.linalg.norm(x[-1]))])
    r, s, w = np.r_[r, R_A], np.r_[s, 1], np.r_[w, 1.0]
    args = [jnp.asarray(a) for a in (x, r, s, w)]
    df = float(metrics.dispersion(*args).df)
    errors = [
        abs(float(metrics.smooth_df(*args, sharpness=k, hops=3)) - df)
        for k in (1e7, 1e8, 1e9, 1e10, 1e11)
    ]
    assert all(b < a for a, b in zip(errors, errors[1:], strict=False))
    assert errors[-1] < 1e-6
    # one hop treats the API on an API as detached: its limit is off by that API
    one_hop = float(metrics.smooth_df(*args, sharpness=1e11, hops=1))
    assert one_hop == pytest.approx(df + 1 / w[s == 1].sum(), abs=1e-6)


def test_smooth_df_gradient_matches_finite_differences():
    rng = np.random.default_rng(8)
    x, r, s, w = agglomerate_like(rng, n_api=12, n_detached=4)
    x[1] = x[1] / np.linalg.norm(x[1]) * (R_C + R_A + 30e-9)  # one API near the threshold
    r_, s_, w_ = jnp.asarray(r), jnp.asarray(s), jnp.asarray(w)

    def f(x):
        return metrics.smooth_df(x, r_, s_, w_, sharpness=3e7, hops=2)

    x0 = jnp.asarray(x)
    g = jax.grad(f)(x0)
    direction = jnp.asarray(rng.normal(size=x.shape)) * 1e-8
    h = 1e-3
    fd = (f(x0 + h * direction) - f(x0 - h * direction)) / (2 * h)
    assert float(jnp.abs(jnp.sum(g * direction))) > 0
    assert float(jnp.sum(g * direction)) == pytest.approx(float(fd), rel=1e-5)


def touching_mixture(rng, n_carrier=3, n_api=300, box=120e-6):
    """Carriers (35 um) and API (1 um): each API either free in the box or placed on a
    random earlier particle (1 A overlap), so clusters of many sizes form."""
    radius = np.r_[np.full(n_carrier, R_C), np.full(n_api, 1e-6)]
    x = np.zeros((radius.size, 3))
    x[:n_carrier] = rng.uniform(0, box, (n_carrier, 3))
    for k in range(n_carrier, radius.size):
        if rng.uniform() < 0.6:
            host = rng.integers(k)
            u = rng.normal(size=3)
            x[k] = x[host] + u / np.linalg.norm(u) * (radius[host] + radius[k] - 1e-10)
        else:
            x[k] = rng.uniform(0, box, 3)
    return x, radius


@pytest.mark.parametrize(
    "method,seed", [pytest.param("brute", 6, marks=pytest.mark.slow), ("cell", 7)]
)
def test_pair_list_labels_match_scipy_after_a_drift(method, seed):
    """Labels from the DEM pair lists (state_edges) are scipy's components at positions
    that drifted up to skin/2 since the lists were built: the Verlet guarantee that the
    impact observation relies on (touching pairs are always listed)."""
    from types import SimpleNamespace

    from jaxdpi.dem import make_particles
    from jaxdpi.dem.neighbors import allocate_pair_lists

    rng = np.random.default_rng(seed)
    x1, radius = touching_mixture(rng)
    skin = 1e-6
    step = rng.normal(size=x1.shape)
    x0 = (
        x1
        - step
        / np.linalg.norm(step, axis=1, keepdims=True)
        * rng.uniform(0, 0.49, (len(x1), 1))
        * skin
    )
    species = np.r_[np.zeros(3, int), np.ones(len(x1) - 3, int)]
    built = make_particles(x0, radius, species=species)
    lists = allocate_pair_lists(
        built, interactions=((0, 0), (0, 1), (1, 1)), reach=1.0, skin=skin, method=method,
        margin=1.3,
    )  # fmt: skip
    moved = SimpleNamespace(particles=make_particles(x1, radius, species=species), pair_lists=lists)
    i, j, linked = metrics.state_edges(moved)
    lab = np.asarray(metrics.cluster_labels_from_edges(i, j, linked, len(x1)))
    ref = scipy_labels(x1, radius)
    sizes = np.bincount(ref)
    assert sizes.max() > 20 and np.sum(sizes == 1) > 20  # big clusters and singletons
    assert same_partition(lab, ref)
    assert all(lab[k] == np.flatnonzero(lab == lab[k]).min() for k in range(len(x1)))
