"""Component times of the gas step at 0.2 mm (screen-haler, plateau flow).

Usage: PYTHONPATH=. python experiments/gas_profile_step.py [spacing]
"""

import sys
import time

import equinox as eqx
import jax
import jax.numpy as jnp

from jaxdpi import cfd
from jaxdpi.cfd import _les, _pressure
from jaxdpi.cfd import _momentum as mom
from jaxdpi.cfd import _staggered as st

sp = float(sys.argv[1]) if len(sys.argv) > 1 else 0.2e-3
params = cfd.screen_haler(sp, peak_flow_lpm=70.0)
cfg = params.config
state = cfd.init_state(params)
state = eqx.tree_at(lambda s: s.t, state, jnp.asarray(0.2))
adv = jax.jit(lambda s: cfd.advance(params, s, 4))
state = jax.block_until_ready(adv(state))
u = state.u
fns = {
    "lilly": jax.jit(lambda u: _les.lilly_coefficient(cfg, u)[0]),
    "strain_norm": jax.jit(lambda u: st.strain_norm(st.center_strain(cfg, u))),
    "advection": jax.jit(lambda u: mom.advection(cfg, u, state.eps, params.dt)),
    "viscous": jax.jit(lambda u: mom.viscous(cfg, u, state.eps, params.nu + state.nu_t)),
    "project": jax.jit(lambda u: _pressure.project(cfg, u, state.eps, state.eps, params.dt)),
    "step4": jax.jit(lambda u: cfd.advance(params, eqx.tree_at(lambda s: s.u, state, u), 4).u),
}
for f in fns.values():
    jax.block_until_ready(f(u))
res = {k: [] for k in fns}
for _r in range(3):
    for k, f in fns.items():
        t0 = time.perf_counter()
        jax.block_until_ready(f(u))
        res[k].append(time.perf_counter() - t0)
for k, v in res.items():
    print(f"{k:12s} min {min(v):.4f} s  med {sorted(v)[1]:.4f}")
