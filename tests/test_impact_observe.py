"""The impact loop's pair-list observation gives exactly what the dense N x N one gave.

``dense_observe_fn`` below is the former observation (dense adjacency for the clusters,
N x N gaps and receding test for the escape rule), kept here only as the reference.
Whole impact runs are driven by the new observation while the dense one is evaluated on
the same states at every stopping-rule check: every output (DF, FPF, size fractions,
cluster count, apart-or-bound, escaped) must be equal, so the runs (and their settled
steps) are those the dense version gave (slow: ~100 s each, mostly compilation). The
quick tests compare the two on post-impact-like states built directly, and the escape
test against a numpy transcription of the rule. The agglomerates are unformed (API at their
random insertion places, as in test_microscale_resume.py): formation is not tested.
"""

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxdpi import materials as mat
from jaxdpi import metrics
from jaxdpi.dem import DEMParams
from jaxdpi.dem.integrate import DEMState
from jaxdpi.dem.neighbors import allocate_pair_lists, grow_until_fits
from jaxdpi.scenarios import _batch
from jaxdpi.scenarios import _impact_observe as obs
from jaxdpi.scenarios import _impact_run as impact_run
from jaxdpi.scenarios import agglomerate as ag
from jaxdpi.scenarios import impact as im

# long enough after contact (2 us) for released API to escape (from ~50 us at 1 m/s)
RUN = dict(check_every=5e-6, min_after_contact=60e-6, settle_checks=2, max_time=80e-6)
PARAMS = DEMParams.create(hamaker=1e-20)


def dense_observe_fn(spec, imp):
    """The former dense observation (reference only): jit(vmap) over batched states."""
    n_body = 1 if imp.target == "wall" else 2
    one_body = ag.agglomerate_particles(spec, np.zeros((spec.n_sim, 3)))
    radius = jnp.tile(one_body.radius, n_body)
    species = jnp.tile(one_body.species, n_body)
    primaries = jnp.asarray(np.tile(spec.primaries(), n_body))
    carriers = im.carrier_indices(spec, imp)
    is_api = species == mat.API

    def one(state):
        x, v, active = state.particles.x, state.particles.v, state.particles.active
        labels = metrics.cluster_labels(x, radius, active, imp.link_gap)
        d = metrics.dispersion_from_labels(labels, radius, species, primaries, None, imp.cutoff)
        if imp.target == "wall":
            c = carriers[0]
            apart = (x[c, 2] - radius[c] > imp.link_gap) & (v[c, 2] > 0)
        else:
            a, b = carriers
            apart = (d.labels[a] == d.labels[b]) | (jnp.dot(x[b] - x[a], v[b] - v[a]) > 0)
        gaps = metrics.pair_gaps(x, radius)
        dx = x[:, None, :] - x[None, :, :]
        recede = jnp.sum(dx * (v[:, None, :] - v[None, :, :]), axis=-1) > 0
        others = active[None, :] & ~jnp.eye(x.shape[0], dtype=bool)
        far = jnp.all(~others | ((gaps > imp.escape_gap) & recede), axis=1)
        lone = metrics.cluster_sizes(d.labels, species) == 1
        escaped = active & is_api & d.detached & lone & far
        if imp.target == "wall":
            escaped = escaped & (v[:, 2] > 0)
        n_clusters = jnp.sum(d.labels == jnp.arange(x.shape[0]))
        return d.df, d.fpf, d.size_fraction, n_clusters, apart, escaped

    return jax.jit(jax.vmap(one))


def unformed(spec, seed):
    rng = np.random.default_rng(seed)
    return ag.insert_api(rng, spec.n_sim, spec.carrier_radius, spec.sim_api_radius, (2e-9, 20e-9))


