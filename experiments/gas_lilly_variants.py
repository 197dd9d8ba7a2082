"""Round-off-exact variants of the dynamic (Lilly) coefficient evaluation, timed interleaved.

Usage: PYTHONPATH=. python experiments/gas_lilly_variants.py
"""

import time

import jax
import jax.numpy as jnp

from jaxdpi import cfd
from jaxdpi.cfd import _les
from jaxdpi.cfd import _staggered as st

params = cfd.screen_haler(0.2e-3, peak_flow_lpm=70.0)
cfg = params.config
keys = jax.random.split(jax.random.PRNGKey(0), 3)
u = tuple(jax.random.normal(k, cfg.face_shape(d)) for d, k in enumerate(keys))
P = _les._PAIRS


def filt(q, first_barrier=True):
    lead = q.ndim - 3
    for axis in range(3):
        if axis or first_barrier:
            q = jax.lax.optimization_barrier(q)
        ax = lead + axis
        p = st.pad_center(q, ax, st.scalar_sides(cfg, axis), 1)
        n = q.shape[ax]
        q = (
            0.25 * st._take(p, ax, 0, n)
            + 0.5 * st._take(p, ax, 1, n + 1)
            + 0.25 * st._take(p, ax, 2, n + 2)
        )
    return jax.lax.optimization_barrier(q)


def post(s_hat, u_hat, uu_hat, ss_hat, fb=True):
    s_hat_norm = _les._norm(s_hat)
    trace = sum(uu_hat[i] - u_hat[i] ** 2 for i in range(3)) / 3
    lm = mm = 0.0
    for k, (i, j) in enumerate(P):
        weight = 1.0 if i == j else 2.0
        l_ij = uu_hat[k] - u_hat[i] * u_hat[j] - (trace if i == j else 0.0)
        m_ij = 2 * cfg.spacing**2 * (ss_hat[k] - 4 * s_hat_norm * s_hat[k])
        lm = lm + weight * l_ij * m_ij
        mm = mm + weight * m_ij * m_ij
    lm, mm = filt(jnp.stack([lm, mm]), fb)
    ok = mm > 1e-300
    return jnp.minimum(jnp.where(ok, lm / jnp.where(ok, mm, 1.0), 0.0), 1.0)


def groups(u):
    uc = jnp.stack(st.cell_velocity(cfg, u))
    sd = st.center_strain(cfg, u)
    s = jnp.stack([sd[k] for k in P])
    sn = _les._norm(s)
    uu = jnp.stack([uc[i] * uc[j] for i, j in P])
    fs = [filt(g) for g in (s, uc, uu, sn * s)]
    return post(*fs)


def nofirst(u):
    uc = jnp.stack(st.cell_velocity(cfg, u))
    sd = st.center_strain(cfg, u)
    s = jnp.stack([sd[k] for k in P])
    sn = _les._norm(s)
    uu = jnp.stack([uc[i] * uc[j] for i, j in P])
    f = filt(jnp.concatenate([s, uc, uu, sn * s]), False)
    return post(f[:6], f[6:9], f[9:15], f[15:], False)


def matbar(u):
    # materialise s, uc first, then no barrier before first axis pass
    uc = jnp.stack(st.cell_velocity(cfg, u))
    sd = st.center_strain(cfg, u)
    s = jnp.stack([sd[k] for k in P])
    s, uc = jax.lax.optimization_barrier((s, uc))
    sn = _les._norm(s)
    uu = jnp.stack([uc[i] * uc[j] for i, j in P])
    f = filt(jnp.concatenate([s, uc, uu, sn * s]), False)
    return post(f[:6], f[6:9], f[9:15], f[15:], False)


fns = {
    "old": jax.jit(lambda u: _les.lilly_coefficient(cfg, u)[0]),
    "groups": jax.jit(groups),
    "nofirst": jax.jit(nofirst),
    "matbar": jax.jit(matbar),
}
ref = fns["old"](u)
for k, f in fns.items():
    print(k, "maxdiff", float(jnp.max(jnp.abs(f(u) - ref))))
ts = {k: [] for k in fns}
for _r in range(4):
    for k, f in fns.items():
        t0 = time.perf_counter()
        jax.block_until_ready(f(u))
        ts[k].append(time.perf_counter() - t0)
for k, v in ts.items():
    print(k, "min", round(min(v), 3), "med", round(sorted(v)[len(v) // 2], 3))
