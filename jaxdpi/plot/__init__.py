"""matplotlib figures (never imported by the core packages).

* :mod:`~jaxdpi.plot.microscale` -- :func:`fig4`, the paper's Fig. 4 (DF and FPF of
  microscale impacts against the impact speed).
* :mod:`~jaxdpi.plot.inhaler` -- :func:`exit_figure` (Fig. 5f-g, 8a, 11) and
  :func:`comparison_figure` (Fig. 6a) of inhaler runs.
* :mod:`~jaxdpi.plot.pile` -- :func:`fig7`, settled dose piles.
* :mod:`~jaxdpi.plot.sweep` -- :func:`pair_figures` and :func:`collapse_figure`
  (Fig. 14) of parameter sweeps.
* :mod:`~jaxdpi.plot._mpl` -- the backend choice they share (Agg unless the caller chose).

``from jaxdpi import plot; plot.fig4(...)`` works: the names above resolve on first use
(PEP 562), so importing this package, or one of its modules, imports no more of
matplotlib than that module itself does (``jaxdpi.cfd.figures`` only needs ``_mpl``).
"""

from __future__ import annotations

import importlib

_EXPORTS = {
    "PANELS": "microscale",
    "fig4": "microscale",
    "exit_figure": "inhaler",
    "comparison_figure": "inhaler",
    "fig7": "pile",
    "pair_figures": "sweep",
    "collapse_figure": "sweep",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name):
    module = _EXPORTS.get(name)
    if module is None:  # AttributeError also lets ``from jaxdpi.plot import sweep`` import it
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(f"{__name__}.{module}"), name)


def __dir__():
    return sorted(set(globals()) | set(_EXPORTS))
