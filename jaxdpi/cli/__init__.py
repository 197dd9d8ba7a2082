"""The ``jaxdpi`` command line (``jaxdpi.cli:main``); see :mod:`jaxdpi.cli.main`."""

from jaxdpi.cli.main import SUBCOMMANDS, build_parser, main

__all__ = ["SUBCOMMANDS", "build_parser", "main"]
