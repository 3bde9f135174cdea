"""Ctrl-C for the `bbh` command. The core's own loops stop between blocks of rays (the nanobind
module polls for signals) and the command ends with `bbh <cmd>: interrupted`, exit 130. Code
that never returns to Python for minutes, such as a Mitsuba render kernel of its own path
integrator over bbh shapes, cannot see Python's KeyboardInterrupt until it ends: for that case
a watcher thread learns of the signal through Python's wakeup file descriptor (written by the
C-level handler while the main thread is still inside C++) and, if the main thread has not
stopped within GRACE_SECONDS, ends the process with the same message and status."""
from __future__ import annotations

import contextlib
import os
import signal
import sys
import threading

GRACE_SECONDS = 3.0
INTERRUPTED = 130  # 128 + SIGINT, as a shell reports it
# Set while the main thread only waits in Python (on Dask tasks): Ctrl-C reaches it at once, and
# its clean-up (cancelling tasks, closing a cluster, writing the partial results) may take longer
# than the grace period, so the watcher leaves it to finish.
_RESPONSIVE = threading.Event()


@contextlib.contextmanager
def responsive(active: bool = True):
    """Marks the body as one whose main thread sees KeyboardInterrupt promptly."""
    if not active:
        yield
        return
    _RESPONSIVE.set()
    try:
        yield
    finally:
        _RESPONSIVE.clear()


@contextlib.contextmanager
def stop_within_grace(command: str, grace: float = GRACE_SECONDS):
    """Runs the body with the watcher armed (main thread only; elsewhere it does nothing)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    r, w = os.pipe()
    os.set_blocking(w, False)
    try:
        previous = signal.set_wakeup_fd(w, warn_on_full_buffer=False)
    except ValueError:  # not the main interpreter's main thread
        os.close(r), os.close(w)
        yield
        return
    finished = threading.Event()

    def watch():
        while True:
            try:
                data = os.read(r, 64)
            except OSError:
                return
            if not data:  # the write end was closed: the command is over
                return
            if signal.SIGINT in data and not _RESPONSIVE.is_set() and not finished.wait(grace):
                sys.stderr.write(f"\nbbh {command}: interrupted\n")
                sys.stderr.flush()
                os._exit(INTERRUPTED)

    watcher = threading.Thread(target=watch, name="bbh-interrupt-watcher", daemon=True)
    watcher.start()
    try:
        yield
    finally:
        finished.set()
        signal.set_wakeup_fd(previous)
        os.close(w)
        watcher.join(1.0)
        os.close(r)
