"""Compare the real-stiffness run at dt = 2 ns (dt_control) with the main 3.26 ns one."""

import json

import numpy as np

a = json.load(open("experiments/results/softening/results.json"))["points"]["N1_E1e+09_gu"]
b = json.load(open("experiments/results/softening/dt_control/results.json"))["points"][
    "N1_E1e+09_gu"
]
lines = [
    "Real stiffness, N = 1, wall 90 deg, same 10 configurations: dt = 2 ns (former default) "
    "against dt = 3.26 ns (advisor, the reference of table.md). z = difference / combined "
    "standard error; z_pair = mean per-seed difference / its standard error.",
    "",
    "| v (m/s) | field | dt 3.26 ns | dt 2 ns | z | z_pair |",
    "|---|---|---|---|---|---|",
]
for v in (0.5, 1.0):
    for f in ("df", "fpf", "rebound"):
        x = np.array([a["runs"][f"{s}:{v:g}"][f] for s in range(10)])
        y = np.array([b["runs"][f"{s}:{v:g}"][f] for s in range(10)])
        z = (y.mean() - x.mean()) / np.sqrt(x.var(ddof=1) / 10 + y.var(ddof=1) / 10)
        d = y - x
        zp = d.mean() / (d.std(ddof=1) / np.sqrt(10)) if d.std() > 0 else 0.0
        lines.append(
            f"| {v:g} | {f} | {x.mean():.3f} ± {x.std(ddof=1):.3f} | "
            f"{y.mean():.3f} ± {y.std(ddof=1):.3f} | {z:+.2f} | {zp:+.2f} |"
        )
text = "\n".join(lines) + "\n"
open("experiments/results/softening/dt_control/compare.md", "w").write(text)
print(text)
