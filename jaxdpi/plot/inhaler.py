"""Figures of an inhaler run (matplotlib; never imported by the core).

* :func:`exit_figure` — the paper's Fig. 5f–g (exit-time profiles of carriers and API),
  Fig. 8a (cluster sizes of the released API that left), Fig. 11 (cumulative DF against
  axial distance from the pile) and DF/FPF of what left over time, in one 2 × 2 figure.
* :func:`comparison_figure` — Fig. 6a-style bars of FPF and DF for several runs
  (methods, N); runs with the same label (seeds) pooled by :func:`grouped_runs`.

Files are written to a temporary name and renamed.
"""

from __future__ import annotations

import numpy as np

from jaxdpi.io.atomic import atomic_write_file


def _save(fig, path):
    atomic_write_file(path, lambda tmp: fig.savefig(tmp, dpi=120))


def _plt():
    from jaxdpi.plot._mpl import use_file_backend

    use_file_backend()
    import matplotlib.pyplot as plt

    return plt


def exit_figure(results: dict, path, pile_x: float, title: str = ""):
    """2 × 2 summary figure from :func:`jaxdpi.io.inhaler_results.read_results` data."""
    plt = _plt()
    part, ex, ts = results["particles"], results["exits"], results["timeseries"]
    api = part["species"] == 1
    w = part["primaries"]
    t_exit = ex["exit_time"]
    out = np.isfinite(t_exit)
    t_end = float(ts["time"][-1]) if len(ts["time"]) else 1.0
    bins = np.linspace(0.0, t_end, 41)
    fig, axes = plt.subplots(2, 2, figsize=(10, 7))
    ax = axes[0, 0]
    for name, sel, colour in (("carriers", ~api, "tab:green"), ("API", api, "tab:red")):
        h, _ = np.histogram(t_exit[sel & out], bins=bins, weights=w[sel & out])
        frac = h / max(w[sel].sum(), 1e-300)
        ax.step(1e3 * bins[:-1], frac, where="post", color=colour, label=name)
    ax.set_xlabel("exit time [ms]")
    ax.set_ylabel("fraction of dose per bin")
    ax.set_title("exit-time profiles (Fig. 5f-g)")
    ax.legend()
    ax = axes[0, 1]
    sel = api & out & ex["exit_detached"].astype(bool)
    k = np.clip(ex["exit_members"][sel], 1, 16)
    hist = np.bincount(k - 1, weights=w[sel], minlength=16)
    total = w[sel].sum()
    ax.bar(np.arange(1, 17), hist / total if total > 0 else hist, color="tab:red")
    ax.set_xlabel("simulated API in released cluster (16: 16 or more)")
    ax.set_ylabel("fraction of released API that left")
    ax.set_title("released cluster sizes (Fig. 8a)")
    ax = axes[1, 0]
    dist = pile_x - ex["detach_x"]
    d_grid = np.linspace(0.0, pile_x + 5e-3, 100)
    dose = w[api].sum()
    cum = [w[api & np.isfinite(dist) & (dist <= d)].sum() / dose for d in d_grid]
    ax.plot(1e3 * d_grid, cum, color="tab:blue")
    ax.axvline(1e3 * pile_x, color="grey", ls=":", label="outlet plane")
    ax.set_xlabel("axial distance from the pile [mm]")
    ax.set_ylabel("cumulative DF (fraction of dose)")
    ax.set_title("where API detaches (Fig. 11)")
    ax.legend()
    ax = axes[1, 1]
    tt = 1e3 * ts["time"]
    for key, style in (("df_exit", "-"), ("fpf_exit", "--"), ("df_inside", ":")):
        ax.plot(tt, ts[key], style, label=key)
    ax.plot(tt, ts["api_exited"], "-", color="k", alpha=0.5, label="API exited")
    ax.set_xlabel("time [ms]")
    ax.set_ylabel("fraction")
    ax.set_ylim(0, 1.05)
    ax.set_title("DF and FPF of what left, over time")
    ax.legend(fontsize=8)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    _save(fig, path)
    plt.close(fig)


def grouped_runs(labels, summaries, keys=("fpf_exit", "df_exit")) -> dict:
    """Runs with the same label (e.g. seeds of one method and N) pooled.

    Args:
      labels: one label per run. summaries: one ``summary.json`` dict per run.
    Returns:
      ``{label: {"n": runs, key: mean, key + "_std": sample std (ddof 1; NaN for one run),
      key + "_values": [...]}}`` in the order labels first appear. A run whose value is
      None or NaN (nothing left the device) is left out of that key's statistics.
    """
    out = {}
    for label, summ in zip(labels, summaries, strict=True):
        g = out.setdefault(label, {"n": 0, **{k + "_values": [] for k in keys}})
        g["n"] += 1
        for k in keys:
            v = summ.get(k)
            if v is not None and np.isfinite(v):
                g[k + "_values"].append(float(v))
    for g in out.values():
        for k in keys:
            vals = np.asarray(g[k + "_values"], float)
            g[k] = float(vals.mean()) if vals.size else float("nan")
            g[k + "_std"] = float(vals.std(ddof=1)) if vals.size > 1 else float("nan")
    return out


def comparison_figure(labels, summaries, path, title="FPF and DF of what left (Fig. 6a)"):
    """Grouped bars of ``fpf_exit`` and ``df_exit`` for several runs.

    Runs with the same label (seeds) make one bar: their mean, with the sample standard
    deviation as an error bar and the run count under the label."""
    plt = _plt()
    groups = grouped_runs(labels, summaries)
    names = [f"{k}\n({g['n']} runs)" if g["n"] > 1 else k for k, g in groups.items()]
    x = np.arange(len(groups))
    g = list(groups.values())

    fig, ax = plt.subplots(figsize=(max(5, 1.2 * len(groups) + 2), 4))
    for shift, key, name in ((-0.2, "fpf_exit", "FPF"), (0.2, "df_exit", "DF")):
        mean = np.array([v[key] for v in g])
        ax.bar(x + shift, mean, 0.4, label=name)
        # error bars only where there is a scatter (a single run has none, not zero)
        std = np.array([v[key + "_std"] for v in g])
        ok = np.isfinite(std)
        if ok.any():
            ax.errorbar(x[ok] + shift, mean[ok], yerr=std[ok], fmt="none", capsize=3, ecolor="k")
    ax.set_xticks(x, names, rotation=20)
    ax.set_ylabel("fraction of API that left")
    ax.set_ylim(0, 1.15)  # room above the bars for the legend (fractions stop at 1)
    ax.set_yticks(np.linspace(0, 1, 6))
    ax.set_title(title)
    ax.legend(loc="upper center", ncol=2, frameon=False)
    fig.tight_layout()
    _save(fig, path)
    plt.close(fig)
