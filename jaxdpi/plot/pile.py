"""Fig. 7-style pictures of settled dose piles (matplotlib; never imported by core code).

:func:`fig7`: one column per pile (e.g. representative N = 100, 400, parcel N = 100,
400), a side view (x-z) above a top view (x-y); carriers and API in two colours, every
sphere drawn as a circle of its true radius in data units (so sizes are to scale).
"""

from __future__ import annotations

from pathlib import Path

from jaxdpi.plot._mpl import use_file_backend

use_file_backend()
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.collections import PatchCollection  # noqa: E402
from matplotlib.patches import Circle  # noqa: E402

CARRIER_COLOUR = "tab:green"
API_COLOUR = "tab:red"


def _circles(ax, u, v, r, colour, order=None):
    idx = np.arange(len(u)) if order is None else order
    patches = [Circle((u[k], v[k]), r[k]) for k in idx]
    ax.add_collection(PatchCollection(patches, facecolor=colour, edgecolor="none", alpha=0.85))


def _view(ax, x, r, species, axes, depth):
    """Draw spheres projected on ``axes`` (pair of column indices), far ones first."""
    order = np.argsort(x[:, depth])  # painter's order: nearer spheres on top
    for sp, colour in ((0, CARRIER_COLOUR), (1, API_COLOUR)):
        sel = order[species[order] == sp]
        _circles(ax, x[:, axes[0]] * 1e3, x[:, axes[1]] * 1e3, r * 1e3, colour, sel)
    ax.set_aspect("equal")
    ax.autoscale_view()


def fig7(piles: dict, path, titles=None):
    """Write side and top views of settled piles to ``path``.

    Args:
        piles: mapping label -> :class:`jaxdpi.scenarios.pile.Pile` (or any object with
            ``.particles`` holding x (N,3) m, radius (N,) m, species (N,)).
        path: output image (png, pdf...).
        titles: optional mapping label -> panel title (default the label).

    Returns:
        the Path written.
    """
    labels = list(piles)
    if not labels:
        raise ValueError("piles must hold at least one pile")
    n = len(labels)
    fig, axes = plt.subplots(2, n, figsize=(3.6 * n, 6.4), squeeze=False)
    for c, label in enumerate(labels):
        p = piles[label].particles
        x = np.asarray(p.x)
        r = np.asarray(p.radius)
        sp = np.asarray(p.species)
        side, top = axes[0, c], axes[1, c]
        _view(side, x, r, sp, (0, 2), depth=1)  # looking along +y
        _view(top, x, r, sp, (0, 1), depth=2)  # looking down -z
        title = (titles or {}).get(label, label)
        side.set_title(f"{title}\n({(sp == 0).sum()} carriers, {(sp == 1).sum()} API)")
        side.set_xlabel("x (mm)")
        side.set_ylabel("z (mm)")
        top.set_xlabel("x (mm)")
        top.set_ylabel("y (mm)")
        side.set_ylim(bottom=0.0)
    handles = [
        Circle((0, 0), 1, color=CARRIER_COLOUR, label="carrier"),
        Circle((0, 0), 1, color=API_COLOUR, label="API"),
    ]
    fig.legend(handles=handles, loc="lower center", ncol=2, frameon=False)
    fig.tight_layout(rect=(0, 0.04, 1, 1))
    path = Path(path)
    fig.savefig(path, dpi=150)
    plt.close(fig)
    return path
