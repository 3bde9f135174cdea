"""The `bbh` command: one subcommand per module in this package (each has register())."""
from __future__ import annotations

import argparse
import importlib
import os
import sys

from ..data import MESH_DIR_ENV, MESH_OPTION
from . import errors as _errors
from .errors import DEBUG_ENV, debug_enabled, debug_env_problem
from .interrupts import INTERRUPTED, stop_within_grace

# Subcommand modules, in the order --help lists them.
SUBCOMMANDS = ["bench", "render", "diff", "validate", "report", "stability"]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="bbh",
        description="mitsuba-bbh: a bounding-box-hierarchy ray tracer for Mitsuba 3, "
                    "benchmarked and diffed against Mitsuba (Embree) and embreex.")
    parser.add_argument(MESH_OPTION, metavar="DIR", default=None, dest="mesh_dir",
                        help=f"folder of the third-party meshes (bunny.ply, suzanne.obj) that named meshes and the "
                             f"scenes' meshes/ files come from (sets ${MESH_DIR_ENV}; default: ${MESH_DIR_ENV}, "
                             f"else scenes/meshes of the project scenes)")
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
    from ..core import environment_problem

    problem = debug_env_problem() or environment_problem()
    if problem:  # a setting the run would otherwise ignore without a word
        print(f"bbh {args.command}: error: {problem}", file=sys.stderr)
        return _errors.USER_ERROR
    if args.mesh_dir:
        os.environ[MESH_DIR_ENV] = args.mesh_dir  # read by bbh.data.mesh_dir, here and in child processes
    try:
        with stop_within_grace(args.command):
            return int(args.func(args) or 0)
    except KeyboardInterrupt:
        print(f"bbh {args.command}: interrupted", file=sys.stderr)
        return INTERRUPTED
    except Exception as e:
        if _errors.interrupted(e):  # Ctrl-C inside mi.render comes back wrapped by Dr.Jit
            print(f"bbh {args.command}: interrupted", file=sys.stderr)
            return INTERRUPTED
        if debug_enabled(args):
            raise
        return _errors.report(args.command, e)


if __name__ == "__main__":
    sys.exit(main())
