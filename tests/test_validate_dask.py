"""`bbh validate` on Dask, with real processes: a `dask scheduler` and two `dask worker`
subprocesses on loopback (ports chosen at run time), `--workers N` local clusters, a worker
killed while its task runs, a task that crashes its worker, the cache, Ctrl-C, and the same
tables from 1 and 2 workers. Small scenes at a low sample budget keep it to seconds per run."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from contextlib import contextmanager
from pathlib import Path

import pytest

import bbh  # noqa: F401
from bbh.comparisons.engine.runner import Task, run_tasks
from bbh.comparisons.validate.outputs import table_rows

ROOT = Path(__file__).resolve().parents[1]
SCENES = ROOT / "data" / "mitsuba-test-scenes" / "tests" / "scenes"
pytestmark = pytest.mark.skipif(not SCENES.is_dir(), reason="data/mitsuba-test-scenes is missing "
                                                            "(scripts/setup.sh copies it from ../shared)")
FOUR = [SCENES / s for s in ("bsdf_spheres/test_arealight_path.xml", "spot_light/test_spot_direct.xml",
                             "floating_sphere/test_directional_direct.xml", "projector/test_projector_constant_direct.xml")]
LOW = ["--spp-budget", "20000", "--no-progress"]
DASK = Path(sys.executable).with_name("dask")
TIMEOUT = 180


def bbh_cmd(*args) -> list[str]:
    return [sys.executable, "-m", "bbh.cli", "validate", *map(str, args)]


def wait_for(cond, timeout=60.0, what="condition"):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        value = cond()
        if value:
            return value
        time.sleep(0.1)
    raise AssertionError(f"timed out waiting for {what}")


def stop(procs):
    for p in procs:
        if p.poll() is None:
            p.terminate()
    for p in procs:
        try:
            p.wait(timeout=10)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait(timeout=10)


@contextmanager
def dask_cluster(tmp_path, workers=2):
    """A scheduler and `workers` single-threaded workers (no nanny: a killed worker stays dead),
    all on 127.0.0.1 with ports picked by the OS; yields (address, worker processes)."""
    from distributed import Client

    sfile = tmp_path / "scheduler.json"
    log = open(tmp_path / "dask.log", "w")
    procs = [subprocess.Popen([str(DASK), "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                               "--scheduler-file", str(sfile)], stdout=log, stderr=log)]
    try:
        wait_for(lambda: sfile.is_file() and sfile.stat().st_size > 0, what="the scheduler file")
        address = json.loads(sfile.read_text())["address"]
        for k in range(workers):
            procs.append(subprocess.Popen([str(DASK), "worker", address, "--nthreads", "1", "--no-nanny",
                                           "--host", "127.0.0.1", "--no-dashboard", "--name", f"w{k}"],
                                          stdout=log, stderr=log))
        with Client(address, timeout="30s") as c:
            c.wait_for_workers(workers, timeout=60)
        yield address, procs[1:]
    finally:
        stop(procs)
        log.close()


def rows(out: Path) -> list[dict]:
    return json.loads((out / "summary.json").read_text())["rows"]


def comparable(out: Path) -> list:
    """What must not depend on where the tasks ran: the table without its timings. (Each row's
    p-values may differ in their last digits between processes: Dr.Jit's parallel accumulation
    order; the verdicts may not.)"""
    return [[c for k, c in enumerate(row) if k not in (5, 6, 7)] for row in table_rows(rows(out))]


def same_statistics(a: Path, b: Path) -> None:
    for x, y in zip(rows(a), rows(b)):
        for side in ("native", "bbh"):
            sx, sy = x[side].get("stats"), y[side].get("stats")
            assert (sx is None) == (sy is None)
            if sx is not None:
                assert sx["passing_fraction"] == pytest.approx(sy["passing_fraction"], abs=1e-3)


def test_scheduler_ship_data_cache_and_the_same_tables_as_one_worker(tmp_path):
    with dask_cluster(tmp_path) as (address, _):
        # A handful of scenes through --scheduler (two workers), the files shipped as bytes.
        out = tmp_path / "out"
        r = subprocess.run(bbh_cmd(*FOUR[:3], "--out", out, "--scheduler", address, "--ship-data", *LOW),
                           capture_output=True, text=True, timeout=TIMEOUT)
        assert r.returncode == 0, r.stdout + r.stderr
        assert "dask: scheduler" in r.stderr and "dashboard" in r.stderr
        got = rows(out)
        assert [Path(g["file"]).name for g in got] == [f.name for f in FOUR[:3]]
        assert all(g["native"]["verdict"] == g["bbh"]["verdict"] == "pass" for g in got)
        assert all(g["inputs"] == "shipped" and g["host"] for g in got)
        # Again: every task comes from the cache, none runs.
        r = subprocess.run(bbh_cmd(*FOUR[:3], "--out", out, "--scheduler", address, *LOW, "--json"),
                           capture_output=True, text=True, timeout=TIMEOUT)
        again = json.loads(r.stdout)
        assert r.returncode == 0 and again["engine"]["executed"] == 0 and again["engine"]["cached"] == 3
        assert "dask: scheduler" not in r.stderr  # not even a connection
    # The same tables from one local worker as from the cluster's two.
    one = tmp_path / "one"
    r = subprocess.run(bbh_cmd(*FOUR[:3], "--out", one, "--workers", "1", *LOW, "--json"), capture_output=True,
                       text=True, timeout=TIMEOUT)
    s1 = json.loads(r.stdout)
    assert r.returncode == 0 and s1["engine"]["engine"] == "dask" and s1["engine"]["executed"] == 3
    assert comparable(one) == comparable(out)
    same_statistics(one, out)


def test_a_worker_killed_while_its_task_runs(tmp_path):
    from distributed import Client

    with dask_cluster(tmp_path) as (address, workers):
        out = tmp_path / "out"
        cli = subprocess.Popen(bbh_cmd(*FOUR, "--out", out, "--scheduler", address, *LOW),
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            with Client(address, timeout="30s") as c:
                pids = c.run(os.getpid)  # worker address -> pid
                busy = wait_for(lambda: [w for w, keys in c.processing().items() if keys], timeout=90,
                                what="a task running on a worker")
                victim = busy[0]
                os.kill(pids[victim], signal.SIGKILL)
                wait_for(lambda: victim not in c.scheduler_info()["workers"], what="the scheduler to drop it")
            stdout, stderr = cli.communicate(timeout=TIMEOUT)
        finally:
            if cli.poll() is None:
                cli.kill()
        assert cli.returncode == 0, stdout + stderr
        got = rows(out)
        assert len(got) == 4 and all(g["native"]["verdict"] == g["bbh"]["verdict"] == "pass" for g in got)
        assert sum(w.poll() is not None for w in workers) == 1  # it really died, the other did the rest


def test_ctrl_c_leaves_a_partial_summary(tmp_path):
    out = tmp_path / "out"
    cli = subprocess.Popen(bbh_cmd(*FOUR, FOUR[0].parent / "test_pointlight_path.xml", "--out", out, "--workers", "2",
                                   *LOW), stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        def one_row():
            try:
                return len(rows(out)) >= 1
            except (OSError, ValueError):
                return False
        wait_for(one_row, timeout=TIMEOUT, what="the first finished row")
        cli.send_signal(signal.SIGINT)
        stdout, stderr = cli.communicate(timeout=60)
    finally:
        if cli.poll() is None:
            cli.kill()
    assert cli.returncode == 130, stdout + stderr
    s = json.loads((out / "summary.json").read_text())
    assert not s["complete"] and 1 <= s["done"] < s["planned"] == 5 and s["engine"]["interrupted"]
    assert (out / "index.html").is_file() and "partial" in (out / "index.html").read_text()
    assert "interrupted" in stderr


def test_a_task_that_crashes_its_worker_is_a_failed_result():
    import dask

    def crash():
        os._exit(3)  # takes the worker process down, as a segfaulting render would

    results = {}
    tasks = [Task("a", "fine-a", int, ("1",)), Task("b", "crash", crash), Task("c", "fine-c", int, ("3",))]
    with dask.config.set({"distributed.scheduler.allowed-failures": 1}):
        stats = run_tasks(tasks, lambda i, r, cached: results.__setitem__(i, r),
                          lambda t, why: f"failed: {why}", workers=2, progress=False, log=lambda m: None)
    assert stats.failed == 1 and stats.executed == 3 and not stats.interrupted
    assert results[0] == 1 and results[2] == 3
    assert "crashed its worker" in results[1]
