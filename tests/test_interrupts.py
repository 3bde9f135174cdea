"""Ctrl-C (issue 24, item 9): a real child process, a real SIGINT. The core's loops stop between
blocks of rays (KeyboardInterrupt in Python, `bbh <cmd>: interrupted` and exit 130 on the
command line) instead of running on for days; a render inside Mitsuba's own kernel ends within
the CLI's grace period."""
from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
# From the signal to the end of the process: a block of 1024 rays takes well under a second,
# and Python's exit a few tenths; generous for a loaded 2-core machine.
STOP_SECONDS = 10.0


def _start(argv):
    # A child started from a non-interactive shell may inherit SIGINT ignored: restore the default
    # so that Python installs its handler, as in a terminal.
    return subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))


def _interrupt_when(p, stream, marker: str, settle: float = 1.0, wait: float = 240.0):
    """Reads `stream` until `marker` shows, waits `settle` seconds, sends SIGINT; returns
    (seconds from the signal to the exit, stdout, stderr)."""
    seen = ""
    deadline = time.monotonic() + wait
    while marker not in seen:
        ch = stream.read(1)
        assert ch and time.monotonic() < deadline, f"the child ended or stalled before {marker!r}: {seen[-500:]}"
        seen += ch
    time.sleep(settle)
    sent = time.monotonic()
    p.send_signal(signal.SIGINT)
    try:
        out, err = p.communicate(timeout=120)
    except subprocess.TimeoutExpired:
        p.kill()
        out, err = p.communicate()
        pytest.fail(f"SIGINT did not stop the child within 120 s: {err[-500:]}")
    elapsed = time.monotonic() - sent
    return elapsed, (seen + out if stream is p.stdout else out), (seen + err if stream is p.stderr else err)


CHILD = """
import sys, time, numpy as np, bbh
from bbh import _core
from bbh.rays import article_sphere
v, f = bbh.named_mesh("ico")
bvh = bbh.BBH(v, f)
kind = sys.argv[1]
if kind == "trace":
    o, d = bbh.article_rays(v, 2_000_000, seed=3)
    o, d = np.tile(o, (8, 1)), np.tile(d, (8, 1))  # 16M rays, counters on: seconds of work per call
elif kind == "brute_force":
    o, d = bbh.article_rays(v, 200_000, seed=3)
    big = bbh.icosahedron()[0], np.tile(f, (500, 1))  # 10,000 triangles, every ray against each
print("ready", flush=True)
start = time.monotonic()
try:
    while time.monotonic() - start < 600:
        if kind == "bench":
            c, r = article_sphere(v)
            _core.bench_article(bvh._tree, 10**12, 1, *map(float, c), float(r), 5, False, False, True, 0)
        elif kind == "trace":
            bvh.trace(o, d, traversal="baseline", counters=True)
        else:
            bbh.brute_force(*big, o, d, precision="float64")
except KeyboardInterrupt:
    print("KeyboardInterrupt", flush=True)
    sys.exit(7)
print("not interrupted", flush=True)
"""


@pytest.mark.parametrize("kind", ["bench", "trace", "brute_force"])
def test_sigint_stops_the_core_loop(kind):
    p = _start([sys.executable, "-c", CHILD, kind])
    elapsed, out, err = _interrupt_when(p, p.stdout, "ready", settle=2.0)
    assert p.returncode == 7 and "KeyboardInterrupt" in out, (p.returncode, out, err[-800:])
    assert elapsed < STOP_SECONDS, elapsed


def test_sigint_stops_bbh_bench_with_its_progress_bar():
    """`bbh bench --rays 900000000` (within the limit) shows a bar of rays, and Ctrl-C ends it."""
    p = _start([sys.executable, "-m", "bbh.cli", "bench", "--mesh", "ico", "--traversal", "wide8", "--rays",
                "900000000"])
    elapsed, out, err = _interrupt_when(p, p.stderr, "ray/s", settle=1.0)
    assert p.returncode == 130, (p.returncode, err[-800:])
    assert err.rstrip().endswith("bbh bench: interrupted") and "Traceback" not in err
    assert "bench ico/wide8" in err and "1.80G" in err  # the bar: both runs' rays
    assert elapsed < STOP_SECONDS, elapsed


@pytest.mark.slow
def test_sigint_stops_a_render_inside_mitsubas_kernel(tmp_path):
    """Mitsuba's own path integrator over bbh shapes: one long kernel that never returns to
    Python; the command still ends (exit 130) within the grace period, and writes nothing."""
    from bbh.cli.interrupts import GRACE_SECONDS

    out = tmp_path / "big.exr"
    p = _start([sys.executable, "-m", "bbh.cli", "render", str(ROOT / "scenes" / "icosahedron.xml"), "--res", "512",
                "--spp", "4096", "-o", str(out)])
    elapsed, _, err = _interrupt_when(p, p.stderr, "loading and rendering", settle=6.0)
    assert p.returncode == 130, (p.returncode, err[-800:])
    assert "bbh render: interrupted" in err and "Traceback" not in err
    assert elapsed < GRACE_SECONDS + STOP_SECONDS, elapsed
    assert not out.exists() and not out.with_suffix(".png").exists()
