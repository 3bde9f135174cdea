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
    """What must not depend on where the tasks ran: the table without its timings, and each row's
    statistics."""
    rs = rows(out)
    return [[c for k, c in enumerate(row) if k not in (5, 6, 7)] for row in table_rows(rs)] + \
        [(r["native"].get("stats"), r["bbh"].get("stats")) for r in rs]


def test_validate_through_a_scheduler_and_a_killed_worker(tmp_path):
    with dask_cluster(tmp_path) as (address, workers):
        # A handful of scenes, through --scheduler, the files shipped as bytes.
        out = tmp_path / "out"
        r = subprocess.run(bbh_cmd(*FOUR[:3], "--out", out, "--scheduler", address, "--ship-data", *LOW),
                           capture_output=True, text=True, timeout=TIMEOUT)
        assert r.returncode == 0, r.stdout + r.stderr
        assert "dask: scheduler" in r.stderr and "dashboard" in r.stderr
        got = rows(out)
        assert [Path(g["file"]).name for g in got] == [f.name for f in FOUR[:3]]
        assert all(g["native"]["verdict"] == g["bbh"]["verdict"] == "pass" for g in got)
        assert all(g["inputs"] == "shipped" and g["host"] for g in got)
        # One worker killed while its task runs: the scheduler gives the task to the other one.
        from distributed import Client

        out2 = tmp_path / "out2"
        cli = subprocess.Popen(bbh_cmd(*FOUR, "--out", out2, "--scheduler", address, *LOW),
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
        got = rows(out2)
        assert len(got) == 4 and all(g["native"]["verdict"] == g["bbh"]["verdict"] == "pass" for g in got)
        assert sum(w.poll() is not None for w in workers) == 1  # it really died


def test_local_workers_cache_and_same_tables(tmp_path):
    one, two = tmp_path / "one", tmp_path / "two"
    r1 = subprocess.run(bbh_cmd(*FOUR[:3], "--out", one, "--workers", "1", *LOW), capture_output=True, text=True,
                        timeout=TIMEOUT)
    r2 = subprocess.run(bbh_cmd(*FOUR[:3], "--out", two, "--workers", "2", *LOW, "--json"), capture_output=True,
                        text=True, timeout=TIMEOUT)
    assert r1.returncode == 0 and r2.returncode == 0, r1.stderr + r2.stderr
    s2 = json.loads(r2.stdout)
    assert s2["engine"]["engine"] == "dask" and s2["engine"]["workers"] == 2 and s2["engine"]["executed"] == 3
    assert comparable(one) == comparable(two)
    # Again: every task comes from the cache, none runs (no cluster is even started).
    r3 = subprocess.run(bbh_cmd(*FOUR[:3], "--out", two, "--workers", "2", *LOW, "--json"), capture_output=True,
                        text=True, timeout=TIMEOUT)
    s3 = json.loads(r3.stdout)
    assert r3.returncode == 0 and s3["engine"]["executed"] == 0 and s3["engine"]["cached"] == 3
    assert "dask: scheduler" not in r3.stderr
    assert comparable(two) == comparable(one)


def test_ctrl_c_leaves_a_partial_summary(tmp_path):
    out = tmp_path / "out"
    cli = subprocess.Popen(bbh_cmd(*FOUR, FOUR[0].parent / "test_pointlight_path.xml", "--out", out, "--workers", "1",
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
