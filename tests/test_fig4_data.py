"""The Fig. 4 figure plots the numbers it is given (not just "a file was written").

:func:`jaxdpi.plot.fig4` draws, per test type, DF and FPF mean +- std over the seeds
against the normal speed, one colour per coarsening factor. A hand-made results dict
(no DEM run) is drawn and the figure's lines and error bars read back.
"""

import numpy as np

from jaxdpi.plot import microscale as plot

SPEEDS = np.array([0.25, 0.5, 1.0])


def _point(test, factor, df, fpf):
    return {
        "speed": SPEEDS,
        "df": np.asarray(df),
        "fpf": np.asarray(fpf),
        "attrs": {"test": test, "factor": factor, "method": "representative"},
    }


def test_fig4_draws_the_seed_mean_and_std_of_each_point(tmp_path, monkeypatch):
    rng = np.random.default_rng(3)
    df = {k: rng.uniform(0.2, 0.9, (4, 3)) for k in ("w90", "w45")}
    results = {
        "wall_90_N1_representative": _point("wall_90", 1, df["w90"], 0.5 * df["w90"]),
        "wall_45_N1_representative": _point("wall_45", 1, df["w45"], 0.25 * df["w45"]),
        "_meta": {},  # skipped by fig4
    }
    figures = []
    close = plot.plt.close
    monkeypatch.setattr(plot.plt, "close", lambda fig: figures.append(fig))
    out = plot.fig4(results, tmp_path / "fig4.png")
    assert out.exists()
    (fig,) = figures
    try:
        visible = [ax for ax in fig.axes if ax.get_visible()]
        assert [ax.get_title() for ax in visible] == [
            "a) agglomerate-wall 90°",
            "b) agglomerate-wall 45°",
        ]
        for ax, key, ratio in zip(visible, ("w90", "w45"), (0.5, 0.25), strict=True):
            by_label = {c.get_label(): c for c in ax.containers}
            assert set(by_label) == {"DF, N = 1", "FPF, N = 1"}
            for label, data in (("DF, N = 1", df[key]), ("FPF, N = 1", ratio * df[key])):
                line = by_label[label].lines[0]
                np.testing.assert_allclose(line.get_xdata(), SPEEDS, rtol=0)
                np.testing.assert_allclose(line.get_ydata(), data.mean(0), rtol=1e-12)
                # the error bar segments span mean -+ std over the seeds
                seg = by_label[label].lines[2][0].get_segments()
                lo = np.array([s[:, 1].min() for s in seg])
                hi = np.array([s[:, 1].max() for s in seg])
                np.testing.assert_allclose(hi - lo, 2 * data.std(0), rtol=1e-12)
    finally:
        close(fig)
