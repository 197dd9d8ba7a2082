"""The host side of every long run: one chunk loop, checkpoints, progress.

Core packages (``dem``, ``cfd``, ``coupling``, ``metrics``) never import this package;
scenarios and the CLI do. See :mod:`jaxdpi.runner.loop` for how a new kind of run plugs in.
"""

from jaxdpi.runner.dem import run_dem
from jaxdpi.runner.loop import Interrupted, RunStats, drive
from jaxdpi.runner.progress import Progress
from jaxdpi.runner.resume import Checkpoint

__all__ = ["Checkpoint", "Interrupted", "Progress", "RunStats", "drive", "run_dem"]
