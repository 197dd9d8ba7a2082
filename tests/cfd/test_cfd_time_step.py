"""The time-step advisor: combined stability condition of the configured scheme.

``safe_time_step`` must be safe: a run at 0.95 × the advised Δt does not
amplify a perturbation, and 1.2 × is refused by ``check_time_step`` (and,
where the linear theory predicts a visible growth rate, diverges when forced
through). Cases: a viscous-limited one (cell Reynolds number ≪ 1) and an
advection-limited one (uniform flow along the lattice diagonal, where
Σ_d |u_d| = √3 |u| is largest), for both advection and both time schemes.
"""

import itertools

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxdpi import cfd
from jaxdpi.cfd import _stability

H = 1.0
N_STEPS = 300
# (name, uniform velocity components [m/s], ν [m²/s])
CASES = {
    "viscous": (np.array([0.1, 0.05, 0.02]), 1.0),
    "advective": (np.array([1.0, 1.0, 1.0]), 0.02),
}
SCHEMES = [("van_leer", "euler"), ("van_leer", "ab2"), ("central", "euler"), ("central", "ab2")]


def test_closed_forms_match_the_von_neumann_scan():
    a = np.array([0.7, 0.4, 0.2])
    for nu in (0.0, 0.01, 1.0):
        # Euler + van Leer along a grid axis: exactly the upwind bound ΣC + 6D = 1
        dt = cfd.safe_time_step(H, a[0], nu)
        assert np.isclose(a[0] * dt + 6 * nu * dt, 1.0, rtol=1e-4)
        # oblique: below it (smooth branch), stable at the answer, not 1 % above
        dt = cfd.safe_time_step(H, a, nu)
        assert a.sum() * dt + 6 * nu * dt <= 1.0
        assert _stability.growth(dt, H, a, nu) <= 1 + 1e-9
        assert _stability.growth(1.01 * dt, H, a, nu) > 1 + 1e-9
    for nu in (0.01, 1.0):
        dt = cfd.safe_time_step(H, a, nu, advection="central")
        assert np.isclose(dt, min(1 / (6 * nu), 2 * nu / (a @ a)))
        # the scan (not used by the closed form) agrees at both sides (along
        # an axis, where the scan's θ grid holds the growing long waves)
        assert _stability.growth(dt, H, a, nu, "central") <= 1 + 1e-12
        dt1 = cfd.safe_time_step(H, a[0], nu, advection="central")
        assert _stability.growth(dt1, H, a[0], nu, "central") <= 1 + 1e-12
        assert _stability.growth(1.05 * dt1, H, a[0], nu, "central") > 1 + 1e-9
    # AB2: the pure diffusion limit is half Euler's (real interval [−1, 0])
    assert np.isclose(cfd.safe_time_step(H, 0.0, 1.0, time_scheme="ab2"), 1 / 12, rtol=2e-4)
    # sub-grid viscosity: worst of ν and ν + ν_t (central: the smaller ν binds)
    dt_c = cfd.safe_time_step(H, a, 0.01, 0.5, advection="central")
    assert np.isclose(dt_c, 2 * 0.01 / (a @ a))
    assert np.isclose(cfd.safe_time_step(H, a[0], 0.01, 0.5), 1 / (a[0] + 6 * 0.51), rtol=1e-4)


def _perturbation_growth(advection, time_scheme, factors):
    """E'(N)/E'(1) of a random perturbation on a uniform flow, per (factor, case).

    All runs share one configuration, so they go through one compiled vmap.
    """
    shape = (8, 8, 8)
    key = jax.random.PRNGKey(0)
    params, states, safe, means = [], [], {}, []
    for f, (k, (name, (a, nu))) in itertools.product(factors, enumerate(CASES.items())):
        dt_safe = cfd.safe_time_step(H, a, nu, advection=advection, time_scheme=time_scheme)
        p = cfd.periodic_box(
            shape,
            H,
            nu=nu,
            dt=f * dt_safe,
            model="none",
            advection=advection,
            time_scheme=time_scheme,
        )
        noise = jax.random.normal(jax.random.fold_in(key, k), (3, *shape))
        u = tuple(a[d] * (1 + 1e-4 * noise[d]) for d in range(3))
        params.append(p)
        states.append(cfd.init_state(p, u))
        means.append(jnp.asarray(a))
        safe[name] = dt_safe
    stack = lambda xs: jax.tree.map(lambda *v: jnp.stack(v), *xs)  # noqa: E731

    def energy(u, mean):
        return sum(((c - m) ** 2).sum() for c, m in zip(u, mean, strict=True))

    def run(p, s, mean):
        s = cfd.step(p, s, cfd.no_forcing(p, s))
        e1 = energy(s.u, mean)
        s = cfd.advance(p, s, N_STEPS - 1)
        return energy(s.u, mean) / e1

    run_all = eqx.filter_jit(eqx.filter_vmap(run))
    ratio = np.asarray(run_all(stack(params), stack(states), jnp.stack(means)))
    keys = list(itertools.product(factors, CASES))
    return dict(zip(keys, ratio, strict=True)), safe


@pytest.mark.parametrize(("advection", "time_scheme"), SCHEMES)
def test_095_of_advised_step_does_not_grow_and_12_is_refused_or_diverges(advection, time_scheme):
    ratio, safe = _perturbation_growth(advection, time_scheme, (0.95, 1.2))
    for name, (a, nu) in CASES.items():
        assert ratio[0.95, name] <= 1.0 + 1e-6, (name, ratio[0.95, name])
        kw = {"advection": advection, "time_scheme": time_scheme}
        cfd.check_time_step(0.95 * safe[name], H, a, nu, **kw)
        with pytest.raises(ValueError, match="use dt <= "):
            cfd.check_time_step(1.2 * safe[name], H, a, nu, **kw)
        g = _stability.growth(1.2 * safe[name], H, a, nu, advection, time_scheme)
        if g > 1.02:  # visible within N_STEPS: the forced run must blow up
            assert not ratio[1.2, name] < 1e3, (name, g, ratio[1.2, name])
