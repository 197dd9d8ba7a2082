"""Figures of parameter sweeps (matplotlib, Agg): DF and FPF against the swept axes,
and the paper's Fig. 14 (DF and FPF against the cohesive acceleration by group)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

_LOG_AXES = {"hamaker", "s_min", "cohesive_acceleration"}
_LABELS = {
    "hamaker": "Hamaker constant A (J)",
    "api_diameter": "API diameter (m)",
    "api_density": "API density (kg/m$^3$)",
    "s_min": "s$_{min}$ (m)",
    "speed": "normal impact speed (m/s)",
    "factor": "coarsening factor N",
    "seed": "seed",
    "label": "group",
    "cohesive_acceleration": "max cohesive force / API mass (m/s$^2$)",
}


def _plt():
    from jaxdpi.plot._mpl import use_file_backend

    use_file_backend()
    import matplotlib.pyplot as plt

    return plt


def _mean_by(points, results, x_axis, line_axis):
    """{line value: (x values, DF mean, DF std, FPF mean, FPF std)} averaging the rest."""
    cells: dict = {}
    for p, r in zip(points, results, strict=True):
        line = p.get(line_axis, "") if line_axis else ""
        cells.setdefault(line, {}).setdefault(p[x_axis], []).append(
            (float(r["df"]), float(r["fpf"]))
        )
    out = {}
    for line, by_x in cells.items():
        xs = sorted(by_x)
        v = [np.asarray(by_x[x]) for x in xs]
        out[line] = (
            np.asarray(xs),
            np.array([a[:, 0].mean() for a in v]),
            np.array([a[:, 0].std() for a in v]),
            np.array([a[:, 1].mean() for a in v]),
            np.array([a[:, 1].std() for a in v]),
        )
    return out


def _panel(axes, series, x_axis, line_axis):
    drawn = 0
    for line, (x, dfm, dfs, fpm, fps) in series.items():
        name = f"{line_axis} = {line:.3g}" if isinstance(line, (int, float)) else f"{line}"
        ok = np.isfinite(dfm) & np.isfinite(fpm)  # NaN: nothing to measure (none left)
        if not ok.any():
            continue
        x, dfm, dfs, fpm, fps = (a[ok] for a in (x, dfm, dfs, fpm, fps))
        drawn += 1
        axes[0].errorbar(x, dfm, yerr=dfs, marker="o", capsize=3, label=name if line_axis else None)
        axes[1].errorbar(x, fpm, yerr=fps, marker="s", capsize=3, label=name if line_axis else None)
    for ax, what in zip(axes, ("DF", "FPF"), strict=True):
        ax.set_xlabel(_LABELS.get(x_axis, x_axis))
        ax.set_ylabel(what)
        ax.set_ylim(-0.02, 1.02)
        if x_axis in _LOG_AXES and drawn:
            ax.set_xscale("log")
        ax.grid(alpha=0.3)
        if not drawn:
            ax.text(
                0.5,
                0.5,
                "no finite values\n(e.g. nothing left the inhaler)",
                ha="center",
                va="center",
                transform=ax.transAxes,
            )
    if line_axis and drawn:
        axes[0].legend(fontsize=7)


def pair_figures(data: dict, out_dir) -> list[Path]:
    """One figure per ordered pair (a, b) of swept axes: DF and FPF (mean +- std over
    the other axes) against a, one line per value of b; one figure per axis if only one
    is swept. ``data`` is :func:`jaxdpi.io.sweep_results.read_sweep`'s. Returns paths."""
    plt = _plt()
    out_dir = Path(out_dir)
    points, results = data["points"], data["results"]
    if not points:
        return []
    swept = [a for a in data["swept"] if a != "seed"]
    if any("label" in p for p in points):
        swept = ["label"] + [a for a in swept if a not in ("api_diameter", "api_density", "s_min")]
    pairs = [(a, b) for a in swept for b in swept if a != b and a != "label"]
    if not pairs:
        pairs = [(a, None) for a in swept if a != "label"] or [("hamaker", None)]
    paths = []
    for a, b in pairs:
        fig, axes = plt.subplots(1, 2, figsize=(9, 3.6))
        _panel(axes, _mean_by(points, results, a, b), a, b)
        fig.suptitle(f"{data['attrs'].get('problem', '')} sweep: DF and FPF against {a}")
        fig.tight_layout()
        path = out_dir / (f"sweep_{a}_by_{b}.png" if b else f"sweep_{a}.png")
        fig.savefig(path, dpi=120)
        plt.close(fig)
        paths.append(path)
    return paths


def collapse_figure(groups: dict, path, title="", quality=None) -> Path:
    """The paper's Fig. 14: FPF (a) and DF (b) against the cohesive acceleration.

    Args:
        groups: {group label: (abscissa (P,), df (P,), df_std, fpf (P,), fpf_std)}.
        quality: optional {'DF': collapse_quality dict, 'FPF': ...} printed in the panels.
    """
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for label, (x, dfm, dfs, fpm, fps) in groups.items():
        axes[0].errorbar(x, fpm, yerr=fps, marker="o", capsize=3, label=label)
        axes[1].errorbar(x, dfm, yerr=dfs, marker="o", capsize=3, label=label)
    for ax, what in zip(axes, ("FPF", "DF"), strict=True):
        ax.set_xscale("log")
        ax.set_xlabel(_LABELS["cohesive_acceleration"])
        ax.set_ylabel(what)
        ax.set_ylim(-0.02, 1.02)
        ax.grid(alpha=0.3)
        if quality and what in quality:
            q = quality[what]
            ax.text(
                0.03,
                0.04,
                f"scatter about one curve {q['scatter']:.3f}\n"
                f"spread between groups at equal A {q['spread_at_equal_A']:.3f}",
                transform=ax.transAxes,
                fontsize=8,
            )
    axes[0].legend(fontsize=7)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return Path(path)
