"""Option types for ``argparse`` that refuse bad numbers with a one-line message."""

from __future__ import annotations

import argparse
import math


def _number(kind, test, text):
    def parse(s):
        try:
            v = kind(s)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {kind.__name__}, got {s!r}") from None
        if (kind is float and not math.isfinite(v)) or not test(v):
            raise argparse.ArgumentTypeError(f"must be {text}, got {s}")
        return v

    parse.__name__ = kind.__name__  # argparse names the type in its messages
    return parse


positive_float = _number(float, lambda v: v > 0, "> 0")
nonnegative_float = _number(float, lambda v: v >= 0, ">= 0")
positive_int = _number(int, lambda v: v >= 1, ">= 1")
nonnegative_int = _number(int, lambda v: v >= 0, ">= 0")


def add_config_options(parser, default_out: str, config_help: str = "TOML configuration"):
    """The options every configured command shares: --config, --print-config, --out."""
    parser.add_argument("--config", metavar="FILE.toml", help=config_help)
    parser.add_argument(
        "--print-config",
        action="store_true",
        help="print the full configuration (defaults, or --config resolved) and exit",
    )
    parser.add_argument(
        "--out", metavar="DIR", default=default_out, help="output folder (default: %(default)s)"
    )
