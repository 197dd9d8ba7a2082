"""The matplotlib backend for jaxdpi's figure functions.

They only write files, so they select the non-interactive Agg backend (no display
needed) -- unless a backend was chosen already: ``MPLBACKEND`` set (Jupyter kernels set
it to their inline backend) or pyplot imported by the caller. Forcing Agg there would
switch a notebook's inline figures off for the rest of the session.
"""

from __future__ import annotations

import os
import sys


def use_file_backend() -> None:
    """Select Agg unless the caller chose a backend (``MPLBACKEND`` or pyplot imported)."""
    if os.environ.get("MPLBACKEND") or "matplotlib.pyplot" in sys.modules:
        return
    import matplotlib

    matplotlib.use("Agg")
