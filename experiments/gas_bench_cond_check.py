"""Interleaved timing at 0.2 mm: Smagorinsky, dynamic with the coefficient never
refreshed (cond present, branch not taken), default dynamic (every 4), every step.

Usage: PYTHONPATH=. python experiments/gas_bench_cond_check.py
"""

import dataclasses
import sys

import numpy as np

sys.argv = ["x"]
sys.path.insert(
    0, __import__("os").path.join(__import__("os").path.dirname(__file__), "..", "benchmarks")
)
import bench_gas as b  # noqa: E402

from jaxdpi import cfd  # noqa: E402

params = cfd.screen_haler(0.2e-3, peak_flow_lpm=70.0)
cfg = params.config
runs = {
    "smag": {"model": "smagorinsky"},
    "dyn_never": {"dynamic_every": 10**6},
    "les": {},
    "dyn1": {"dynamic_every": 1},
}
cases = {
    k: b._ours(dataclasses.replace(params, config=dataclasses.replace(cfg, **v)), 4)
    for k, v in runs.items()
}
s = b._interleaved(cases, 5)
for k, v in s.items():
    v = np.asarray(v) / 4
    print(f"{k:10s} min {v.min():.3f} med {np.median(v):.3f} s/step  all {np.round(v, 3)}")