def checked_run(monkeypatch, spec, imp, speeds, api_b=None):
    """run_impacts with every observation compared with the dense one; returns the
    result and the number of API escaped at each check."""
    real = im._observe_fn
    escaped = []

    def observe_fn(spec_, imp_):
        new, old = real(spec_, imp_), dense_observe_fn(spec_, imp_)

        def observe(states):
            out = new(states)
            if isinstance(states.step, jax.core.Tracer):  # shape inference (eval_shape)
                return out
            for name, a, b in zip(("df", "fpf", "sizes", "ncl", "apart", "esc"), out, old(states)):
                np.testing.assert_array_equal(np.asarray(a), np.asarray(b), err_msg=name)
            escaped.append(int(np.sum(np.asarray(out[5]))))
            return out

        return observe

    monkeypatch.setattr(impact_run, "_observe_fn", observe_fn)  # where the loop looks it up
    a = unformed(spec, 0)[None]
    r = im.run_impacts(spec, imp, a, speeds, PARAMS, api_b=api_b)
    return r, escaped


def on_carrier(spec, seed):
    """(n_sim, 3) API positions touching the carrier (1 A overlap), random directions."""
    u = unformed(spec, seed)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    return u * (spec.carrier_radius + spec.sim_api_radius - 1e-10)


def fragmented(spec, imp, seed, speed=1.0):
    """An impact member as after the impact: a third of the API pushed out radially by
    0-15 um (every fourth of those touching the one before it), flying outwards (a few
    inwards) from their carrier, which moves with the API left on it (two bodies apart)."""
    rng = np.random.default_rng(seed)
    api = [on_carrier(spec, seed), on_carrier(spec, seed + im.PAIR_SEED_OFFSET)]
    if imp.target == "wall":
        p = im.wall_impact_particles(spec, imp, api[0], speed)
    else:
        p = im.pair_impact_particles(spec, imp, api[0], api[1], speed)
    x, v = np.array(p.x), np.array(p.v)
    for side, c in zip((-1.0, 1.0), im.carrier_indices(spec, imp)):
        rows = np.arange(c + 1, c + 1 + spec.n_sim)
        out = rows[rng.uniform(size=rows.size) < 0.35]
        u = x[out] - x[c]
        u /= np.linalg.norm(u, axis=1, keepdims=True)
        x[out] += u * rng.uniform(0.0, 15e-6, (out.size, 1))
        for k in range(1, out.size, 4):  # a touching pair: k sits on k - 1
            x[out[k]] = x[out[k - 1]] + u[k - 1] * (2 * spec.sim_api_radius - 1e-10)
        # the bodies recede from each other (pair), slowly, along x
        v[c : c + 1 + spec.n_sim] = 0.1 * rng.normal(size=3) + (0.3 * side, 0.0, 0.0)
        v[out] += u * rng.uniform(-0.3, 1.0, (out.size, 1))
    return eqx.tree_at(lambda q: (q.x, q.v), p, (jnp.asarray(x), jnp.asarray(v)))


def listed_states(members, skin):
    """Batched DEMState of ``members`` with the impact runs' pair lists, freshly built
    (no forces: the observation reads particles and pair lists only)."""
    b, n = len(members), members[0].x.shape[0]
    lists = allocate_pair_lists(
        members[0], interactions=((0, 0), (0, 1), (1, 1)), reach=1.0, skin=skin,
        method="auto", margin=1.3,
    )  # fmt: skip
    stacked = _batch.stack(members)
    lists = tuple(
        grow_until_fits(
            jax.tree_util.tree_map(lambda a: jnp.stack([a] * b), pl), stacked, 1.3, True
        )
        for pl in lists
    )
    zeros = jnp.zeros((b, n, 3))
    return DEMState(
        stacked, zeros, zeros, lists, (), stacked.x, zeros, jnp.zeros(b, jnp.int64),
        jnp.zeros(b), jnp.zeros(b, bool),
    )  # fmt: skip


