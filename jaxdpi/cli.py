"""The ``jaxdpi`` command.

Each sub-command lives in its own module and exposes ``add_parser(subparsers)``
returning the parser, with ``func(args) -> int`` set as default; this file only
dispatches.
"""

from __future__ import annotations

import argparse
import importlib
import sys

# sub-command name -> module providing add_parser()
_SUBCOMMANDS = {
    "demo": "jaxdpi.scenarios.demo",
    "microscale": "jaxdpi.scenarios.microscale_cli",
    "gas": "jaxdpi.cfd.cli",
}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="jaxdpi",
        description="Differentiable CFD-DEM simulation of dry powder inhaler dispersion.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for module in _SUBCOMMANDS.values():
        try:
            mod = importlib.import_module(module)
        except ModuleNotFoundError as exc:
            if exc.name == module:  # sub-command not built yet
                continue
            raise
        mod.add_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 0
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt as exc:  # Ctrl-C: one line, the last checkpoint is intact
        from jaxdpi.runner import Interrupted

        if isinstance(exc, Interrupted) and exc.checkpointed is not None:
            hint = "; run the same command with --resume to continue"
        else:
            hint = ""
        text = str(exc) if isinstance(exc, Interrupted) else "interrupted"
        print(f"jaxdpi {args.command}: {text}{hint}", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
