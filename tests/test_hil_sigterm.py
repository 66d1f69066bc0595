"""``kill PID`` during a HIL command: the SIGTERM handler may run while the main thread is inside
the stop Event's ``wait``, holding its condition's (non-reentrant) lock. Setting the Event from
the handler there deadlocked the runner for good (caught in CI: every thread idle, the main one
in ``Event.set`` under ``Event.wait``). The handler now stops from a thread of its own."""

from __future__ import annotations

import subprocess
import sys
import textwrap

SCRIPT = textwrap.dedent(
    """
    import signal, threading
    from rssbench.hil_cli import _stop_on_sigterm

    stop = threading.Event()
    _stop_on_sigterm(stop.set)
    handler = signal.getsignal(signal.SIGTERM)
    with stop._cond:  # the main thread inside stop.wait(): the condition's lock is held
        handler(signal.SIGTERM, None)  # the signal arrives there
    print("stopped" if stop.wait(5.0) else "not stopped")
    """
)


def test_sigterm_inside_the_stop_events_wait_stops_and_does_not_deadlock():
    r = subprocess.run([sys.executable, "-c", SCRIPT], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "stopped"


def test_a_real_sigterm_stops_a_waiting_main_thread():
    """The handler as installed, with a real signal: the main thread waits on the Event, a timer
    thread sends SIGTERM to the process, and the wait returns."""
    script = textwrap.dedent(
        """
        import os, signal, threading
        from rssbench.hil_cli import _stop_on_sigterm

        stop = threading.Event()
        _stop_on_sigterm(stop.set)
        threading.Timer(0.2, lambda: os.kill(os.getpid(), signal.SIGTERM)).start()
        print("stopped" if stop.wait(10.0) else "not stopped")
        """
    )
    r = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "stopped"