@pytest.mark.parametrize(
    "spec,target",
    [
        pytest.param(ag.AgglomerateSpec(factor=13), "wall", marks=pytest.mark.slow),
        pytest.param(
            ag.AgglomerateSpec(factor=13, method="parcel"), "wall", marks=pytest.mark.slow
        ),
        (ag.AgglomerateSpec(factor=13), "agglomerate"),
        (ag.AgglomerateSpec(), "wall"),  # N = 1: 130 API
    ],
    ids=["wall-representative", "wall-parcel", "pair", "wall-N1"],
)
def test_fragmented_states_observe_as_the_dense_version(spec, target):
    imp = im.ImpactSpec(target=target, escape_gap=2e-6)
    members = [fragmented(spec, imp, seed) for seed in range(3)]
    states = listed_states(members, imp.skin)
    new, old = obs._observe_fn(spec, imp)(states), dense_observe_fn(spec, imp)(states)
    for name, a, b in zip(("df", "fpf", "sizes", "ncl", "apart", "esc"), new, old):
        np.testing.assert_array_equal(np.asarray(a), np.asarray(b), err_msg=name)
    df, escaped = np.asarray(new[0]), np.asarray(new[5])
    assert np.all((df > 0) & (df < 1)) and escaped.sum() > 0  # a non-trivial case


@pytest.mark.slow
@pytest.mark.parametrize(
    "spec",
    [ag.AgglomerateSpec(factor=13), ag.AgglomerateSpec(factor=13, method="parcel")],
    ids=["representative", "parcel"],
)
def test_wall_impacts_observe_as_the_dense_version(monkeypatch, spec):
    r, escaped = checked_run(monkeypatch, spec, im.ImpactSpec(**RUN), [0.3, 1.0])
    assert len(escaped) >= 4 and sum(escaped) > 0  # the escape rule was exercised
    assert np.all(r.df[r.speed == 1.0] > 0)


@pytest.mark.slow
def test_pair_impact_observes_as_the_dense_version(monkeypatch):
    spec = ag.AgglomerateSpec(factor=26)
    imp = im.ImpactSpec(target="agglomerate", angle_deg=45, **RUN)
    b = unformed(spec, im.PAIR_SEED_OFFSET)[None]
    r, escaped = checked_run(monkeypatch, spec, imp, [1.0], api_b=b)
    assert len(escaped) >= 4 and r.df[0] > 0


@pytest.mark.slow
def test_unit_weight_wall_impact_observes_as_the_dense_version(monkeypatch):
    spec = ag.AgglomerateSpec()  # N = 1: 130 API
    r, escaped = checked_run(monkeypatch, spec, im.ImpactSpec(**RUN), [1.0])
    # measured: no API escapes by 80 us here (with 130 API one approaching fragment is
    # enough to block it); the fragmented-state test covers the escape rule at N = 1
    assert len(escaped) >= 4 and r.df[0] > 0


def dense_far(x, v, radius, active, candidates, gap_min):
    d = np.linalg.norm(x[:, None] - x[None], axis=-1) - radius[:, None] - radius[None]
    recede = np.einsum("ijk,ijk->ij", x[:, None] - x[None], v[:, None] - v[None]) > 0
    others = active[None, :] & ~np.eye(len(x), dtype=bool)
    return candidates & np.all(~others | ((d > gap_min) & recede), axis=1)


@pytest.mark.parametrize("n,block", [(150, 32), (37, 8), (5, 32)])
def test_far_and_receding_is_the_dense_rule(n, block):
    rng = np.random.default_rng(n)
    x = rng.uniform(0, 60e-6, (n, 3))
    v = x / 60e-6 - 0.5 + 0.3 * rng.normal(size=(n, 3))  # mostly expanding: some recede
    radius = rng.uniform(0.5e-6, 2e-6, n)
    active = rng.uniform(size=n) < 0.8
    candidates = active & (rng.uniform(size=n) < 0.7)
    gap = 3e-6
    ref = dense_far(x, v, radius, active, candidates, gap)
    out = obs.far_and_receding(
        jnp.asarray(x), jnp.asarray(v), jnp.asarray(radius), jnp.asarray(active),
        jnp.asarray(candidates), gap, block=block,
    )  # fmt: skip
    np.testing.assert_array_equal(np.asarray(out), ref)
    if n > 10:
        assert 0 < ref.sum() < candidates.sum()  # both outcomes occur
