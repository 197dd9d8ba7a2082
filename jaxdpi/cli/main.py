"""The ``jaxdpi`` command: one parser, one error policy, for every sub-command.

Adding a sub-command is one module ``jaxdpi/cli/<name>.py`` with

* ``add_parser(subparsers) -> argparse.ArgumentParser``: ``subparsers.add_parser(name,
  help=..., description=...)`` plus its options (types from :mod:`jaxdpi.cli.args`
  reject bad numbers with a one-line message), and
* ``main(args) -> int``: the run. It raises ``ValueError`` (``ConfigError``,
  ``CheckpointError``...) for user mistakes and lets ``KeyboardInterrupt`` /
  :class:`jaxdpi.runner.Interrupted` through; this module prints them in one line
  and exits 2 or 130,

and its name in :data:`SUBCOMMANDS` (``inhaler`` is listed already: the module is
picked up as soon as it exists). The CLI modules parse, check and report; the physics
lives in ``scenarios``/``dem``/``cfd``/``coupling`` and the loop in ``runner``.

Exit status: 0 done, 2 user mistake (bad option, config or checkpoint; also bare
``jaxdpi``), 130 interrupted (Ctrl-C). ``JAXDPI_DEBUG=1`` shows tracebacks instead.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

# sub-command name -> module providing add_parser() and main(); missing modules are skipped
SUBCOMMANDS = {
    "demo": "jaxdpi.cli.demo",
    "microscale": "jaxdpi.cli.microscale",
    "gas": "jaxdpi.cli.gas",
    "inhaler": "jaxdpi.cli.inhaler",
    "sweep": "jaxdpi.cli.sweep",
    "fit": "jaxdpi.cli.fit",
}


class Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line (and exit status 2)."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    from jaxdpi import __version__

    parser = Parser(
        prog="jaxdpi",
        description="Differentiable CFD-DEM simulation of dry powder inhaler dispersion.",
        epilog="Run `jaxdpi COMMAND --help` for a command's options.",
    )
    parser.add_argument("--version", action="version", version=f"jaxdpi {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, module in SUBCOMMANDS.items():
        try:
            mod = importlib.import_module(module)
        except ModuleNotFoundError as exc:
            if exc.name == module:  # sub-command not built yet
                continue
            raise
        p = mod.add_parser(sub)
        p.set_defaults(_main=mod.main)
        if p.prog.split()[-1] != name:
            raise RuntimeError(f"{module}.add_parser registered {p.prog!r}, not {name!r}")
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    argv = sys.argv[1:] if argv is None else list(argv)
    if not argv:
        parser.print_help(sys.stderr)
        return 2
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help(sys.stderr)
        return 2
    debug = os.environ.get("JAXDPI_DEBUG", "") not in ("", "0")
    try:
        return int(args._main(args) or 0)
    except KeyboardInterrupt as exc:  # Ctrl-C: one line, the last checkpoint is intact
        from jaxdpi.runner import Interrupted

        if debug:
            raise
        if isinstance(exc, Interrupted):
            hint = ""
            if exc.checkpointed is not None and hasattr(args, "resume"):
                hint = "; run the same command with --resume to continue"
            elif exc.checkpointed is not None and getattr(args, "_rerun_resumes", False):
                hint = "; run the same command to continue"
            text = f"{exc.detail}{hint}"
        else:
            text = "interrupted"
        print(f"jaxdpi {args.command}: {text}", file=sys.stderr)
        return 130
    except (ValueError, OSError) as exc:  # user mistakes: bad values, configs, folders
        if debug:
            raise
        message = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        print(f"jaxdpi {args.command}: error: {message}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
