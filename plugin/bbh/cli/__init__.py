"""The `bbh` command: one subcommand per module in this package (each has register())."""
from __future__ import annotations

import argparse
import importlib
import sys

from . import errors as _errors
from .errors import DEBUG_ENV, debug_enabled

# Subcommand modules, in the order --help lists them.
SUBCOMMANDS = ["bench", "render", "diff", "report", "stability"]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="bbh",
        description="mitsuba-bbh: a bounding-box-hierarchy ray tracer for Mitsuba 3, "
                    "benchmarked and diffed against Mitsuba (Embree) and embreex.")
    debug_help = f"print the full traceback of an error (also: {DEBUG_ENV}=1)"
    parser.add_argument("--debug", action="store_true", help=debug_help)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name in SUBCOMMANDS:
        importlib.import_module(f"{__name__}.{name}").register(sub)
    for p in sub.choices.values():  # `bbh render --debug ...` as well as `bbh --debug render ...`
        p.add_argument("--debug", action="store_true", default=argparse.SUPPRESS, help=debug_help)
    return parser


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print(f"bbh {args.command}: interrupted", file=sys.stderr)
        return 130
    except Exception as e:
        if debug_enabled(args):
            raise
        return _errors.report(args.command, e)


if __name__ == "__main__":
    sys.exit(main())
