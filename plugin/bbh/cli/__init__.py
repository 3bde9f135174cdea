"""The `bbh` command: one subcommand per module in this package (each has register())."""
from __future__ import annotations

import argparse
import importlib
import os
import sys

from ..data import MESH_DIR_ENV, MESH_OPTION

# Subcommand modules, in the order --help lists them.
SUBCOMMANDS = ["bench", "render", "diff", "report", "stability"]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="bbh",
        description="mitsuba-bbh: a bounding-box-hierarchy ray tracer for Mitsuba 3, "
                    "benchmarked and diffed against Mitsuba (Embree) and embreex.")
    parser.add_argument(MESH_OPTION, metavar="DIR", default=None, dest="mesh_dir",
                        help=f"folder of the third-party meshes (bunny.ply, suzanne.obj) that named meshes and the "
                             f"scenes' meshes/ files come from (sets ${MESH_DIR_ENV}; default: ${MESH_DIR_ENV}, "
                             f"else scenes/meshes of the project scenes)")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name in SUBCOMMANDS:
        importlib.import_module(f"{__name__}.{name}").register(sub)
    return parser


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    if args.mesh_dir:
        os.environ[MESH_DIR_ENV] = args.mesh_dir  # read by bbh.data.mesh_dir, here and in child processes
    try:
        return int(args.func(args) or 0)
    except (ValueError, FileNotFoundError) as e:
        print(f"bbh {args.command}: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
