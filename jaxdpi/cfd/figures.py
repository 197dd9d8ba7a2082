"""Matplotlib figures of the gas (never imported by the core modules)."""

from __future__ import annotations

import numpy as np

from jaxdpi.io.atomic import atomic_write_file


def midplane_speed(params, state, path, title=None, points=None):
    """Velocity magnitude on the y = 0 mid-plane (x–z), style of the paper's Fig. 5.

    Solid cells (χ > ½) are masked. ``points``: optional (M, 3) particle positions [m]
    drawn as green dots (projected onto x–z; the paper's carriers). Written atomically
    to ``path`` (PNG).
    """
    from jaxdpi.plot._mpl import use_file_backend

    use_file_backend()
    import matplotlib.pyplot as plt

    from jaxdpi.cfd._diagnostics import cell_fields

    cfg = params.config
    fields = cell_fields(params, state)
    j = cfg.shape[1] // 2
    speed = np.linalg.norm(fields["velocity"][:, j, :, :], axis=-1)
    speed = np.ma.masked_where(fields["solid"][:, j, :] > 0.5, speed)
    h = cfg.spacing
    x0, _, z0 = cfg.origin
    extent = [1e3 * x0, 1e3 * (x0 + cfg.shape[0] * h), 1e3 * z0, 1e3 * (z0 + cfg.shape[2] * h)]
    fig, ax = plt.subplots(figsize=(9, 3.6))
    im = ax.imshow(speed.T, origin="lower", extent=extent, cmap="jet", aspect="equal")
    fig.colorbar(im, ax=ax, label="|u| [m/s]", shrink=0.8)
    if points is not None and len(points):
        pts = 1e3 * np.asarray(points)
        ax.scatter(pts[:, 0], pts[:, 2], s=2, c="lime", edgecolors="none")
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("z [mm]")
    ax.set_title(title or f"mid-plane velocity magnitude, t = {1e3 * float(state.t):.2f} ms")
    fig.tight_layout()
    try:
        atomic_write_file(path, lambda tmp: fig.savefig(tmp, dpi=120))
    finally:
        plt.close(fig)
