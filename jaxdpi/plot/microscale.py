"""matplotlib figures (never imported by core modules).

:func:`fig4`: the paper's Fig. 4 layout -- one panel per test type (wall 90, wall 45,
agglomerate 90, agglomerate 45), DF against the normal impact speed, mean +- std over
seeds, one curve per coarsening factor N (filled markers, solid); FPF alongside (open
markers, dashed, same colour).
"""

from __future__ import annotations

from pathlib import Path

from jaxdpi.plot._mpl import use_file_backend

use_file_backend()
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

PANELS = [
    ("wall_90", "a) agglomerate-wall 90°"),
    ("wall_45", "b) agglomerate-wall 45°"),
    ("agglomerate_90", "c) agglomerate-agglomerate 90°"),
    ("agglomerate_45", "d) agglomerate-agglomerate 45°"),
]


def fig4(results: dict, path, show_fpf=True):
    """Write the Fig. 4-style figure of a results dict (:func:`read_results`) to ``path``."""
    points = {k: v for k, v in results.items() if not k.startswith("_")}
    present = [
        (t, title)
        for t, title in PANELS
        if any(v["attrs"].get("test") == t for v in points.values())
    ]
    n = max(len(present), 1)
    cols = 2 if n > 1 else 1
    rows = int(np.ceil(n / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(5.2 * cols, 4.0 * rows), squeeze=False)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    factors = sorted(
        {(int(v["attrs"]["factor"]), str(v["attrs"]["method"])) for v in points.values()}
    )
    for ax, (test, title) in zip(axes.ravel(), present, strict=False):
        for c, (factor, method) in enumerate(factors):
            match = [
                v
                for v in points.values()
                if v["attrs"].get("test") == test
                and int(v["attrs"]["factor"]) == factor
                and v["attrs"]["method"] == method
            ]
            if not match:
                continue
            d = match[0]
            v, df, fpf = d["speed"], np.asarray(d["df"]), np.asarray(d["fpf"])
            col = colours[c % len(colours)]
            tag = f"N = {factor}" + ("" if method == "representative" else f" ({method})")
            ax.errorbar(
                v, df.mean(0), yerr=df.std(0), marker="o", color=col, capsize=3, label=f"DF, {tag}"
            )
            if show_fpf:
                ax.errorbar(
                    v,
                    fpf.mean(0),
                    yerr=fpf.std(0),
                    marker="o",
                    mfc="none",
                    ls="--",
                    color=col,
                    capsize=3,
                    label=f"FPF, {tag}",
                )
        ax.set_title(title)
        ax.set_xlabel("normal impact speed (m/s)")
        ax.set_ylabel("DF, FPF")
        ax.set_xlim(0, 1.05)
        ax.set_ylim(0, 1)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    for ax in axes.ravel()[len(present) :]:
        ax.set_visible(False)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
