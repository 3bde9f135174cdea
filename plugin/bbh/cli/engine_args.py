"""The options that choose where `bbh validate` and `bbh report` run their tasks (in this
process, a LocalCluster, a Dask cluster) and how (files shipped, the cache ignored)."""
from __future__ import annotations


def add_engine_args(p) -> None:
    """--scheduler / --workers / --ship-data / --fresh: shared with `bbh report`."""
    g = p.add_argument_group("where the tasks run (default: in this process, no cluster)")
    g.add_argument("--scheduler", metavar="ADDRESS", default=None,
                   help="an existing Dask cluster's scheduler (tcp://HOST:PORT; start one with `dask scheduler` "
                        "and `dask worker ADDRESS` processes on any machines that have this package)")
    g.add_argument("--workers", type=int, metavar="N", default=None,
                   help="a local Dask cluster (distributed.LocalCluster) of N worker processes on this machine")
    g.add_argument("--ship-data", action="store_true",
                   help="send each task's input files to the workers as bytes (for workers that do not see the "
                        "same files at the same paths)")
    g.add_argument("--fresh", action="store_true",
                   help="ignore the cache of finished tasks in the output folder (by default a task whose inputs, "
                        "settings and package version are unchanged is not run again)")


def check_engine_args(args) -> None:
    if args.scheduler is not None and args.workers is not None:
        raise ValueError("give --scheduler or --workers, not both")
    if args.workers is not None and args.workers < 1:
        raise ValueError(f"--workers must be at least 1, got {args.workers}")
    if args.scheduler is not None and not args.scheduler.strip():
        raise ValueError("--scheduler needs an address (tcp://HOST:PORT)")
