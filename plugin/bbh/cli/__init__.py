"""The `bbh` command: one subcommand per module in this package (each has register())."""
from __future__ import annotations

import argparse
import importlib
import sys

# Subcommand modules, in the order --help lists them.
SUBCOMMANDS = ["bench", "render", "diff", "report", "stability"]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="bbh",
        description="mitsuba-bbh: a bounding-box-hierarchy ray tracer for Mitsuba 3, "
                    "benchmarked and diffed against Mitsuba (Embree) and embreex.")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name in SUBCOMMANDS:
        importlib.import_module(f"{__name__}.{name}").register(sub)
    return parser


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (ValueError, FileNotFoundError) as e:
        print(f"bbh {args.command}: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
