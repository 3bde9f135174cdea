"""Runs a list of independent tasks: in this process (the default: no cluster), on a
`distributed.LocalCluster` of N worker processes (`workers=N`), or on an existing Dask cluster
(`scheduler=ADDRESS`: a `dask scheduler` and `dask worker` processes on any machines). Dask does
the scheduling; this module only submits, collects, caches and reports:

- a task whose worker dies is run again on another worker by Dask's scheduler itself; one that
  keeps taking its workers down (Dask's `allowed-failures`, 3 by default) ends as KilledWorker and
  becomes a failed result with that reason, and the run goes on;
- an exception raised by a task becomes a failed result with its message;
- a finished task's result is stored in the cache (when one is given) under the task's key and
  reused by a later run with the same key, unless `fresh`;
- Ctrl-C cancels the tasks still pending and returns what finished (`interrupted`);
- results are handed to `on_result` as they come, with the task's index: the caller merges them
  in the tasks' own order.
"""
from __future__ import annotations

import logging
import sys
import uuid
from dataclasses import dataclass, field
from typing import Callable

# A LocalCluster listens on loopback only (nothing outside this machine can join it).
LOCAL_HOST = "127.0.0.1"


@dataclass
class Task:
    key: str                         # the cache key (unique among the tasks)
    label: str                       # shown in the progress bar and Dask's dashboard
    fn: Callable
    args: tuple = ()


@dataclass
class RunStats:
    executed: int = 0                # tasks run in this call (failed ones included)
    cached: int = 0                  # results taken from the cache
    failed: int = 0                  # tasks that raised or crashed their workers
    interrupted: bool = False
    engine: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {"executed": self.executed, "cached": self.cached, "failed": self.failed,
                "interrupted": self.interrupted, **self.engine}


def _bar(total: int, desc: str, progress: bool):
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit="task", disable=not progress, file=sys.stderr)


def _failure_reason(exc: BaseException) -> str:
    name = type(exc).__name__
    if name == "KilledWorker":
        return ("the task crashed its worker process each time it ran (Dask's allowed-failures reached; "
                f"{' '.join(str(exc).split())})")
    return f"{name}: {' '.join(str(exc).split())}"


def run_tasks(tasks: list[Task], on_result: Callable, on_failure: Callable, *, scheduler: str | None = None,
              workers: int | None = None, cache=None, fresh: bool = False, progress: bool = True,
              desc: str = "tasks", log: Callable = None) -> RunStats:
    """on_result(index, result, cached) for every task, in completion order; on_failure(task,
    reason) -> the result that stands for a task that failed. Returns what happened."""
    if scheduler is not None and workers is not None:
        raise ValueError("give --scheduler or --workers, not both")
    if workers is not None and workers < 1:
        raise ValueError(f"--workers must be at least 1, got {workers}")
    log = log or (lambda msg: print(msg, file=sys.stderr))
    stats = RunStats(engine={"engine": "in-process" if scheduler is None and workers is None else "dask",
                             "scheduler": scheduler, "workers": workers})
    pending = []
    with _bar(len(tasks), desc, progress) as bar:
        for i, t in enumerate(tasks):
            hit = None if (cache is None or fresh) else cache.get(t.key)
            if hit is not None:
                stats.cached += 1
                on_result(i, hit, True)
                bar.update(1)
            else:
                pending.append(i)
        if not pending:
            return stats

        def finish(i, result, failed=False):
            stats.executed += 1
            stats.failed += bool(failed)
            if cache is not None and not failed:
                cache.put(tasks[i].key, result)
            on_result(i, result, False)
            bar.update(1)

        try:
            if stats.engine["engine"] == "in-process":
                for i in pending:
                    bar.set_postfix_str(tasks[i].label)
                    try:
                        result = tasks[i].fn(*tasks[i].args)
                    except Exception as e:  # noqa: BLE001 - a task's failure is its result
                        finish(i, on_failure(tasks[i], _failure_reason(e)), failed=True)
                        continue
                    finish(i, result)
            else:
                _run_dask(tasks, pending, finish, on_failure, scheduler, workers, bar, log, stats)
        except KeyboardInterrupt:
            stats.interrupted = True
    return stats


def _run_dask(tasks, pending, finish, on_failure, scheduler, workers, bar, log, stats) -> None:
    from distributed import Client, LocalCluster, as_completed

    logging.getLogger("distributed").setLevel(logging.ERROR)  # no worker chatter over the bar
    cluster = None
    try:
        if scheduler is not None:
            client = Client(scheduler, timeout="30s")
        else:
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, host=LOCAL_HOST,
                                   dashboard_address=f"{LOCAL_HOST}:0", silence_logs=logging.ERROR)
            client = Client(cluster)
    except OSError as e:
        raise RuntimeError(f"cannot reach the Dask scheduler {scheduler or '(local cluster)'}: {e}") from None
    futures = {}
    try:
        stats.engine["dashboard"] = client.dashboard_link
        stats.engine["scheduler"] = client.scheduler.address
        log(f"dask: scheduler {client.scheduler.address}, dashboard {client.dashboard_link}")
        run_id = uuid.uuid4().hex[:8]
        for i in pending:
            t = tasks[i]
            fut = client.submit(t.fn, *t.args, key=f"{t.label}-{run_id}-{i}", pure=False)
            futures[fut] = i
        running = len(futures)
        for fut in as_completed(list(futures)):
            i = futures[fut]
            running -= 1
            bar.set_postfix_str(f"{tasks[i].label} done, {running} left")
            if fut.status == "finished":
                finish(i, fut.result())
            else:
                exc = fut.exception()
                finish(i, on_failure(tasks[i], _failure_reason(exc)), failed=True)
            fut.release()
    except KeyboardInterrupt:
        client.cancel(list(futures))
        raise
    finally:
        try:
            client.close(timeout=10)
        finally:
            if cluster is not None:
                cluster.close(timeout=10)
