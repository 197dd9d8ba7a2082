"""Moved to :mod:`jaxdpi.runner.progress`; this name stays for old imports."""

from jaxdpi.runner.progress import Progress

__all__ = ["Progress"]
